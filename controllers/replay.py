"""Prioritized experience replay (Schaul et al. 2016, proportional variant) on a numba sum tree.

Equations (as the DRL study writes them, and as implemented here)
------------------------------------------------------------------
* Priority of transition i from its TD error: ``p_i = |delta_i| + eps``.
  With the two critics of the agent, ``|delta_i| = max(|delta1_i|, |delta2_i|)``
  (:func:`twin_td_abs`).
* Sampling probability: ``P(i) = p_i**alpha / sum_k p_k**alpha``. The study's prose says that
  smaller TD errors get larger priority; its own formula says the opposite, and the formula is
  what is implemented: a larger ``|delta|`` gives a larger ``P(i)``.
* Importance-sampling weights: ``w_i = (N * P(i))**(-beta) / max_j w_j`` with ``N`` the number
  of transitions stored (not the capacity), ``beta`` annealed linearly from ``beta0`` to 1
  (:func:`beta_schedule`).

Choices
-------
* **The tree.** A flat float64 array ``tree`` of size ``2 * cap2``, ``cap2`` the capacity rounded
  up to a power of two; node 1 is the root, node ``k`` has children ``2k`` and ``2k + 1``, leaf
  ``i`` is node ``cap2 + i`` and holds ``p_i**alpha`` (0 for empty slots). ``tree[1]`` is the
  total. An update rewrites the leaf and recomputes every ancestor as the sum of its two children
  (no incremental ``+= delta``), so no rounding error accumulates over millions of updates: the
  total is always the tree-ordered float sum of the leaves. A second array of the same shape
  holds the max of the children (the max-priority tracker), so that the max is the max over the
  transitions *currently stored*, and drops again when the transition holding it is overwritten.
* **Search.** ``find_prefix(v)`` returns the leaf whose cumulative interval
  ``[C_{i-1}, C_i)`` contains ``v`` (``C_i`` the running sum of the leaves). It never descends
  into a zero-mass child, so rounding can never return an empty slot.
* **Stratified sampling** (the standard PER scheme): ``[0, total)`` is split into ``batch``
  equal segments and one uniform draw lands in each. The uniforms come from a
  ``numpy.random.Generator`` passed in by the caller and are handed to the kernel as an array,
  so sampling is reproducible from an explicit seed.
* **IS weight normalisation:** by the max over the *sampled batch* (Algorithm 1 of the paper;
  the weights of a batch then lie in ``(0, 1]`` and the largest is exactly 1).
* **New transitions** get the current max leaf value ``max_k p_k**alpha`` (equivalently the max
  priority, since ``x**alpha`` is increasing), taken over the stored transitions *before* the
  new ones are written; the very first transition gets priority 1.0.
* **Repeated indices** in one :meth:`PrioritizedReplay.update_priorities` call: the updates are
  applied in order, so the LAST value for an index wins, deterministically.
* **Storage:** one preallocated ring buffer of packed rows ``[obs | action | reward | next_obs |
  terminated]`` (float32 by default, float64 on request), the named fields being column views,
  so that gathering a batch touches one or two cache lines per transition (numba gather);
  ``terminated`` is 1.0/0.0. Slot ``i`` of the ring is leaf ``i`` of the tree.
* ``eps = 1e-6`` by default: keeps every stored transition sampleable (``p_i > 0``) when its TD
  error is 0, and is far below the TD errors of a learning critic. ``alpha = 0.6``,
  ``beta0 = 0.4`` (the study's values, and the paper's for the proportional variant).
"""
from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

DEFAULT_ALPHA = 0.6
DEFAULT_EPS = 1e-6
DEFAULT_BETA0 = 0.4


# ---------------------------------------------------------------------------------------------
# Sum-tree kernels (flat float64 arrays, node 1 the root, leaf i at node cap2 + i)
# ---------------------------------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def tree_update(sum_tree: np.ndarray, max_tree: np.ndarray, leaf: int, value: float) -> None:
    """Set leaf ``leaf`` to ``value`` (= p**alpha) and recompute its ancestors' sums and maxima."""
    cap2 = sum_tree.shape[0] // 2
    node = cap2 + leaf
    sum_tree[node] = value
    max_tree[node] = value
    node //= 2
    while node >= 1:
        left = 2 * node
        sum_tree[node] = sum_tree[left] + sum_tree[left + 1]
        a = max_tree[left]
        b = max_tree[left + 1]
        max_tree[node] = a if a >= b else b
        node //= 2


@numba.njit(cache=True, nogil=True)
def tree_update_batch(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray,
                      values: np.ndarray) -> None:
    """Apply ``tree_update`` for each (leaf, value) pair in order: for a repeated leaf the last
    value wins."""
    for k in range(leaves.shape[0]):
        tree_update(sum_tree, max_tree, leaves[k], values[k])


@numba.njit(cache=True, nogil=True)
def tree_fill(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray, value: float) -> None:
    """Set all ``leaves`` to the same ``value``."""
    for k in range(leaves.shape[0]):
        tree_update(sum_tree, max_tree, leaves[k], value)


@numba.njit(cache=True, nogil=True)
def tree_total(sum_tree: np.ndarray) -> float:
    """Sum of all leaves, sum_k p_k**alpha."""
    return sum_tree[1]


@numba.njit(cache=True, nogil=True)
def tree_max(max_tree: np.ndarray) -> float:
    """Largest leaf, max_k p_k**alpha (0 for an empty tree)."""
    return max_tree[1]


@numba.njit(cache=True, nogil=True)
def find_prefix(sum_tree: np.ndarray, value: float) -> int:
    """Index of the leaf whose cumulative interval [C_{i-1}, C_i) contains ``value``.

    ``value`` should lie in [0, total); a value at or past the total returns the last
    non-empty leaf. Children with zero mass are never entered, so an empty slot is never
    returned (unless the whole tree is empty, then leaf 0)."""
    cap2 = sum_tree.shape[0] // 2
    node = 1
    while node < cap2:
        left = 2 * node
        s_left = sum_tree[left]
        if s_left <= 0.0:
            node = left + 1
        elif value < s_left or sum_tree[left + 1] <= 0.0:
            node = left
        else:
            value -= s_left
            node = left + 1
    return node - cap2


@numba.njit(cache=True, nogil=True)
def sample_stratified(sum_tree: np.ndarray, uniforms: np.ndarray, n_stored: int, beta: float,
                      out_leaves: np.ndarray, out_probs: np.ndarray, out_weights: np.ndarray) -> None:
    """Stratified proportional sampling of ``len(uniforms)`` leaves, with their IS weights.

    Segment j is [j * total / B, (j + 1) * total / B); its draw is (j + uniforms[j]) * total / B,
    and its leaf is the one ``find_prefix`` returns for that value. The B descents run in
    lock-step, one tree level at a time for the whole batch, so that the cache misses of
    independent descents overlap (about twice as fast as B separate ``find_prefix`` calls on a
    1e6-leaf tree). Writes the leaves, P(i) = leaf / total and
    w_i = (N P(i))**(-beta) / max over the batch."""
    batch = uniforms.shape[0]
    total = sum_tree[1]
    cap2 = sum_tree.shape[0] // 2
    segment = total / batch
    remaining = np.empty(batch, dtype=np.float64)
    nodes = out_leaves                       # holds node numbers during the descent
    for j in range(batch):
        v = (j + uniforms[j]) * segment
        if v >= total:                       # rounding at the top end
            v = np.nextafter(total, 0.0)
        remaining[j] = v
        nodes[j] = 1
    width = cap2
    while width > 1:                         # one level for all draws (same rule as find_prefix)
        for j in range(batch):
            left = 2 * nodes[j]
            s_left = sum_tree[left]
            v = remaining[j]
            if s_left <= 0.0:
                nodes[j] = left + 1
            elif v < s_left or sum_tree[left + 1] <= 0.0:
                nodes[j] = left
            else:
                remaining[j] = v - s_left
                nodes[j] = left + 1
        width //= 2
    w_max = 0.0
    for j in range(batch):
        leaf = nodes[j] - cap2
        out_leaves[j] = leaf
        prob = sum_tree[cap2 + leaf] / total
        w = (n_stored * prob) ** (-beta)
        out_probs[j] = prob
        out_weights[j] = w
        if w > w_max:
            w_max = w
    for j in range(batch):
        out_weights[j] /= w_max


@numba.njit(cache=True, nogil=True)
def gather_rows(storage: np.ndarray, indices: np.ndarray, out: np.ndarray) -> None:
    """out[k] = storage[indices[k]] (row copy, one packed transition per row)."""
    width = storage.shape[1]
    for k in range(indices.shape[0]):
        i = indices[k]
        for c in range(width):
            out[k, c] = storage[i, c]


@numba.njit(cache=True, nogil=True)
def update_from_td(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray, td_abs: np.ndarray,
                   alpha: float, eps: float, n_stored: int) -> int:
    """Set leaf ``leaves[k]`` to (|td_abs[k]| + eps)**alpha, in order (the last value of a
    repeated leaf wins). Checks everything first and changes nothing on bad input; returns
    0 if done, 1 for a leaf outside [0, n_stored), 2 for a non-finite TD error."""
    for k in range(leaves.shape[0]):
        if leaves[k] < 0 or leaves[k] >= n_stored:
            return 1
        if not np.isfinite(td_abs[k]):
            return 2
    for k in range(leaves.shape[0]):
        tree_update(sum_tree, max_tree, leaves[k], (abs(td_abs[k]) + eps) ** alpha)
    return 0


# ---------------------------------------------------------------------------------------------
# Python side
# ---------------------------------------------------------------------------------------------

def beta_schedule(step: int, beta0: float = DEFAULT_BETA0, steps_to_one: int = 1) -> float:
    """Linear annealing: beta0 at step 0, 1 at ``steps_to_one`` and after (1 if steps_to_one <= 0)."""
    if steps_to_one <= 0:
        return 1.0
    frac = min(max(step, 0) / steps_to_one, 1.0)
    return beta0 + (1.0 - beta0) * frac


def twin_td_abs(td1: np.ndarray, td2: np.ndarray) -> np.ndarray:
    """|delta| of the two critics: max(|delta1|, |delta2|), element-wise."""
    return np.maximum(np.abs(np.asarray(td1, dtype=np.float64)), np.abs(np.asarray(td2, dtype=np.float64)))


def _field_views(block: np.ndarray, obs_dim: int, act_dim: int) -> tuple[np.ndarray, ...]:
    """Column views (obs, action, reward, next_obs, terminated) of a packed row block."""
    a = obs_dim
    b = a + act_dim
    return (block[:, :a], block[:, a:b], block[:, b], block[:, b + 1:b + 1 + obs_dim],
            block[:, b + 1 + obs_dim])


class ReplayBatch(NamedTuple):
    """One sampled mini-batch: column views of one fresh (B, row_width) copy of the gathered
    rows (not contiguous per field; ``np.ascontiguousarray`` where a consumer needs it)."""

    obs: np.ndarray           # (B, obs_dim)
    action: np.ndarray        # (B, act_dim)
    reward: np.ndarray        # (B,)
    next_obs: np.ndarray      # (B, obs_dim)
    terminated: np.ndarray    # (B,) 1.0 where the episode terminated (no bootstrap), else 0.0


class PrioritizedReplay:
    """Ring buffer of transitions with proportional prioritized sampling (see the module doc)."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, alpha: float = DEFAULT_ALPHA,
                 eps: float = DEFAULT_EPS, dtype: type = np.float32) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if alpha < 0.0 or eps <= 0.0:
            raise ValueError(f"need alpha >= 0 and eps > 0, got alpha={alpha}, eps={eps}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.alpha = float(alpha)
        self.eps = float(eps)
        self.cap2 = 1 << max(int(self.capacity - 1).bit_length(), 0)
        self.sum_tree = np.zeros(2 * self.cap2, dtype=np.float64)
        self.max_tree = np.zeros(2 * self.cap2, dtype=np.float64)
        # One packed row per transition, [obs | action | reward | next_obs | terminated], so that
        # gathering a batch touches one or two cache lines per transition instead of five; the
        # named fields are column views of it (writable, shape (capacity, dim) or (capacity,)).
        od, ad = self.obs_dim, self.act_dim
        self.row_width = 2 * od + ad + 2
        self.storage = np.zeros((self.capacity, self.row_width), dtype=dtype)
        self.obs, self.action, self.reward, self.next_obs, self.terminated = _field_views(self.storage, od, ad)
        self.ptr = 0          # next slot to write
        self.size = 0         # transitions stored, N

    def __len__(self) -> int:
        return self.size

    # -- priorities ---------------------------------------------------------------------------
    @property
    def total(self) -> float:
        """sum_k p_k**alpha over the stored transitions."""
        return float(tree_total(self.sum_tree))

    @property
    def max_leaf(self) -> float:
        """max_k p_k**alpha over the stored transitions; 1.0 while the buffer is empty."""
        m = float(tree_max(self.max_tree))
        return m if m > 0.0 else 1.0

    def leaves(self) -> np.ndarray:
        """p_i**alpha of slots 0..capacity-1 (a view; 0 for empty slots)."""
        return self.sum_tree[self.cap2:self.cap2 + self.capacity]

    def probabilities(self) -> np.ndarray:
        """P(i) of every slot."""
        return self.leaves() / self.total

    # -- adding -------------------------------------------------------------------------------
    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
            terminated: bool | float) -> int:
        """Store one transition at the current max priority; returns its slot."""
        slot = self.ptr
        leaf_value = self.max_leaf            # before writing: max over what is stored now
        self.obs[slot] = obs
        self.action[slot] = action
        self.reward[slot] = reward
        self.next_obs[slot] = next_obs
        self.terminated[slot] = float(terminated)
        tree_update(self.sum_tree, self.max_tree, slot, leaf_value)
        self.ptr = (slot + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return slot

    def add_batch(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
                  next_obs: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Store n transitions (rows) at the current max priority; returns their slots. If n
        exceeds the capacity only the last ``capacity`` rows are kept."""
        obs = np.asarray(obs).reshape(-1, self.obs_dim)
        n = obs.shape[0]
        action = np.asarray(action).reshape(n, self.act_dim)
        reward = np.asarray(reward).reshape(n)
        next_obs = np.asarray(next_obs).reshape(n, self.obs_dim)
        terminated = np.asarray(terminated, dtype=np.float64).reshape(n)
        if n > self.capacity:
            skip = n - self.capacity
            obs, action, reward = obs[skip:], action[skip:], reward[skip:]
            next_obs, terminated = next_obs[skip:], terminated[skip:]
            self.ptr = (self.ptr + skip) % self.capacity
            n = self.capacity
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        slots = (self.ptr + np.arange(n, dtype=np.int64)) % self.capacity
        leaf_value = self.max_leaf
        self.obs[slots] = obs
        self.action[slots] = action
        self.reward[slots] = reward
        self.next_obs[slots] = next_obs
        self.terminated[slots] = terminated
        tree_fill(self.sum_tree, self.max_tree, slots, leaf_value)
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)
        return slots

    # -- sampling -----------------------------------------------------------------------------
    def sample_indices(self, batch: int, beta: float,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Stratified draw of ``batch`` slots; returns (indices int64, IS weights float64)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        uniforms = rng.random(batch)
        leaves = np.empty(batch, dtype=np.int64)
        probs = np.empty(batch, dtype=np.float64)
        weights = np.empty(batch, dtype=np.float64)
        sample_stratified(self.sum_tree, uniforms, self.size, float(beta), leaves, probs, weights)
        return leaves, weights

    def sample(self, batch: int, beta: float,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, ReplayBatch]:
        """Returns (indices, IS weights w_i = (N P(i))**-beta / max over the batch, the rows)."""
        idx, weights = self.sample_indices(batch, beta, rng)
        block = np.empty((batch, self.row_width), dtype=self.storage.dtype)
        gather_rows(self.storage, idx, block)
        return idx, weights, ReplayBatch(*_field_views(block, self.obs_dim, self.act_dim))

    # -- updating -----------------------------------------------------------------------------
    def update_priorities(self, indices: np.ndarray, td_abs: np.ndarray) -> None:
        """Set p_i = (|delta_i| + eps)**alpha for the given slots; for a slot repeated in
        ``indices`` the LAST value wins. ``td_abs`` e.g. from :func:`twin_td_abs`."""
        idx = np.ascontiguousarray(indices, dtype=np.int64).reshape(-1)
        td = np.ascontiguousarray(td_abs, dtype=np.float64).reshape(-1)
        if idx.shape[0] != td.shape[0]:
            raise ValueError(f"{idx.shape[0]} indices but {td.shape[0]} TD errors")
        status = update_from_td(self.sum_tree, self.max_tree, idx, td, self.alpha, self.eps, self.size)
        if status == 1:
            raise IndexError(f"indices must lie in [0, {self.size})")
        if status == 2:
            raise ValueError("TD errors must be finite")

    def update_priorities_twin(self, indices: np.ndarray, td1: np.ndarray, td2: np.ndarray) -> None:
        """``update_priorities`` with |delta| = max(|delta1|, |delta2|) of the two critics."""
        self.update_priorities(indices, twin_td_abs(td1, td2))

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
* **The tree.** A 16-ary sum tree over ``cap2`` leaf slots (the capacity rounded up to a power of
  two, at least 16), stored level after level in one flat float64 array ``sum_tree``: level 0 is
  the root's block (the root is slot 0, ``sum_tree[0]`` the total), the last level (the last
  ``cap2`` slots) holds leaf ``i`` at its slot ``i`` (``p_i**alpha``, 0 for empty slots;
  :meth:`PrioritizedReplay.leaves` is a view of it), and the 16 children of node ``j`` of a level
  are the 16 consecutive slots ``16 j .. 16 j + 15`` of the next one (:func:`tree_levels`). Every
  level has at least 16 slots (the top one padded with zeros), so each level starts on a multiple
  of 16 slots and, the array being 128-byte aligned, each block of 16 children is exactly two
  cache lines. ``max_tree`` holds the maxima of the internal levels at the same offsets (the
  max-priority tracker), so that the max is the max over the transitions *currently stored*, and
  drops again when the transition holding it is overwritten. An update rewrites the leaf and
  recomputes every ancestor from its children (no incremental ``+= delta``), so no rounding error
  accumulates over millions of updates.
* **Bit for bit the binary tree.** A node's sum is the sum of its 16 children in binary-tree
  order, ((c0 + c1) + (c2 + c3)) + ..., and a descent makes inside each block the 4 decisions of
  the binary tree it stands for, on those same partial sums: every node value, the total and
  every sampled leaf, P(i) and weight are the very floats of the classic binary sum tree
  (node ``k``'s children ``2k``, ``2k + 1``) that this module used before, so that training runs
  are reproducible across the change (the tests compare with such a reference).
* **Why 16-ary (cache lines).** Sampling 512 from 10^6 walked the binary tree's 20 levels, about
  one cache line each and the lower ones in DRAM (168 ns a dependent miss on the 2-core
  development machine); the median ``sample(512)`` was about 100 us, 70 of them in the descent,
  and ``update_priorities(512)`` 80 to 90 us. The 16-ary tree has 5 levels below the root for
  2**20 leaves, its internal levels (0.56 MB) stay in cache (only the 8 MB leaf level misses), and
  a level costs two adjacent cache lines; the draws descend in lock-step, a level for the whole
  batch, and each draw's next block (and in the last level its storage row) is prefetched as soon
  as it is known, a batch ahead of its use. Measured on that machine (medians of 600 calls, old
  and new code alternating in one process, where they also evict each other's data):
  ``sample(512)`` 108 -> 65-70 us (1.6-1.7x), ``update_priorities(512)`` 90 -> 31 us (2.9x); run
  alone (the training benchmark's loop) 100 -> 53 us and 79 -> 27 us. The descent is now bound by
  its arithmetic (about 17 us with everything in cache) rather than by misses; the rest is the 512
  ``pow`` calls of the weights (about 9 us), the row gather and the Python call. An 8-ary tree
  (one line a block, 7 levels) measured the same.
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
  so that gathering a batch touches two or three cache lines per transition (numba gather,
  fused with the descent in :func:`sample_rows`, one call per :meth:`PrioritizedReplay.sample`);
  ``terminated`` is 1.0/0.0. Slot ``i`` of the ring is leaf ``i`` of the tree.
* ``eps = 1e-6`` by default: keeps every stored transition sampleable (``p_i > 0``) when its TD
  error is 0, and is far below the TD errors of a learning critic. ``alpha = 0.6``,
  ``beta0 = 0.4`` (the study's values, and the paper's for the proportional variant).
"""
from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from llvmlite import binding as llvm_binding
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

DEFAULT_ALPHA = 0.6
DEFAULT_EPS = 1e-6
DEFAULT_BETA0 = 0.4


# ---------------------------------------------------------------------------------------------
# Sum-tree kernels: a 16-ary tree, its levels one after another in one flat float64 array
# ---------------------------------------------------------------------------------------------

TREE_BRANCH = 16          # children per node, B (the kernels below are written for 16 = 2**4)
_LOG_B = 4
_U = numba.uint64         # unsigned indices: no negative-index wraparound test per load
_NO_ROWS = np.zeros((0, 0), dtype=np.float64)     # "no rows to prefetch" (sample_stratified)
# llvm.prefetch is overloaded on the pointer type (suffix .p0) from LLVM 15, when pointers
# became opaque; the llvmlite of older numba releases (LLVM 14) names it without a suffix
_PREFETCH_INTRINSIC = "llvm.prefetch.p0" if llvm_binding.llvm_version_info[0] >= 15 else "llvm.prefetch"


@intrinsic
def _prefetch(typingctx, arr, index):
    """Software prefetch (``prefetcht0``) of the cache line holding ``arr.flat[index]`` of a
    C-contiguous array: a hint only (no effect on any result, never faults)."""
    if not (isinstance(arr, types.Array) and arr.layout == "C" and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = builder.gep(ary.data, [context.cast(builder, args[1], idxty, types.intp)])
        ptr = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ptr.type, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, _PREFETCH_INTRINSIC)
        builder.call(fn, [ptr, i32(0), i32(3), i32(1)])     # read, keep in all levels, data
        return context.get_dummy_value()
    return types.void(arr, index), codegen


@numba.njit(cache=True, nogil=True)
def _level_size(cap2: int, depth: int, level: int) -> int:
    """Slots of level ``level`` (0: the root's block, ``depth``: the leaves): the number of
    nodes ``cap2 / 16**(depth - level)``, at least 16 (then padded with zeros), so that every
    level starts on a multiple of 16 slots."""
    if level == 0:
        return TREE_BRANCH
    s = cap2 >> (_LOG_B * (depth - level))
    return s if s > TREE_BRANCH else TREE_BRANCH


@numba.njit(cache=True, nogil=True)
def _n_slots(m: int) -> int:
    """Length of the sum-tree array for 2**m leaf slots."""
    depth = (m + _LOG_B - 1) // _LOG_B
    n = 0
    for level in range(depth + 1):
        n += _level_size(1 << m, depth, level)
    return n


@numba.njit(cache=True, nogil=True)
def _shape_of(n_slots: int) -> tuple[int, int]:
    """(cap2, depth) of a sum-tree array of ``n_slots`` slots (the inverse of ``_n_slots``)."""
    m = _LOG_B
    while _n_slots(m) < n_slots:
        m += 1
    return 1 << m, (m + _LOG_B - 1) // _LOG_B


def tree_levels(capacity: int) -> list[tuple[int, int]]:
    """Layout of the sum tree for ``capacity`` leaves: (offset, slots) of levels 0 (the root's
    block; the root is slot 0) to ``depth`` (the leaves, ``cap2`` slots). Node ``j`` of level
    ``l`` is slot ``offset_l + j``; its children are slots ``offset_{l+1} + 16 j + c``, c < 16.
    The max tree holds levels 0 .. depth - 1 at the same offsets."""
    m = max(int(capacity - 1).bit_length(), _LOG_B)
    depth = (m + _LOG_B - 1) // _LOG_B
    levels, off = [], 0
    for level in range(depth + 1):
        size = int(_level_size(1 << m, depth, level))
        levels.append((off, size))
        off += size
    return levels


@numba.njit(cache=True, nogil=True, inline="always")
def _s2(t: np.ndarray, p: int) -> float:
    return t[p] + t[p + _U(1)]


@numba.njit(cache=True, nogil=True, inline="always")
def _s4(t: np.ndarray, p: int) -> float:
    return _s2(t, p) + _s2(t, p + _U(2))


@numba.njit(cache=True, nogil=True, inline="always")
def _s8(t: np.ndarray, p: int) -> float:
    return _s4(t, p) + _s4(t, p + _U(4))


@numba.njit(cache=True, nogil=True, inline="always")
def _block_sum(t: np.ndarray, p: int) -> float:
    """Sum of the 16 children t[p:p+16] in binary-tree order, ((t0 + t1) + (t2 + t3)) + ...:
    bit for bit the node of a binary sum tree over them."""
    q = _U(p)
    return _s8(t, q) + _s8(t, q + _U(8))


@numba.njit(cache=True, nogil=True, inline="always")
def _block_max(t: np.ndarray, p: int) -> float:
    m = t[p]
    for c in range(1, TREE_BRANCH):
        x = t[p + c]
        m = x if x > m else m
    return m


@numba.njit(cache=True, nogil=True, inline="always")
def _go_right(sl: float, sr: float, v: float) -> tuple[bool, float]:
    """One decision of the binary tree: right when ``v`` lies past the left half and the right
    half has mass; ``v`` then loses the left half's mass. (The binary rule also goes right when
    the left half is empty; for ``v >= 0`` that case is included here, and subtracting 0 leaves
    ``v`` unchanged. ``v`` stays >= 0: ``v - sl`` with ``v >= sl`` never rounds below 0.)"""
    right = (v >= sl) & (sr > 0.0)
    return right, (v - sl if right else v)


@numba.njit(cache=True, nogil=True, inline="always")
def _choose_child(t: np.ndarray, p: int, v: float) -> tuple[int, float]:
    """Which of the 16 children t[p:p+16] holds ``v`` >= 0 (in a node with mass), and the
    remainder of ``v`` in it: the 4 decisions of the binary tree that the block stands for,
    made on the same binary-order partial sums (pairs, quads, halves) and subtracting the same
    values in the same order, so that the result is bit for bit a binary-tree descent's.

    The 16 values are loaded (two cache lines) and summed in registers. Written this way LLVM
    makes the first decision a branch and the others selects; measured faster than fully
    branch-free forms (about 54 against 48 us per sample of 512, in which a draw's decisions
    are a serial chain) and than fully branching ones (56 us)."""
    q = _U(p)
    c0, c1, c2, c3 = t[q], t[q + _U(1)], t[q + _U(2)], t[q + _U(3)]
    c4, c5, c6, c7 = t[q + _U(4)], t[q + _U(5)], t[q + _U(6)], t[q + _U(7)]
    c8, c9, c10, c11 = t[q + _U(8)], t[q + _U(9)], t[q + _U(10)], t[q + _U(11)]
    c12, c13, c14, c15 = t[q + _U(12)], t[q + _U(13)], t[q + _U(14)], t[q + _U(15)]
    p0, p1, p2, p3 = c0 + c1, c2 + c3, c4 + c5, c6 + c7
    p4, p5, p6, p7 = c8 + c9, c10 + c11, c12 + c13, c14 + c15
    q0, q1, q2, q3 = p0 + p1, p2 + p3, p4 + p5, p6 + p7
    r1, v = _go_right(q0 + q1, q2 + q3, v)
    r2, v = _go_right(q2 if r1 else q0, q3 if r1 else q1, v)
    if r1:
        sl, sr = (p6, p7) if r2 else (p4, p5)
    else:
        sl, sr = (p2, p3) if r2 else (p0, p1)
    r3, v = _go_right(sl, sr, v)
    k = q + _U(8) * _U(r1) + _U(4) * _U(r2) + _U(2) * _U(r3)
    r4, v = _go_right(t[k], t[k + _U(1)], v)
    return 8 * int(r1) + 4 * int(r2) + 2 * int(r3) + int(r4), v


@numba.njit(cache=True, nogil=True, inline="always")
def _refresh_node(sum_tree: np.ndarray, max_tree: np.ndarray, src: np.ndarray, off_l: int, off_c: int,
                  n: int) -> None:
    """Recompute node ``n`` of the level at ``off_l`` from its 16 children at ``off_c``: their
    binary-order sum, and the max of ``src`` there (the leaves for the lowest internal level, the
    max tree above it)."""
    p = off_c + TREE_BRANCH * n
    sum_tree[off_l + n] = _block_sum(sum_tree, p)
    max_tree[off_l + n] = _block_max(src, p)


@numba.njit(cache=True, nogil=True)
def _fix_ancestors(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray) -> None:
    """Recompute the sums and maxima of every ancestor of ``leaves`` from their children, one
    level at a time for the whole batch, bottom-up. A node is a pure function of its children,
    so this gives exactly what updating the leaves one by one gives; a node shared by several
    leaves is recomputed once where that is cheap to see (the small top levels, and repeats
    next to each other, e.g. the consecutive slots of ``add_batch``)."""
    cap2, depth = _shape_of(sum_tree.shape[0])
    n_leaves = leaves.shape[0]
    nodes = np.empty(n_leaves, dtype=np.int64)
    for k in range(n_leaves):
        nodes[k] = leaves[k] >> _LOG_B
    off_c = sum_tree.shape[0] - cap2             # the children's level: first the leaves
    for level in range(depth - 1, -1, -1):
        size = _level_size(cap2, depth, level)
        off_l = off_c - size
        src = sum_tree if level == depth - 1 else max_tree      # the maxima of the children
        if size < n_leaves:
            dirty = np.zeros(size, dtype=np.bool_)
            for k in range(n_leaves):
                dirty[nodes[k]] = True
                nodes[k] >>= _LOG_B
            for n in range(size):
                if dirty[n]:
                    _refresh_node(sum_tree, max_tree, src, off_l, off_c, n)
        else:
            prev = -1
            for k in range(n_leaves):
                n = nodes[k]
                if n != prev:
                    _refresh_node(sum_tree, max_tree, src, off_l, off_c, n)
                    prev = n
                nodes[k] = n >> _LOG_B
        off_c = off_l


@numba.njit(cache=True, nogil=True)
def tree_update(sum_tree: np.ndarray, max_tree: np.ndarray, leaf: int, value: float) -> None:
    """Set leaf ``leaf`` to ``value`` (= p**alpha) and recompute its ancestors' sums and maxima."""
    cap2, depth = _shape_of(sum_tree.shape[0])
    off_c = sum_tree.shape[0] - cap2
    sum_tree[off_c + leaf] = value
    n = leaf
    for level in range(depth - 1, -1, -1):
        off_l = off_c - _level_size(cap2, depth, level)
        n >>= _LOG_B
        _refresh_node(sum_tree, max_tree, sum_tree if level == depth - 1 else max_tree, off_l, off_c, n)
        off_c = off_l


@numba.njit(cache=True, nogil=True)
def tree_update_batch(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray,
                      values: np.ndarray) -> None:
    """Set leaf ``leaves[k]`` to ``values[k]`` in order (for a repeated leaf the last value
    wins), then recompute the ancestors: the same tree as ``tree_update`` pair by pair."""
    off = sum_tree.shape[0] - _shape_of(sum_tree.shape[0])[0]
    for k in range(leaves.shape[0]):
        sum_tree[off + leaves[k]] = values[k]
    _fix_ancestors(sum_tree, max_tree, leaves)


@numba.njit(cache=True, nogil=True)
def tree_fill(sum_tree: np.ndarray, max_tree: np.ndarray, leaves: np.ndarray, value: float) -> None:
    """Set all ``leaves`` to the same ``value``."""
    off = sum_tree.shape[0] - _shape_of(sum_tree.shape[0])[0]
    for k in range(leaves.shape[0]):
        sum_tree[off + leaves[k]] = value
    _fix_ancestors(sum_tree, max_tree, leaves)


@numba.njit(cache=True, nogil=True)
def tree_total(sum_tree: np.ndarray) -> float:
    """Sum of all leaves, sum_k p_k**alpha."""
    return sum_tree[0]


@numba.njit(cache=True, nogil=True)
def tree_max(max_tree: np.ndarray) -> float:
    """Largest leaf, max_k p_k**alpha (0 for an empty tree)."""
    return max_tree[0]


@numba.njit(cache=True, nogil=True)
def find_prefix(sum_tree: np.ndarray, value: float) -> int:
    """Index of the leaf whose cumulative interval [C_{i-1}, C_i) contains ``value``.

    ``value`` should lie in [0, total); a value at or past the total returns the last
    non-empty leaf, a negative one the first. Children with zero mass are never entered, so an
    empty slot is never returned (unless the whole tree is empty: then the last slot,
    ``cap2 - 1``, as the binary tree did)."""
    cap2, depth = _shape_of(sum_tree.shape[0])
    if not sum_tree[0] > 0.0:
        return cap2 - 1
    if value < 0.0:                          # the binary tree's result for any value <= 0
        value = 0.0
    n = 0
    off_c = TREE_BRANCH
    for level in range(depth):
        o, value = _choose_child(sum_tree, off_c + TREE_BRANCH * n, value)
        n = TREE_BRANCH * n + o
        off_c += _level_size(cap2, depth, level + 1)
    return n


@numba.njit(cache=True, nogil=True)
def _draw(sum_tree: np.ndarray, uniforms: np.ndarray, n_stored: int, beta: float, rows: np.ndarray,
          out_leaves: np.ndarray, out_probs: np.ndarray, out_weights: np.ndarray) -> None:
    """The stratified draws of ``sample_stratified``. All draws descend in lock-step, one level
    at a time for the whole batch, and each draw's next block is prefetched as soon as it is
    known (it is read one level, i.e. a whole batch, later), so that the cache misses of the
    draws overlap. In the last level each draw's P(i) and unnormalised weight are computed and
    its row of ``rows`` (the packed storage, or a (0, 0) array) is prefetched for the gather."""
    batch = uniforms.shape[0]
    total = sum_tree[0]
    if not total > 0.0:
        raise ZeroDivisionError("the sum tree is empty (total priority 0)")
    cap2, depth = _shape_of(sum_tree.shape[0])
    segment = total / batch
    remaining = np.empty(batch, dtype=np.float64)
    nodes = out_leaves                       # holds node numbers during the descent
    for j in range(batch):
        v = (j + uniforms[j]) * segment
        if v >= total:                       # rounding at the top end
            v = np.nextafter(total, 0.0)
        remaining[j] = v
        nodes[j] = 0
    off_c = TREE_BRANCH
    for level in range(depth - 1):           # one level for all draws
        off_next = off_c + _level_size(cap2, depth, level + 1)
        for j in range(batch):
            n = nodes[j]
            o, v = _choose_child(sum_tree, off_c + TREE_BRANCH * n, remaining[j])
            remaining[j] = v
            n = TREE_BRANCH * n + o
            nodes[j] = n
            _prefetch(sum_tree, off_next + TREE_BRANCH * n)          # its children's block
            _prefetch(sum_tree, off_next + TREE_BRANCH * n + 8)
        off_c = off_next
    width = rows.shape[1]
    step = max(64 // rows.itemsize, 1)
    for j in range(batch):                   # the leaves, their weights, their rows' lines
        n = nodes[j]
        o, v = _choose_child(sum_tree, off_c + TREE_BRANCH * n, remaining[j])
        n = TREE_BRANCH * n + o
        nodes[j] = n
        for c in range(0, width, step):
            _prefetch(rows, n * width + c)
        if width > 0:
            _prefetch(rows, n * width + width - 1)
        prob = sum_tree[off_c + n] / total
        out_probs[j] = prob
        out_weights[j] = (n_stored * prob) ** (-beta)
    w_max = 0.0
    for j in range(batch):
        if out_weights[j] > w_max:
            w_max = out_weights[j]
    for j in range(batch):
        out_weights[j] /= w_max


@numba.njit(cache=True, nogil=True)
def sample_stratified(sum_tree: np.ndarray, uniforms: np.ndarray, n_stored: int, beta: float,
                      out_leaves: np.ndarray, out_probs: np.ndarray, out_weights: np.ndarray) -> None:
    """Stratified proportional sampling of ``len(uniforms)`` leaves, with their IS weights.

    Segment j is [j * total / B, (j + 1) * total / B); its draw is (j + uniforms[j]) * total / B,
    and its leaf is the one ``find_prefix`` returns for that value. The B descents run in
    lock-step (see ``_draw``). Writes the leaves, P(i) = leaf / total and
    w_i = (N P(i))**(-beta) / max over the batch."""
    _draw(sum_tree, uniforms, n_stored, beta, _NO_ROWS, out_leaves, out_probs, out_weights)


@numba.njit(cache=True, nogil=True)
def gather_rows(storage: np.ndarray, indices: np.ndarray, out: np.ndarray) -> None:
    """out[k] = storage[indices[k]] (row copy, one packed transition per row)."""
    width = storage.shape[1]
    for k in range(indices.shape[0]):
        i = indices[k]
        for c in range(width):
            out[k, c] = storage[i, c]


@numba.njit(cache=True, nogil=True)
def sample_rows(sum_tree: np.ndarray, storage: np.ndarray, uniforms: np.ndarray, n_stored: int,
                beta: float, out_leaves: np.ndarray, out_weights: np.ndarray, out_rows: np.ndarray) -> None:
    """``sample_stratified`` and ``gather_rows`` in one call, what :meth:`PrioritizedReplay.sample`
    runs: the leaves, their IS weights, and out_rows[k] = storage[out_leaves[k]] (the rows are
    prefetched during the descent's last level)."""
    probs = np.empty(uniforms.shape[0], dtype=np.float64)
    _draw(sum_tree, uniforms, n_stored, beta, storage, out_leaves, probs, out_weights)
    gather_rows(storage, out_leaves, out_rows)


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
    off = sum_tree.shape[0] - _shape_of(sum_tree.shape[0])[0]
    for k in range(leaves.shape[0]):
        sum_tree[off + leaves[k]] = (abs(td_abs[k]) + eps) ** alpha
    _fix_ancestors(sum_tree, max_tree, leaves)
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


def _aligned_zeros(n: int, align: int = 128) -> np.ndarray:
    """Zeroed float64 array of ``n`` whose first element sits on an ``align``-byte boundary (a
    view into a slightly larger allocation), so that every 16-child block is two cache lines."""
    raw = np.zeros(n + align // 8, dtype=np.float64)
    skip = (-raw.ctypes.data % align) // 8
    return raw[skip:skip + n]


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
        levels = tree_levels(self.capacity)
        self._leaf0, self.cap2 = levels[-1]           # first leaf's slot, leaf slots (2**m)
        self.depth = len(levels) - 1                  # levels below the root
        self.sum_tree = _aligned_zeros(self._leaf0 + self.cap2)
        self.max_tree = _aligned_zeros(self._leaf0)   # levels 0 .. depth-1 (the leaves: sum_tree)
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
        return self.sum_tree[self._leaf0:self._leaf0 + self.capacity]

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
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        uniforms = rng.random(batch)
        idx = np.empty(batch, dtype=np.int64)
        weights = np.empty(batch, dtype=np.float64)
        block = np.empty((batch, self.row_width), dtype=self.storage.dtype)
        sample_rows(self.sum_tree, self.storage, uniforms, self.size, float(beta), idx, weights, block)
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

"""Prioritized replay (controllers/learning/replay.py) against independent numpy/scipy references."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from controllers.learning.replay import (PrioritizedReplay, beta_schedule, find_prefix, sample_stratified,
                                tree_levels, tree_update, tree_update_batch, twin_td_abs)

ALPHA = 0.6
EPS = 1e-6


def filled(capacity: int, n: int, obs_dim: int = 3, act_dim: int = 2, seed: int = 0,
           **kw) -> PrioritizedReplay:
    rng = np.random.default_rng(seed)
    buf = PrioritizedReplay(capacity, obs_dim, act_dim, **kw)
    buf.add_batch(rng.normal(size=(n, obs_dim)), rng.normal(size=(n, act_dim)), rng.normal(size=n),
                  rng.normal(size=(n, obs_dim)), rng.random(n) < 0.1)
    return buf


def expected_probs(td: np.ndarray, alpha: float = ALPHA, eps: float = EPS) -> np.ndarray:
    p = (np.abs(td) + eps) ** alpha
    return p / p.sum()


def pairwise_sum(x: np.ndarray) -> np.ndarray:
    """Sums of the rows of ``x`` (width a power of two) in binary-tree order."""
    while x.shape[-1] > 1:
        x = x[..., 0::2] + x[..., 1::2]
    return x[..., 0]


class BinarySumTree:
    """Independent reference: the classic binary sum tree (node 1 the root, node k's children
    2k and 2k + 1, leaves padded to a power of two), searched with the classic rule."""

    def __init__(self, leaves: np.ndarray) -> None:
        cap2 = 1 << max(int(len(leaves) - 1).bit_length(), 0)
        self.cap2 = cap2
        self.t = np.zeros(2 * cap2)
        self.t[cap2:cap2 + len(leaves)] = leaves
        size = cap2 // 2
        while size >= 1:
            self.t[size:2 * size] = self.t[2 * size:4 * size:2] + self.t[2 * size + 1:4 * size:2]
            size //= 2

    @property
    def total(self) -> float:
        return float(self.t[1])

    def find(self, v: float) -> int:
        node, t = 1, self.t
        while node < self.cap2:
            left = 2 * node
            if t[left] <= 0.0:
                node = left + 1
            elif v < t[left] or t[left + 1] <= 0.0:
                node = left
            else:
                v -= t[left]
                node = left + 1
        return node - self.cap2

    def sample(self, u: np.ndarray, n_stored: int, beta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        total = self.total
        seg = total / len(u)
        leaves = []
        for j, uj in enumerate(u):
            v = (float(j) + float(uj)) * seg
            if v >= total:
                v = float(np.nextafter(total, 0.0))
            leaves.append(self.find(v))
        leaves = np.array(leaves, dtype=np.int64)
        probs = self.t[self.cap2 + leaves] / total
        # scalar pow (libm, like the kernels; numpy's vectorised power may differ by an ulp)
        w = np.array([(n_stored * float(p)) ** (-beta) for p in probs])
        return leaves, probs, w / w.max()


# --- sampling distribution -----------------------------------------------------------------

@pytest.mark.parametrize("batch", [512, 1])
def test_sampling_frequencies_chisquare(batch: int) -> None:
    td = np.array([0.05, 0.3, 1.0, 2.0, 0.01, 5.0, 0.7, 0.0])
    buf = filled(8, 8)
    buf.update_priorities(np.arange(8), td)
    rng = np.random.default_rng(12345)
    n_samples = 200_000 if batch > 1 else 40_000
    counts = np.zeros(8, dtype=np.int64)
    for _ in range(n_samples // batch):
        idx, _, _ = buf.sample(batch, 0.4, rng)
        counts += np.bincount(idx, minlength=8)
    expected = expected_probs(td) * counts.sum()
    assert stats.chisquare(counts, expected).pvalue > 1e-3
    # the formula, not the study's prose: a larger |delta| is sampled more often
    assert counts[5] > counts[3] > counts[2] > counts[6] > counts[1] > counts[0] > counts[4]


def test_larger_td_gets_larger_probability() -> None:
    buf = filled(4, 4)
    buf.update_priorities(np.arange(4), np.array([0.1, 1.0, 10.0, 0.0]))
    P = buf.probabilities()
    assert P[2] > P[1] > P[0] > P[3] > 0.0


def test_find_prefix_matches_searchsorted() -> None:
    rng = np.random.default_rng(3)
    buf = filled(37, 37)        # not a power of two: padded empty leaves
    buf.update_priorities(np.arange(37), rng.exponential(size=37))
    leaves = buf.leaves().copy()
    leaves[[4, 5, 20]] = 0.0    # zero-mass leaves must never be returned
    from controllers.learning.replay import tree_update_batch
    tree_update_batch(buf.sum_tree, buf.max_tree, np.arange(37), leaves)
    cum = np.cumsum(leaves)
    values = np.concatenate([rng.random(5000) * cum[-1], cum[:-1], [0.0]])
    values = values[values < cum[-1]]
    for v in values:
        ref = int(np.searchsorted(cum, v, side="right"))   # first i with cum[i] > v
        got = find_prefix(buf.sum_tree, v)
        assert leaves[got] > 0.0
        # equal except where v sits on a rounding-level boundary
        assert got == ref or abs(cum[min(ref, got)] - v) < 1e-12 * cum[-1]


def with_leaves(leaves: np.ndarray) -> PrioritizedReplay:
    buf = filled(len(leaves), len(leaves))
    tree_update_batch(buf.sum_tree, buf.max_tree, np.arange(len(leaves)), leaves)
    return buf


@pytest.mark.parametrize("cap", [1, 5, 16, 37, 300, 4097])
def test_same_leaves_as_binary_tree(cap: int) -> None:
    """Bit for bit the classic binary tree's results: the total, find_prefix, and the leaves,
    P(i) and weights of stratified sampling, with zero slots (leading, inner, trailing), ties
    (equal priorities, values on the cumulative boundaries) and the top-end rounding case."""
    rng = np.random.default_rng(cap)
    leaves = rng.exponential(size=cap) ** 3
    leaves[rng.random(cap) < 0.2] = 0.0
    leaves[rng.random(cap) < 0.2] = 0.5                  # ties
    if cap > 3:
        leaves[[0, 1]] = 0.0                             # leading and trailing empty slots
        leaves[-2:] = 0.0
    leaves[cap // 2] = 0.25                              # at least one non-empty slot
    buf = with_leaves(leaves)
    ref = BinarySumTree(leaves)
    assert buf.total == ref.total                        # same float, not only close
    assert buf.max_leaf == leaves.max()
    cum = np.cumsum(leaves)
    values = np.concatenate([rng.random(2000) * ref.total, cum, [0.0, -1.0, ref.total, 2 * ref.total,
                                                                  np.nextafter(ref.total, 0.0)]])
    for v in values:
        got = find_prefix(buf.sum_tree, v)
        assert got == ref.find(max(v, 0.0))
        assert leaves[got] > 0.0
    top = 0                                              # draws that hit the top-end clamp
    for batch in [1, 2, 3, 10, 64, 512]:
        for u in (rng.random(batch), np.full(batch, np.nextafter(1.0, 0.0)), np.zeros(batch)):
            out_leaves, probs, w = np.empty(batch, np.int64), np.empty(batch), np.empty(batch)
            sample_stratified(buf.sum_tree, u, cap, 0.6, out_leaves, probs, w)
            r_leaves, r_probs, r_w = ref.sample(u, cap, 0.6)
            np.testing.assert_array_equal(out_leaves, r_leaves)
            np.testing.assert_array_equal(probs, r_probs)
            np.testing.assert_array_equal(w, r_w)
            assert np.all(leaves[out_leaves] > 0.0)
            top += sum((float(j) + float(uj)) * (ref.total / batch) >= ref.total for j, uj in enumerate(u))
    assert top > 0


def test_sample_equals_sample_indices_and_gather() -> None:
    buf = filled(3000, 2500)
    buf.update_priorities(np.arange(2500), np.random.default_rng(8).exponential(size=2500))
    idx, w, rows = buf.sample(512, 0.7, np.random.default_rng(3))
    idx2, w2 = buf.sample_indices(512, 0.7, np.random.default_rng(3))
    np.testing.assert_array_equal(idx, idx2)
    np.testing.assert_array_equal(w, w2)
    np.testing.assert_array_equal(rows.next_obs, buf.next_obs[idx])
    np.testing.assert_array_equal(rows.action, buf.action[idx])


def test_stratified_one_draw_per_segment() -> None:
    buf = filled(16, 16)
    buf.update_priorities(np.arange(16), np.linspace(0.1, 3.0, 16))
    leaves = buf.leaves()
    cum = np.cumsum(leaves)
    u = np.random.default_rng(5).random(64)
    out_leaves, probs, w = np.empty(64, np.int64), np.empty(64), np.empty(64)
    sample_stratified(buf.sum_tree, u, 16, 0.5, out_leaves, probs, w)
    draws = (np.arange(64) + u) * cum[-1] / 64
    np.testing.assert_array_equal(out_leaves, np.searchsorted(cum, draws, side="right"))
    assert np.all(np.diff(out_leaves) >= 0)      # segments are ordered


def test_sampling_reproducible_from_seed() -> None:
    buf = filled(1000, 700)
    buf.update_priorities(np.arange(700), np.random.default_rng(1).exponential(size=700))
    a = buf.sample(512, 0.4, np.random.default_rng(99))
    b = buf.sample(512, 0.4, np.random.default_rng(99))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[0].max() < 700                      # never an empty slot


# --- IS weights ------------------------------------------------------------------------------

@pytest.mark.parametrize("beta", [0.0, 0.4, 0.7, 1.0])
def test_is_weights_formula(beta: float) -> None:
    n = 300
    buf = filled(500, n)
    td = np.random.default_rng(2).exponential(size=n) * 3
    buf.update_priorities(np.arange(n), td)
    idx, w, rows = buf.sample(512, beta, np.random.default_rng(7))
    P = expected_probs(td)[idx]
    w_ref = (n * P) ** (-beta)
    w_ref /= w_ref.max()                         # normalised by the max over the batch
    np.testing.assert_allclose(w, w_ref, rtol=1e-10)
    assert w.max() == pytest.approx(1.0)
    np.testing.assert_array_equal(rows.obs, buf.obs[idx])
    np.testing.assert_array_equal(rows.reward, buf.reward[idx])
    np.testing.assert_array_equal(rows.terminated, buf.terminated[idx])


# --- tree consistency ------------------------------------------------------------------------

def test_total_after_many_random_updates() -> None:
    cap = 5000
    buf = filled(cap, cap)
    rng = np.random.default_rng(11)
    for _ in range(400):
        idx = rng.integers(0, cap, size=512)
        buf.update_priorities(idx, rng.exponential(size=512) * rng.choice([1e-4, 1.0, 1e3]))
    leaves = buf.leaves()
    assert buf.total == pytest.approx(np.sum(leaves), rel=1e-9)
    assert buf.max_leaf == np.max(leaves)
    # the 16-ary layout: every internal node is exactly the binary-order sum, and the max, of
    # its 16 children; the padding slots of a level are 0; the total is bit for bit the root
    # of a binary sum tree over the leaves
    t, m = buf.sum_tree, buf.max_tree
    levels = tree_levels(cap)
    assert len(t) == levels[-1][0] + levels[-1][1] and len(m) == levels[-1][0]
    for level, ((off, size), (off_c, size_c)) in enumerate(zip(levels[:-1], levels[1:])):
        assert off % 16 == 0 and size_c % 16 == 0
        kids = t[off_c:off_c + size_c].reshape(-1, 16)
        kids_max = (t if level == len(levels) - 2 else m)[off_c:off_c + size_c].reshape(-1, 16)
        n = kids.shape[0]
        np.testing.assert_array_equal(t[off:off + n], pairwise_sum(kids))
        np.testing.assert_array_equal(m[off:off + n], kids_max.max(axis=1))
        assert not t[off + n:off + size].any() and not m[off + n:off + size].any()
    assert buf.total == BinarySumTree(leaves).total


def test_batched_update_equals_one_by_one() -> None:
    """update_priorities (all leaves, then the ancestors level by level) gives the very same
    arrays as updating leaf by leaf, repeated indices included (the last value wins)."""
    cap = 5000
    a, b = filled(cap, cap), filled(cap, cap)
    rng = np.random.default_rng(13)
    for _ in range(20):
        idx = rng.integers(0, cap, size=512)
        idx[100:110] = idx[0]                            # repeats, adjacent and not
        idx[300] = idx[0]
        td = rng.exponential(size=512)
        a.update_priorities(idx, td)
        for i, d in zip(idx, td):
            tree_update(b.sum_tree, b.max_tree, int(i), (d + EPS) ** ALPHA)
        np.testing.assert_array_equal(a.sum_tree, b.sum_tree)
        np.testing.assert_array_equal(a.max_tree, b.max_tree)


def test_ring_buffer_overwrite_keeps_tree_consistent() -> None:
    cap = 10
    buf = PrioritizedReplay(cap, 1, 1, dtype=np.float64)
    rng = np.random.default_rng(4)
    ref_leaf = np.zeros(cap)
    for step in range(37):
        max_before = ref_leaf.max() if step > 0 else 1.0
        slot = buf.add([step], [0.0], float(step), [step + 1], False)
        assert slot == step % cap
        ref_leaf[slot] = max_before
        if step % 3 == 0:
            idx = rng.integers(0, buf.size, size=4)
            td = rng.exponential(size=4)
            buf.update_priorities(idx, td)
            for i, d in zip(idx, td):
                ref_leaf[i] = (d + EPS) ** ALPHA
        np.testing.assert_allclose(buf.leaves(), ref_leaf, rtol=1e-15)
        assert buf.total == pytest.approx(ref_leaf.sum(), rel=1e-12)
        assert buf.max_leaf == ref_leaf.max()
    assert len(buf) == cap
    # the newest 10 rewards are stored, in ring order
    np.testing.assert_array_equal(np.sort(buf.reward), np.arange(27, 37))
    assert buf.reward[36 % cap] == 36.0


def test_add_batch_wraps_and_larger_than_capacity() -> None:
    buf = PrioritizedReplay(8, 1, 1, dtype=np.float64)
    buf.add_batch(np.arange(5)[:, None], np.zeros((5, 1)), np.arange(5), np.zeros((5, 1)), np.zeros(5))
    slots = buf.add_batch(np.arange(5, 10)[:, None], np.zeros((5, 1)), np.arange(5, 10),
                          np.zeros((5, 1)), np.zeros(5))
    np.testing.assert_array_equal(slots, [5, 6, 7, 0, 1])
    assert len(buf) == 8 and buf.ptr == 2
    np.testing.assert_array_equal(buf.reward, [8, 9, 2, 3, 4, 5, 6, 7])
    buf.add_batch(np.arange(20)[:, None], np.zeros((20, 1)), np.arange(20), np.zeros((20, 1)), np.zeros(20))
    np.testing.assert_array_equal(np.sort(buf.reward), np.arange(12, 20))
    assert buf.total == pytest.approx(buf.leaves().sum(), rel=1e-12)


# --- priorities ------------------------------------------------------------------------------

def test_repeated_indices_last_value_wins() -> None:
    buf = filled(6, 6)
    buf.update_priorities(np.array([2, 4, 2, 2, 4, 1]), np.array([5.0, 1.0, 0.3, 7.0, 0.2, 2.0]))
    leaves = buf.leaves()
    assert leaves[2] == pytest.approx((7.0 + EPS) ** ALPHA, rel=1e-15)
    assert leaves[4] == pytest.approx((0.2 + EPS) ** ALPHA, rel=1e-15)
    assert leaves[1] == pytest.approx((2.0 + EPS) ** ALPHA, rel=1e-15)
    assert leaves[0] == 1.0                      # untouched: initial max priority
    assert buf.total == pytest.approx(leaves.sum(), rel=1e-14)


def test_new_transitions_get_max_priority() -> None:
    buf = PrioritizedReplay(10, 2, 1)
    buf.add(np.zeros(2), [0.0], 0.0, np.zeros(2), False)
    assert buf.leaves()[0] == 1.0                # the first one at 1.0
    buf.add_batch(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros(3), np.zeros((3, 2)), np.zeros(3))
    np.testing.assert_array_equal(buf.leaves()[:4], 1.0)
    buf.update_priorities(np.arange(4), np.array([0.1, 9.0, 0.5, 0.2]))
    top = (9.0 + EPS) ** ALPHA
    buf.add(np.zeros(2), [0.0], 0.0, np.zeros(2), False)
    assert buf.leaves()[4] == pytest.approx(top, rel=1e-15)
    # lower the max: the next new transition gets the new max of what is stored
    buf.update_priorities(np.array([1, 4]), np.array([0.05, 0.05]))
    slots = buf.add_batch(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros(2), np.zeros((2, 2)), np.zeros(2))
    np.testing.assert_allclose(buf.leaves()[slots], (0.5 + EPS) ** ALPHA, rtol=1e-15)


def test_twin_critic_priority() -> None:
    buf = filled(4, 4)
    buf.update_priorities_twin(np.arange(4), np.array([0.1, -2.0, 0.5, 0.0]), np.array([-0.3, 1.0, 0.4, 0.0]))
    np.testing.assert_allclose(buf.leaves(), (np.array([0.3, 2.0, 0.5, 0.0]) + EPS) ** ALPHA, rtol=1e-15)
    np.testing.assert_array_equal(twin_td_abs([-1.0, 2.0], [0.5, -3.0]), [1.0, 3.0])


def test_update_rejects_bad_input() -> None:
    buf = filled(10, 5)
    before = buf.sum_tree.copy()
    with pytest.raises(IndexError):
        buf.update_priorities(np.array([0, 5]), np.array([3.0, 1.0]))   # slot 5 not filled yet
    with pytest.raises(ValueError):
        buf.update_priorities(np.array([0, 1]), np.array([3.0, np.inf]))
    np.testing.assert_array_equal(buf.sum_tree, before)         # nothing applied on bad input
    with pytest.raises(ValueError):
        buf.update_priorities(np.array([0, 1]), np.array([1.0]))
    with pytest.raises(ValueError):
        buf.update_priorities(np.array([0]), np.array([np.nan]))
    with pytest.raises(ValueError):
        PrioritizedReplay(10, 1, 1).sample(4, 0.4, np.random.default_rng(0))


# --- beta schedule ---------------------------------------------------------------------------

def test_beta_schedule() -> None:
    assert beta_schedule(0, 0.4, 1000) == pytest.approx(0.4)
    assert beta_schedule(500, 0.4, 1000) == pytest.approx(0.7)
    assert beta_schedule(1000, 0.4, 1000) == pytest.approx(1.0)
    assert beta_schedule(10**7, 0.4, 1000) == 1.0
    assert beta_schedule(-5, 0.4, 1000) == pytest.approx(0.4)
    assert beta_schedule(3, 0.4, 0) == 1.0
    steps = np.arange(0, 1200, 7)
    vals = np.array([beta_schedule(int(s), 0.4, 1000) for s in steps])
    np.testing.assert_allclose(vals, np.minimum(0.4 + 0.6 * steps / 1000, 1.0), rtol=1e-14)

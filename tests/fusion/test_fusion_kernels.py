"""The compiled pieces under the bank: random stream, assignment, running miss counts."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from darkpath.fusion import stream
from darkpath.fusion.association import optimal_assign
from darkpath.fusion.deletion import MissWindow
from darkpath.fusion.errors import FusionInputError


def test_stream_normals_are_standard_normal_including_the_tails() -> None:
    st = stream.new_stream(123)
    x = np.empty(2_000_000)
    stream.fill_normal(st, x)
    assert stats.kstest(x[:200_000], "norm").pvalue > 1e-3
    assert abs(x.mean()) < 5 / math.sqrt(x.size)
    assert abs(x.var() - 1.0) < 5 * math.sqrt(2 / x.size)
    # the ziggurat's base strip and tail (|x| > 3.44) are drawn by separate code paths
    for r in (2.0, 3.0, 3.5, 4.0):
        p = 2 * stats.norm.sf(r)
        n = int(np.count_nonzero(np.abs(x) > r))
        assert abs(n - p * x.size) < 5 * math.sqrt(p * x.size) + 2, (r, n, p * x.size)


def test_stream_uniforms_and_seeding() -> None:
    u = np.empty(200_000)
    stream.fill_uniform(stream.new_stream(5), u)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    a, b, c = (np.empty(8) for _ in range(3))
    stream.fill_normal(stream.new_stream(7), a)
    stream.fill_normal(stream.new_stream(7), b)
    stream.fill_normal(stream.new_stream(8), c)
    np.testing.assert_array_equal(a, b)  # a seed is a run
    assert not np.array_equal(a, c)


def _best_by_brute_force(cost: np.ndarray) -> tuple[int, float]:
    """(most allowed pairs, least total cost among those) over every one-to-one matching."""
    m, k = cost.shape
    best = (0, 0.0)
    for n in range(min(m, k), 0, -1):
        found = []
        for rows in itertools.combinations(range(m), n):
            for cols in itertools.permutations(range(k), n):
                c = cost[list(rows), list(cols)]
                if np.all(np.isfinite(c)):
                    found.append(float(c.sum()))
        if found:
            return n, min(found)
    return best


def test_optimal_assignment_is_optimal_on_random_gated_matrices() -> None:
    rng = np.random.default_rng(0)
    for _ in range(300):
        m, k = rng.integers(0, 6, 2)
        cost = rng.uniform(0, 5, (m, k))
        cost[rng.random((m, k)) < rng.uniform(0, 0.9)] = np.inf
        col = optimal_assign(cost)
        got = np.flatnonzero(col >= 0)
        assert len(set(col[got].tolist())) == got.size  # one-to-one
        assert np.all(np.isfinite(cost[got, col[got]]))  # only allowed pairs
        n, total = _best_by_brute_force(cost)
        assert got.size == n
        assert cost[got, col[got]].sum() == pytest.approx(total, abs=1e-9)


def test_assignment_blocks_keep_a_crowd_of_many_cheap() -> None:
    """100 people well apart: 100 one-by-one blocks, each measurement to its own filter."""
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 200, (100, 2))
    z = pos + rng.normal(0, 0.1, pos.shape)
    d = np.hypot(*(z[:, None] - pos[None]).transpose(2, 0, 1))
    col = optimal_assign(np.where(d < 1.25, d, np.inf))
    assert np.array_equal(col, np.arange(100))


def test_assignment_rejects_nan() -> None:
    with pytest.raises(FusionInputError, match="NaN"):
        optimal_assign(np.array([[np.nan, 1.0]]))


@pytest.mark.parametrize(("tau", "short"), [(10, 4), (5, 5), (3, 1)])
def test_running_miss_counts_equal_counting_the_window(tau: int, short: int) -> None:
    """Every active slot is pushed every frame (the tracker's contract); a freed slot is
    reset when it is reused."""
    rng = np.random.default_rng(tau)
    w = MissWindow(tau, 6, short)
    history: dict[int, list[bool]] = {s: [] for s in range(6)}
    slots = np.arange(6)
    for frame in range(60):
        if frame % 7 == 3:
            s = int(rng.integers(6))
            w.reset(np.array([s]))
            history[s] = []
        below = rng.random(6) < 0.5
        w.push(slots, below)
        for s in range(6):
            history[s].append(bool(below[s]))
            h = history[s]
            assert w.count(np.array([s]), tau)[0] == sum(h[-tau:])
            assert w.count(np.array([s]), short)[0] == sum(h[-short:])
            assert w.count(np.array([s]), 2)[0] == sum(h[-2:])


def test_leftover_clusters_are_the_radius_graphs_components() -> None:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from darkpath.fusion.initiation import cluster_frame

    rng = np.random.default_rng(3)
    for m in (0, 1, 2, 7, 60):
        xy = rng.uniform(0, 4, (m, 2))
        labels, n = cluster_frame(xy, 0.5)
        d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        i, j = np.nonzero(d < 0.5)
        n_ref, ref = connected_components(coo_matrix((np.ones(i.size), (i, j)), shape=(m, m)))
        assert n == n_ref
        # same partition: labels map one-to-one onto the reference labels
        pairs = set(zip(labels.tolist(), ref.tolist(), strict=True))
        assert len(pairs) == n == len({a for a, _ in pairs}) == len({b for _, b in pairs})

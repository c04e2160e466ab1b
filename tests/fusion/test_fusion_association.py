"""Nearest-neighbour hard gating: the 1.5σ rule, its floor, hard one-to-one assignment."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest

from darkpath.fusion.association import (
    GateParams,
    associate,
    distance_matrices,
    greedy_assign,
    optimal_assign,
)
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.initiation import Births
from darkpath.fusion.params import FilterParams, TrackerParams
from darkpath.fusion.tracker import Tracker

Assignment = Literal["optimal", "greedy"]
BOTH: tuple[Assignment, ...] = ("optimal", "greedy")


def _iso(*spreads: float) -> np.ndarray:
    return np.stack([np.eye(2) * s * s for s in spreads])


@pytest.mark.parametrize("assignment", BOTH)
def test_the_one_and_a_half_sigma_rule(assignment: Assignment) -> None:
    # A wide filter: S = (1.0² + 0.15²) I, so 1.5σ is 1.5·sqrt(1.0225) = 1.517 m.
    gp = GateParams(sigma=0.15, sigmas=1.5, floor_m=0.0, assignment=assignment)
    mean = np.zeros((1, 2))
    s = np.sqrt(1.0 + 0.15**2)
    inside = np.array([[1.45 * s, 0.0]])
    outside = np.array([[0.0, 1.55 * s]])
    assert associate(inside, mean, _iso(1.0), gp).tolist() == [0]
    assert associate(outside, mean, _iso(1.0), gp).tolist() == [-1]
    _, mahal = distance_matrices(inside, mean, _iso(1.0), 0.15)
    assert mahal[0, 0] == pytest.approx(1.45)


def test_mahalanobis_uses_the_particle_covariance_shape() -> None:
    cov = np.array([[[1.0, 0.0], [0.0, 0.01]]])  # long in x, thin in y
    gp = GateParams(0.1, 1.5, 0.0)
    assert associate(np.array([[1.2, 0.0]]), np.zeros((1, 2)), cov, gp).tolist() == [0]
    assert associate(np.array([[0.0, 0.3]]), np.zeros((1, 2)), cov, gp).tolist() == [-1]


def test_the_floor_keeps_a_compact_filter_fed() -> None:
    # spread 0.02 m: 1.5σ of S is 1.5·sqrt(0.02² + 0.15²) = 0.227 m
    z = np.array([[0.4, 0.0]])
    assert associate(z, np.zeros((1, 2)), _iso(0.02), GateParams(0.15, floor_m=0.0)).tolist() == [-1]
    assert associate(z, np.zeros((1, 2)), _iso(0.02), GateParams(0.15, floor_m=0.5)).tolist() == [0]


@pytest.mark.parametrize("assignment", BOTH)
def test_two_close_filters_one_measurement_feeds_only_the_closer(assignment: Assignment) -> None:
    gp = GateParams(assignment=assignment)
    means = np.array([[0.0, 0.0], [0.3, 0.0]])
    out = associate(np.array([[0.2, 0.05]]), means, _iso(0.2, 0.2), gp)
    assert out.tolist() == [1]


@pytest.mark.parametrize("assignment", BOTH)
def test_one_camera_frame_gives_a_filter_at_most_one_measurement(assignment: Assignment) -> None:
    gp = GateParams(assignment=assignment)
    z = np.array([[0.1, 0.0], [0.3, 0.0], [5.0, 5.0]])
    out = associate(z, np.zeros((1, 2)), _iso(0.3), gp)
    assert out.tolist() == [0, -1, -1]  # closest wins; the other is left for initiation


def test_conflicts_go_to_the_next_gated_filter() -> None:
    means = np.array([[0.0, 0.0], [1.0, 0.0]])
    z = np.array([[0.45, 0.0], [0.4, 0.0]])  # both nearest to filter 0
    for assignment in BOTH:
        out = associate(z, means, _iso(0.3, 0.3), GateParams(assignment=assignment))
        assert sorted(out.tolist()) == [0, 1]
        assert out[1] == 0  # the closer one keeps filter 0


def test_optimal_finds_more_pairs_than_greedy_where_greedy_blocks() -> None:
    # Greedy pairs row 0 with column 0 (cost 1) and leaves row 1 without its only column.
    cost = np.array([[1.0, 1.5], [1.2, np.inf]])
    assert greedy_assign(cost).tolist() == [0, -1]
    assert optimal_assign(cost).tolist() == [1, 0]


def test_bad_shapes_are_named() -> None:
    with pytest.raises(FusionInputError, match="z must be"):
        associate(np.zeros((3,)), np.zeros((1, 2)), _iso(0.1))
    with pytest.raises(FusionInputError, match="cov must be"):
        associate(np.zeros((1, 2)), np.zeros((2, 2)), _iso(0.1))
    with pytest.raises(FusionInputError, match="assignment"):
        GateParams(assignment="soft")  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [3, 4, 5, 6])
def test_one_person_seen_by_two_cameras_does_not_keep_two_filters(seed: int) -> None:
    """Start two filters on one walker (by hand, as initiation could from two cameras'
    measurements); one must go and the other stay on him. When the duplicate rule removes
    one (rather than starvation, when one filter wins all his measurements), the older
    stays."""
    p = TrackerParams(filter=FilterParams(seed=seed))
    tr = Tracker(p)
    rng = np.random.default_rng(seed)
    births = Births(
        xy=np.array([[0.0, 0.0], [0.2, 0.0]]), t=np.zeros(2), velocity=np.array([[1, 0], [1, 0]],
        dtype=float), baseline_s=np.ones(2), hits=np.full(2, 5), marker_sum=np.zeros(2),
        marker_count=np.ones(2, dtype=np.int64),
    )
    tr.store.add_births(births, 2, p.gate.sigma, p.initiation.speed_sigma_mps, p.deletion.confirm_hits)
    assert len(tr.bank.slots()) == 2
    for k in range(1, 60):
        t = k / 15.0
        truth = np.array([[t * 1.0, 0.0]])
        for cam, off in (("a", 0.0), ("b", 0.003)):
            z = truth + rng.normal(0, 0.15, (1, 2))
            tr.push(cam, k, t + off, z, np.zeros(1))
        table = tr.cycle(t + 0.003)
    assert len(table) == 1
    if tr.counters["tracks_merged"]:
        assert table.ids[0] == 1  # the duplicate rule keeps the older filter
    assert np.hypot(*(table.mean[0] - [59 / 15.0, 0.0])) < 0.3
    assert tr.counters["tracks_merged"] + tr.counters["tracks_deleted"] >= 1

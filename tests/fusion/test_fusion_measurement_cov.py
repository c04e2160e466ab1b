"""Each measurement's own ground covariance (Batch.cov): the gate, eq. 20, the boundary check,
and two cameras' ray-long blobs of one person."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.fusion.association import gated_distances
from darkpath.fusion.bank import ParticleBank
from darkpath.fusion.feeder import COV_MAX_M, checked_cov, parse_batch
from darkpath.fusion.params import GateParams, TrackerParams
from darkpath.fusion.tracker import Tracker


def _long(sd_along: float, sd_across: float, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([sd_along**2, sd_across**2]) @ rot.T


def test_isotropic_covariances_weight_as_the_scalar_sigma() -> None:
    rng = np.random.default_rng(0)
    a, b = ParticleBank(200, seed=1), ParticleBank(200, seed=1)
    xy = rng.normal(size=(3, 2))
    sa, sb = a.add(xy, 0.0), b.add(xy, 0.0)  # the same seed: the same particles
    z = rng.normal(size=(3, 2))
    la = a.update(sa, z, 0.4)
    lb = b.update(sb, z, np.broadcast_to(0.16 * np.eye(2), (3, 2, 2)))
    np.testing.assert_allclose(la, lb, rtol=1e-6)


def test_a_long_covariance_weights_along_its_axis_only() -> None:
    bank = ParticleBank(400, seed=2)
    s = bank.add(np.zeros((2, 2)), 0.0, pos_sigma=1.0)
    R = np.stack([_long(2.0, 0.1, 0.0)] * 2)  # long along x
    bank.update(s, np.array([[1.5, 0.0], [0.0, 1.5]]), R, resample=True)
    # the x offset barely moves the first, the y offset pulls the second most of the way
    assert abs(bank.mean[s[0], 0]) < 0.5 and abs(bank.mean[s[0], 1]) < 0.2
    assert bank.mean[s[1], 1] > 0.8


def test_the_gate_opens_along_the_measurement_s_ray() -> None:
    mean, cov = np.zeros((1, 2)), np.full((1, 2, 2), 0.0) + 0.01 * np.eye(2)
    z = np.array([[3.0, 0.0], [0.0, 3.0]])
    gate = GateParams()
    assert np.isinf(gated_distances(z, mean, cov, gate)).all()
    d = gated_distances(z, mean, cov, gate, np.stack([_long(2.5, 0.1, 0.0)] * 2))
    assert np.isfinite(d[0, 0]) and np.isinf(d[1, 0])


@pytest.mark.parametrize("bad", [
    np.full((2, 2, 2), np.nan),
    np.stack([np.eye(2), -np.eye(2)]),  # not positive definite
    np.stack([np.eye(2), np.array([[1.0, 2.0], [2.0, 1.0]])]),  # indefinite
    np.stack([np.eye(2), np.array([[1.0, 0.5], [0.0, 1.0]])]),  # not symmetric
    np.stack([np.eye(2), (2 * COV_MAX_M) ** 2 * np.eye(2)]),  # beyond the bound
    np.stack([np.eye(2), 1e-8 * np.eye(2)]),  # below the bound
    np.eye(2)[None],  # one row for two measurements
    "hostile",
])
def test_hostile_covariances_drop_the_batch_and_are_counted(bad: object) -> None:
    assert checked_cov(bad, 2) is None
    assert parse_batch("cam", 0, 1.0, np.zeros((2, 2)), cov=bad) == 2
    tr = Tracker(TrackerParams())
    assert not tr.push("cam", 0, 1.0, np.zeros((2, 2)), ground_cov=bad)  # type: ignore[arg-type]
    assert tr.counters["batches_malformed"] == 1


def test_a_good_covariance_is_kept_and_absent_means_sigma() -> None:
    R = np.stack([0.04 * np.eye(2), _long(1.0, 0.2, 0.3)])
    b = parse_batch("cam", 0, 1.0, np.zeros((2, 2)), cov=R)
    assert not isinstance(b, int) and b.cov is not None
    np.testing.assert_allclose(b.cov, R)
    b0 = parse_batch("cam", 0, 1.0, np.zeros((2, 2)))
    assert not isinstance(b0, int) and b0.cov is None


def _run(with_cov: bool, seed: int) -> float:
    """A person walking along x, seen by two cameras whose ground points err along their own
    rays (camera a looks along x, camera b along y) by 1.2 m std; mean track error."""
    rng = np.random.default_rng(seed)
    tr = Tracker(TrackerParams())
    Ra, Rb = _long(1.2, 0.08, 0.0), _long(1.2, 0.08, np.pi / 2)
    errs = []
    for f in range(150):
        t = f / 15.0
        truth = np.array([0.5 * t, 2.0])
        for cam, R in (("a", Ra), ("b", Rb)):
            z = truth + rng.multivariate_normal([0, 0], R)
            tr.push(cam, f, t, z[None], ground_cov=R[None] if with_cov else None)
        tab = tr.cycle(t)
        if f > 30:
            d = np.hypot(*(tab.mean - truth).T) if len(tab) else np.array([np.inf])
            errs.append(float(d.min()))
    return float(np.mean(errs))


def test_two_cameras_rays_pin_a_person_down() -> None:
    with_cov = np.mean([_run(True, s) for s in range(2)])
    without = np.mean([_run(False, s) for s in range(2)])
    assert with_cov < 0.25
    assert with_cov < 0.6 * without


def test_a_late_measurement_refines_the_past_by_its_own_covariance() -> None:
    from darkpath.fusion.history import HistoryRing
    from darkpath.fusion.late import refine_history

    def refined(zcov: np.ndarray | None) -> np.ndarray:
        ring = HistoryRing(4, 1)
        ring.push(np.array([0]), np.array([1.0]), np.array([[0.0, 0.0]]), np.array([0.5]))
        n = refine_history(ring, np.array([0]), 1.0, np.array([[0.6, 0.0]]), GateParams(), 0.05, zcov)
        assert n == 1
        return ring.get(0)[-1]

    sure, vague = refined(np.array([0.01 * np.eye(2)])), refined(np.array([4.0 * np.eye(2)]))
    assert sure[1] > 0.55 and vague[1] < 0.1  # a sure measurement takes the sample, a vague one not
    assert sure[3] < vague[3]

"""The particle filter bank: resampling, prediction, eq. 20, moments, slots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from darkpath.fusion.bank import CONSTANT_VELOCITY, RANDOM_WALK, ParticleBank, spread_of
from darkpath.fusion.errors import FusionInputError


def _reference_systematic(w: np.ndarray, u: float) -> np.ndarray:
    """Textbook systematic resampling for one row (search in the cumulative sum)."""
    c = np.cumsum(w) / w.sum()
    c[-1] = 1.0
    return np.searchsorted(c, (np.arange(w.shape[0]) + u) / w.shape[0], side="right")


def systematic_resample(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.stack([_reference_systematic(w[k], u[k]) for k in range(w.shape[0])])


def test_bank_resampling_is_unbiased() -> None:
    """E[count_i] = P·w_i; systematic resampling keeps every count within 1 of it."""
    p, runs = 40, 400
    bank = ParticleBank(p, RANDOM_WALK, capacity=runs, dtype=np.float64)
    slots = bank.add(np.zeros((runs, 2)), 0.0, pos_sigma=1.0)
    ids = np.broadcast_to(np.arange(p, dtype=np.float64), (runs, p))
    bank.state[slots, :, 0] = ids  # x = particle index: ancestors readable after resampling
    bank.state[slots, :, 1] = 0.0
    bank.update(slots, np.full((runs, 2), [p / 2, 0.0]), 8.0)
    w = np.exp(bank.log_weight[slots[0]])
    bank.update(slots, np.full((runs, 2), [p / 2, 0.0]), 1e6, resample=True,
                u=np.random.default_rng(2).random(runs))
    counts = np.stack([np.bincount(r.astype(np.int64), minlength=p)
                       for r in bank.state[slots, :, 0]])
    assert np.all(np.abs(counts - p * w) < 1.0 + 1e-6)
    assert np.all(np.abs(counts.mean(axis=0) - p * w) < 5 * 0.5 / math.sqrt(runs))


def test_random_walk_variance_scales_with_each_filters_dt() -> None:
    np.random.default_rng(3)
    bank = ParticleBank(20000, RANDOM_WALK, capacity=2, dtype=np.float64)
    slots = bank.add(np.zeros((2, 2)), 0.0, pos_sigma=0.0)
    bank.predict(slots, np.array([0.25, 1.0]), 0.5)  # q = 0.5 m/√s
    var = bank.state[slots, :, :2].var(axis=1)
    np.testing.assert_allclose(var[0], 0.25 * 0.25, rtol=0.05)
    np.testing.assert_allclose(var[1], 0.25 * 1.0, rtol=0.05)
    np.testing.assert_allclose(bank.time[slots], [0.25, 1.0])


def test_constant_velocity_moves_by_velocity_and_grows_velocity_spread() -> None:
    np.random.default_rng(4)
    bank = ParticleBank(20000, CONSTANT_VELOCITY, capacity=4, dtype=np.float64)
    slots = bank.add(np.array([[1.0, 2.0]]), 5.0, pos_sigma=0.0,
                     velocity=np.array([[1.5, -0.5]]), vel_sigma=0.0)
    bank.predict(slots, np.array([0.4]), 0.3)
    np.testing.assert_allclose(bank.mean[slots[0]], [1.6, 1.8], atol=0.01)
    v = bank.state[slots[0], :, 2:]
    np.testing.assert_allclose(v.var(axis=0), 0.3 * 0.4, rtol=0.05)  # q·dt
    np.testing.assert_allclose(bank.vel[slots[0]], [1.5, -0.5], atol=0.01)
    with pytest.raises(FusionInputError, match="dt >= 0"):
        bank.predict(slots, np.array([-0.1]), 0.3)


def test_update_is_eq20_and_returns_the_log_marginal() -> None:
    np.random.default_rng(5)
    bank = ParticleBank(1000, RANDOM_WALK, capacity=2, dtype=np.float64)
    slots = bank.add(np.array([[0.0, 0.0], [3.0, 3.0]]), 0.0, pos_sigma=0.3)
    pos = bank.state[slots, :, :2].copy()
    z = np.array([[0.1, -0.2], [3.5, 3.0]])
    sigma = 0.15
    lml = bank.update(slots, z, sigma)
    d2 = ((pos - z[:, None, :]) ** 2).sum(-1)
    lik = np.exp(-d2 / (2 * sigma**2)) / (2 * math.pi * sigma**2)
    np.testing.assert_allclose(lml, np.log(lik.mean(axis=1)), rtol=1e-9)
    w = np.exp(bank.log_weight[slots])
    np.testing.assert_allclose(w, lik / lik.sum(axis=1, keepdims=True), rtol=1e-6)


def test_moments_match_numpy_and_spread_is_rms_std() -> None:
    np.random.default_rng(6)
    bank = ParticleBank(5000, CONSTANT_VELOCITY, capacity=2, dtype=np.float64)
    slots = bank.add(np.array([[2.0, -1.0]]), 0.0, pos_sigma=0.5)
    bank.update(slots, np.array([[2.3, -1.0]]), 0.4)
    w = np.exp(bank.log_weight[slots[0]])
    xy = bank.state[slots[0], :, :2]
    mean, cov = bank.mean[slots], bank.cov[slots]
    np.testing.assert_allclose(mean[0], np.average(xy, axis=0, weights=w), atol=1e-9)
    np.testing.assert_allclose(cov[0], np.cov(xy.T, aweights=w, bias=True), atol=1e-9)
    assert spread_of(cov)[0] == pytest.approx(math.sqrt(np.trace(cov[0]) / 2))
    bank.update(slots, np.array([[2.3, -1.0]]), 0.4, resample=True)
    assert bank.uniform[slots[0]]
    np.testing.assert_allclose(bank.mean[slots[0]], bank.state[slots[0], :, :2].mean(axis=0))
    np.testing.assert_allclose(bank.cov[slots[0]], np.cov(bank.state[slots[0], :, :2].T, bias=True))


def test_slots_are_reused_and_capacity_grows_keeping_particles() -> None:
    np.random.default_rng(7)
    bank = ParticleBank(10, RANDOM_WALK, capacity=2)
    a = bank.add(np.array([[0.0, 0.0], [1.0, 1.0]]), 0.0)
    before = bank.state[a].copy()
    b = bank.add(np.array([[5.0, 5.0]]), 0.0)  # grows
    assert bank.capacity >= 3 and b[0] not in a
    np.testing.assert_array_equal(bank.state[a], before)
    bank.remove(a[:1])
    c = bank.add(np.array([[9.0, 9.0]]), 1.0)
    assert c[0] == a[0]  # a freed slot is reused
    assert bank.n_active == 3
    np.testing.assert_allclose(bank.mean[c[0]], [9.0, 9.0], atol=0.2)


def test_resampling_many_filters_at_once_keeps_each_filters_particles() -> None:
    np.random.default_rng(8)
    bank = ParticleBank(200, RANDOM_WALK, capacity=8)
    centres = np.arange(16, dtype=np.float64).reshape(8, 2) * 10
    slots = bank.add(centres, 0.0, pos_sigma=0.3)
    bank.update(slots, centres + 0.2, 0.15, resample=True)
    means = bank.state[slots, :, :2].mean(axis=1)
    assert np.all(np.hypot(*(means - centres).T) < 0.3)  # no particle crossed filters


def test_fused_update_resample_equals_update_then_resample() -> None:
    """The bank's one-pass weight-and-resample gives the particles that update followed by
    resample give with the same uniforms; a filter listed twice takes both measurements."""
    banks = []
    for _ in range(2):
        np.random.default_rng(11)
        bank = ParticleBank(400, CONSTANT_VELOCITY, capacity=4, dtype=np.float64)
        slots = bank.add(np.array([[0.0, 0.0], [2.0, 1.0], [5.0, 5.0]]), 0.0,
                         pos_sigma=0.4)
        banks.append((bank, slots))
    z = np.array([[0.1, 0.0], [2.2, 1.1], [0.0, 0.1]])
    (a, sa), (b, sb) = banks
    fs = sa[[0, 1, 0]]
    lml_a = a.update(fs, z, 0.2, resample=True, u=np.random.default_rng(5).random(3))
    before = b.state[sb[:2]].copy()
    lml_b = b.update(fs, z, 0.2)
    u = np.random.default_rng(5).random(3)  # one per measurement; the last one resamples
    idx = systematic_resample(np.exp(b.log_weight[sb[:2]]), u[[2, 1]])
    np.testing.assert_allclose(lml_a, lml_b)
    for k in range(2):
        np.testing.assert_array_equal(a.state[sa[k]], before[k][idx[k]])
    assert a.uniform[sa[:2]].all()  # resampled: uniform weights; the third is untouched
    np.testing.assert_array_equal(a.state[sa[2]], b.state[sb[2]])


def test_bank_resampling_matches_systematic_resample() -> None:
    """The compiled resampling picks the ancestors systematic_resample gives."""
    rng = np.random.default_rng(2)
    bank = ParticleBank(300, RANDOM_WALK, capacity=3, dtype=np.float64)
    slots = bank.add(rng.normal(size=(3, 2)), 0.0, pos_sigma=1.0)
    before = bank.state[slots].copy()
    twin = ParticleBank(300, RANDOM_WALK, capacity=3, dtype=np.float64)
    twin.add(rng.normal(size=(3, 2)), 0.0, pos_sigma=1.0)
    twin.state[slots] = before
    twin.update(slots, np.zeros((3, 2)), 0.5)
    w = np.exp(twin.log_weight[slots])
    idx = systematic_resample(w, np.random.default_rng(9).random(3))
    bank.update(slots, np.zeros((3, 2)), 0.5, resample=True, u=np.random.default_rng(9).random(3))
    for k in range(3):
        np.testing.assert_array_equal(bank.state[slots[k]], before[k][idx[k]])
    np.testing.assert_allclose(bank.log_weight[slots], -math.log(300))

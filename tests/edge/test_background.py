"""Background model, shadows and blobs on synthetic frames with known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.background import BackgroundError, BackgroundModel, train_w4
from darkpath.edge.blobs import foot_points
from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.schemas.config import BackgroundConfig, ShadowConfig

from .synth import floor, render

SHADOW = (220, 150, 300, 225)


def _pipeline(**bg: object) -> EdgePipeline:
    params = EdgeParams(background=BackgroundConfig(**{"train_frames": 30, "train_stride": 1, **bg}),
                        fps=10.0)
    return EdgePipeline(params)


def _train(p: EdgePipeline, base: np.ndarray, rng: np.random.Generator, noise: float) -> None:
    for _ in range(p.params.background.train_frames):
        assert p.state in ("training", "calibrating")
        assert len(p.process(render(base, rng, rect=None, noise=noise))) == 0
    assert p.state == "running"


def test_train_w4_ignores_an_object_passing_during_training() -> None:
    rng = np.random.default_rng(0)
    base = floor(0)
    frames = [render(base, rng, rect=(40 + 8 * i, 80, 60 + 8 * i, 140), noise=1.0)
              for i in range(30)]
    st = train_w4(np.stack(frames))
    # the object covered each pixel in at most 3 of 30 frames: the band stays tight there
    assert np.median(st.M.astype(int) - st.N) < 8
    assert np.percentile(st.M.astype(int) - st.N, 99) < 15
    assert np.abs(st.mean - base).max() < 4


@pytest.mark.parametrize("d_mode", ["global", "pixel"])
def test_moving_rectangle_is_one_blob_with_its_foot_point_and_shadow_is_dropped(
        d_mode: str) -> None:
    rng = np.random.default_rng(1)
    base = floor(1) + 25.0  # around 150: a 0.85 shadow is ~22 grey levels, beyond k·D
    p = _pipeline(d_mode=d_mode)
    _train(p, base, rng, noise=0.7)
    shadow_seen_as_fg = 0
    for i in range(12):
        x0 = 30 + 12 * i
        rect = (x0, 90, x0 + 18, 160)
        frame = render(base, rng, rect=rect, shadow=SHADOW, noise=0.7)
        blobs = p.process(frame)
        raw_fg = p.model.foreground(frame)
        shadow_seen_as_fg += int((raw_fg[SHADOW[1]:SHADOW[3], SHADOW[0]:SHADOW[2]] > 0).mean()
                                 > 0.9)
        assert len(blobs) == 1, f"frame {i}: {blobs.bbox}"
        np.testing.assert_array_equal(blobs.bbox[0], rect)
        np.testing.assert_allclose(blobs.foot_px[0], ((2 * x0 + 17) / 2, 159.5))
        assert blobs.area_px[0] == 18 * 70
    # the shadow really was out of the band, and only the shadow rule removed it
    assert shadow_seen_as_fg == 12


def test_shadow_attached_to_the_object_keeps_the_box_tight() -> None:
    rng = np.random.default_rng(2)
    base = floor(2) + 25.0
    p = _pipeline()
    _train(p, base, rng, noise=0.7)
    rect = (100, 60, 120, 150)
    cast = (100, 150, 170, 175)  # the shadow cast on the floor from the feet to the right
    blobs = p.process(render(base, rng, rect=rect, shadow=cast, noise=0.7))
    assert len(blobs) == 1
    np.testing.assert_array_equal(blobs.bbox[0], rect)
    p_off = EdgePipeline(EdgeParams(background=BackgroundConfig(train_frames=30, train_stride=1),
                                    shadow=ShadowConfig(enabled=False)))
    _train(p_off, base, rng, noise=0.7)
    b_off = p_off.process(render(base, rng, rect=rect, shadow=cast, noise=0.7))
    assert b_off.bbox[0, 3] == 175  # without shadow removal the foot point drops to the shadow


def test_colour_shadow_needs_agreeing_channels() -> None:
    rng = np.random.default_rng(3)
    base = floor(3, colour=True) + 25.0
    p = _pipeline(color=True)
    _train(p, base, rng, noise=0.7)
    frame = render(base, rng, rect=None, shadow=SHADOW, noise=0.7)
    assert len(p.process(frame)) == 0  # an even darkening is a shadow
    tinted = base.copy()
    x0, y0, x1, y1 = SHADOW
    tinted[y0:y1, x0:x1] *= np.array([0.97, 0.85, 0.82], np.float32)  # darker, other hue
    blobs = p.process(render(tinted, rng, rect=None, noise=0.7))
    assert len(blobs) == 1
    np.testing.assert_array_equal(blobs.bbox[0], SHADOW)


def test_highlight_band_is_configurable() -> None:
    rng = np.random.default_rng(4)
    base = floor(4) + 10.0
    lit = base.copy()
    x0, y0, x1, y1 = SHADOW
    lit[y0:y1, x0:x1] *= 1.15
    for gamma, expect in ((1.0, 1), (1.2, 0)):
        p = EdgePipeline(EdgeParams(background=BackgroundConfig(train_frames=30, train_stride=1),
                                    shadow=ShadowConfig(gamma=gamma)))
        _train(p, base, rng, noise=0.7)
        assert len(p.process(render(lit, rng, rect=None, noise=0.7))) == expect


def test_light_switch_triggers_global_retrain() -> None:
    rng = np.random.default_rng(5)
    base = floor(5)
    p = _pipeline()
    _train(p, base, rng, noise=1.0)
    ramp = np.linspace(0.45, 1.6, base.shape[1], dtype=np.float32)[None, :]
    switched = base * ramp  # half the lights off, others brighter: no single gain explains it
    states = []
    for _ in range(3 + p.params.background.train_frames):
        p.process(render(switched, rng, rect=None, noise=1.0))
        states.append(p.state)
    assert "calibrating" in states[:3]
    assert states[-1] == "running"
    assert p.model.retrain_count == 1
    blobs = p.process(render(switched, rng, rect=(60, 40, 90, 130), value=250.0, noise=1.0))
    assert len(blobs) == 1
    np.testing.assert_array_equal(blobs.bbox[0], (60, 40, 90, 130))


def test_global_gain_change_is_compensated_not_retrained() -> None:
    rng = np.random.default_rng(6)
    base = floor(6)
    p = _pipeline()
    _train(p, base, rng, noise=1.0)
    for _ in range(5):
        assert len(p.process(render(base * 1.12, rng, rect=None, noise=1.0))) == 0
    assert p.state == "running" and p.model.retrain_count == 0
    assert p.model.gain == pytest.approx(1.12, abs=0.01)


def test_stopped_object_is_absorbed() -> None:
    rng = np.random.default_rng(7)
    base = floor(7)
    p = _pipeline(absorb_after_s=2.0)  # fps 10 → 20 frames
    _train(p, base, rng, noise=1.0)
    rect = (150, 80, 175, 150)
    counts = [len(p.process(render(base, rng, rect=rect, noise=1.0))) for _ in range(40)]
    assert counts[:15] == [1] * 15
    assert counts[-10:] == [0] * 10
    assert p.model.mean is not None
    assert np.abs(p.model.mean[90:140, 155:170] - 30.0).max() < 6  # it became background


def test_a_person_standing_still_for_a_minute_stays_foreground_by_default() -> None:
    rng = np.random.default_rng(9)
    base = floor(9)
    p = _pipeline()  # documented absorb_after_s
    assert p.params.background.absorb_after_s >= 60.0
    _train(p, base, rng, noise=1.0)
    rect = (150, 80, 175, 150)
    counts = [len(p.process(render(base, rng, rect=rect, noise=1.0))) for _ in range(600)]
    assert counts == [1] * 600  # 60 s at 10 fps


@pytest.mark.parametrize(("rate", "step", "expect_clean"),
                         [(0.05, 0.0, True), (0.0, 2.0, True), (0.0, 0.0, False)])
def test_slow_local_light_drift_is_followed(rate: float, step: float, expect_clean: bool) -> None:
    """By the slow update of I_b, or by the band upkeep alone; not with both off."""
    rng = np.random.default_rng(8)
    base = floor(8)
    p = _pipeline(update_rate=rate, band_step=step, gain_compensation=False)
    _train(p, base, rng, noise=1.0)
    drift = np.zeros_like(base)
    last = 0
    for i in range(200):
        drift[:, :160] = 0.15 * i  # the left half brightens by 30 grey levels
        last = len(p.process(render(base + drift, rng, rect=None, noise=1.0)))
    assert (last == 0) == expect_clean


def test_bad_frames_raise() -> None:
    m = BackgroundModel(BackgroundConfig(train_frames=3, train_stride=1))
    with pytest.raises(BackgroundError, match="gray"):
        m.apply(np.zeros((10, 10, 3), np.uint8))
    m.apply(np.zeros((10, 10), np.uint8))
    with pytest.raises(BackgroundError, match="differs"):
        m.apply(np.zeros((12, 10), np.uint8))
    with pytest.raises(ValueError, match="d_mode"):
        BackgroundConfig(d_mode="median")


def test_foot_points_are_bottom_centres() -> None:
    f = foot_points(np.array([[10, 20, 30, 60], [0, 0, 1, 1]]))
    np.testing.assert_allclose(f, [[19.5, 59.5], [0.0, 0.5]])

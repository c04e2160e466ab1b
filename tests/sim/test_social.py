"""The held-out social-force family (sim.social): people reach their goals, the hider stands
while the guard looks towards him, the matched scenario's walkers
walk at the hider's pace."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.metrics import GuardTrack, track_metrics
from darkpath.scorer.visibility import general_visibility
from darkpath.sim.sites import arena
from darkpath.sim.social import DT, _Floor, simulate_social


@pytest.fixture(scope="module")
def site():
    st = arena()
    return st.grid, _Floor(st.grid), normalised_visibility(general_visibility(st.grid))


def _metrics(site, run):
    grid, _, vhat = site
    ok = np.isfinite(run.subject[:, 0])
    return track_metrics(grid, run.t[ok], run.subject[ok], [GuardTrack(run.t, run.guard)], vhat)


def test_runs_end_at_the_goal_and_walkers_repel_walls(site):
    grid, floor, _ = site
    for label in ("covert", "overt"):
        run = simulate_social(grid, label, "speed", 3, 240.0, floor)
        ok = np.isfinite(run.subject[:, 0])
        assert ok.any() and run.t[-1] < 240.0 - DT  # reached GOAL before the cap
        assert floor.safe.is_free_world(run.subject[ok]).all()
        assert floor.safe.is_free_world(run.guard).all()


def test_hider_stands_while_watched_and_matched_walkers_are_slow(site):
    grid, floor, _ = site
    contrast: list[float] = []
    speed: dict[str, list[float]] = {"covert": [], "speed": [], "matched": []}
    for seed in range(4):
        mc = _metrics(site, simulate_social(grid, "covert", "speed", seed, 240.0, floor))
        contrast.append(mc.watched_stop_contrast)
        speed["covert"].append(mc.moving_speed)
        for sc in ("speed", "matched"):
            speed[sc].append(_metrics(site, simulate_social(grid, "overt", sc, seed, 240.0,
                                                            floor)).moving_speed)
    assert np.nanmean(contrast) > 0.2
    assert np.mean(speed["speed"]) > 1.5 * np.mean(speed["covert"])
    # the same desired pace as the hider's (who also starts and stops more)
    assert np.mean(speed["matched"]) < 1.4 * np.mean(speed["covert"])
    assert np.mean(speed["matched"]) < 0.6 * np.mean(speed["speed"])

"""Video -> two edge processes -> fusion -> scorer -> alert -> bridge, over a real Zenoh
session on 127.0.0.1, and the deterministic replay of the same runs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__PoseStamped as PoseStamped

from darkpath.demo import DEMO_CALIBRATION, live_run, prepare_site
from darkpath.launcher import free_port
from darkpath.replay import replay_site
from darkpath.schemas.config import load_site

TS = get_typestore(Stores.ROS2_JAZZY)
SPEED = 2.0


def truth_track(run: Path, actor_id: int) -> tuple[np.ndarray, np.ndarray]:
    t, xy = [], []
    with (run / "truth.csv").open() as fh:
        for r in csv.DictReader(fh):
            if int(r["actor_id"]) == actor_id:
                t.append(float(r["t"]))
                xy.append((float(r["x"]), float(r["y"])))
    return np.array(t), np.array(xy)


def at(t: np.ndarray, xy: np.ndarray, when: float) -> np.ndarray:
    return np.array([np.interp(when, t, xy[:, 0]), np.interp(when, t, xy[:, 1])])


def calibration() -> Path:
    if not DEMO_CALIBRATION.is_file():
        pytest.fail(f"the site calibration {DEMO_CALIBRATION} is missing")
    return DEMO_CALIBRATION


def test_covert_run_alerts_and_sends_the_robot(e2e_runs: dict[str, Path], tmp_path: Path) -> None:
    run = e2e_runs["covert"]
    info = json.loads((run / "run.json").read_text())
    site_path = prepare_site(run, calibration(), SPEED, free_port())
    summary, mon = live_run(run, site_path, tmp_path, budget_s=info["duration_s"] / SPEED + 60, echo=False)
    raised = [a for a in mon.alerts if a.state == "raised"]
    assert raised, f"no alert on a covert run: {summary}"
    ti, xi = truth_track(run, info["intruder_id"])
    guards = [truth_track(run, g) for g in info["guard_ids"]]
    for a in raised:
        d_intruder = np.linalg.norm(np.array(a.position) - at(ti, xi, a.t))
        d_guards = [np.linalg.norm(np.array(a.position) - at(tg, xg, a.t)) for tg, xg in guards]
        assert d_intruder < 1.0 and all(d > d_intruder for d in d_guards), "the guard is never alerted"
    assert mon.goals, "the bridge sent no goal"
    assert mon.intercepts
    # each goal is one of the intercept targets; it lies near where the intruder truly is at
    # the time the target was predicted for
    errors = []
    for _, raw in mon.goals:
        msg = TS.deserialize_cdr(raw, "geometry_msgs/msg/PoseStamped")
        assert isinstance(msg, PoseStamped)
        assert msg.header.frame_id == "map"
        gx, gy = msg.pose.position.x, msg.pose.position.y
        target = min(mon.intercepts, key=lambda it: math.hypot(it.x - gx, it.y - gy))
        assert math.hypot(target.x - gx, target.y - gy) < 1e-6
        errors.append(float(np.linalg.norm(np.array([gx, gy]) - at(ti, xi, target.t_target))))
    assert np.median(errors) < 1.5, errors
    assert errors[0] < 1.5, errors


def test_overt_run_raises_no_alert(e2e_runs: dict[str, Path], tmp_path: Path) -> None:
    run = e2e_runs["overt"]
    info = json.loads((run / "run.json").read_text())
    site_path = prepare_site(run, calibration(), SPEED, free_port())
    summary, mon = live_run(run, site_path, tmp_path, budget_s=info["duration_s"] / SPEED + 60, echo=False)
    assert mon.track_sets > 0
    assert not [a for a in mon.alerts if a.state == "raised"], summary
    assert not mon.goals


def test_replay_is_deterministic_and_finds_the_intruder(e2e_runs: dict[str, Path], tmp_path: Path) -> None:
    run = e2e_runs["covert"]
    site = load_site(prepare_site(run, calibration(), 1.0, None))
    a = replay_site(site, tmp_path / "a")
    b = replay_site(load_site(prepare_site(run, calibration(), 1.0, None)), tmp_path / "b")
    assert a.tracks_csv.read_text() == b.tracks_csv.read_text()
    assert (tmp_path / "a" / "alerts.jsonl").read_text() == (tmp_path / "b" / "alerts.jsonl").read_text()
    assert a.frames > 0 and a.duration_s > 0
    assert any(r["alerted"] or r["verdict"] == "covert" for r in a.scores)

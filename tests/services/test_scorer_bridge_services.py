"""scorer and bridge over a real Zenoh session: tracks in, scores/alerts/intercepts out, goals
to the robot in ROS 2 CDR (decoded with rosbags), the visibility queryable."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import yaml
import zenoh
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__PoseStamped as PoseStamped

from darkpath.bridge.cdr import encode_pose_stamped
from darkpath.bus.session import open_session
from darkpath.schemas import keys
from darkpath.schemas.codec import decode, encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import (
    Alert,
    InterceptTarget,
    RoleAssignment,
    ScoreSet,
    TrackSet,
    VisibilityMapReply,
    VisibilityPointReply,
)
from darkpath.scorer.classifier import PAPER_FEATURES, Calibration
from tests.conftest import free_port, write_minimal_site
from tests.services.procs import services, wait_for

TS = get_typestore(Stores.ROS2_JAZZY)


def site_with(tmp_path: Path, **sections: dict) -> Path:
    path = write_minimal_site(tmp_path / "site", free_port())
    data = yaml.safe_load(path.read_text())
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    path.write_text(yaml.safe_dump(data))
    return path


def track_set(site: str, seq: int, t: float, ids: list[int], xy: np.ndarray, vel: np.ndarray,
              friendly: list[float]) -> TrackSet:
    n = len(ids)
    return TrackSet(site=site, seq=seq, t=t, ids=np.array(ids, np.int64), status=np.ones(n, np.uint8),
                    mean=xy, cov=np.tile(np.eye(2) * 0.01, (n, 1, 1)), spread=np.full(n, 0.1),
                    velocity=vel, age=np.full(n, 1.0), hits=np.full(n, 10, np.int64),
                    last_update=np.full(n, t), friendly=np.array(friendly, float))


def first_reply(z: zenoh.Session, selector: str) -> object:
    reply = next(iter(z.get(selector, timeout=3)))
    assert reply.ok is not None, (selector, reply.err)
    return decode(reply.ok.payload.to_bytes())


class Collector:
    def __init__(self) -> None:
        self.items: dict[str, list] = {"scores": [], "alerts": [], "intercept": [], "goals": []}
        self.lock = threading.Lock()

    def add(self, what: str, item: object) -> None:
        with self.lock:
            self.items[what].append(item)


def test_scorer_roles_alerts_intercepts_and_bridge_goals(tmp_path: Path) -> None:
    # map (write_minimal_site): 5 m x 4 m, one obstacle block at x, y in [1, 2]
    # a calibration that weighs only the guard's view: the hider's spot is otherwise open
    cal = Calibration(PAPER_FEATURES, (0.1, 0.5), (0.1, 0.2), (-3.0, 0.0), 0.0, 0.5)
    cal_file = cal.save(tmp_path / "site" / "cal.json")
    site_file = site_with(tmp_path, scorer={"min_track_s": 1.0, "publish_hz": 5.0,
                                            "calibration": str(cal_file)},
                          robot={"enabled": True, "namespace": "/bot1", "rate_limit_hz": 2.0,
                                 "pose_key": "bot1/amcl_pose"})
    site = load_site(site_file)
    got = Collector()
    s = site.site
    argv_s = ["scorer", "--site", str(site_file), "--id", "main"]
    argv_b = ["bridge", "--site", str(site_file), "--id", "main"]
    with services(site_file, ("scorer/main", argv_s), ("bridge/main", argv_b)) as procs, \
            open_session(site.zenoh) as z:
        def collect(what: str, cls: type | None):
            def on(x: zenoh.Sample) -> None:
                raw = x.payload.to_bytes()
                got.add(what, raw if cls is None else decode(raw, cls))

            return on

        subs = [z.declare_subscriber(key, collect(what, cls)) for key, what, cls in (
            (keys.scores(s), "scores", ScoreSet), (keys.alerts(s), "alerts", Alert),
            (keys.intercept(s), "intercept", InterceptTarget), ("bot1/goal_pose", "goals", None))]
        time.sleep(0.3)
        # the robot reports its pose (CDR PoseStamped) next to track 3
        z.put("bot1/amcl_pose", encode_pose_stamped(0.0, 4.5, 3.5, 0.0))
        t0 = 100.0
        for k in range(40):
            t = t0 + k * 0.1
            guard = [0.5 + 0.1 * k, 0.5]          # walks along the bottom, facing +x, marker on
            hider = [1.5, 2.5]                     # stays behind the block, out of the guard's view
            robot = [4.5, 3.5]
            xy = np.array([guard, hider, robot])
            vel = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
            z.put(keys.tracks(s), encode(track_set(s, k, t, [1, 2, 3], xy, vel, [0.9, 0.0, 0.0])))
            z.put("bot1/amcl_pose", encode_pose_stamped(t, 4.5, 3.5, 0.0))
            if k == 5:
                z.put(keys.tracks(s), b"junk")
            time.sleep(0.05)
        assert wait_for(lambda: len(got.items["alerts"]) >= 1 and len(got.items["goals"]) >= 1, 20)
        time.sleep(1.0)
        vis_all = first_reply(z, keys.visibility_map(s))
        vis_pt = first_reply(z, keys.visibility_map(s) + "?x=0.5;y=0.5")
        outside = list(z.get(keys.visibility_map(s) + "?x=50;y=0.5", timeout=3))
        with got.lock:
            before_role = len(got.items["scores"])
        z.put(keys.roles(s), encode(RoleAssignment(site=s, track_id=2, role="guard", t=t)))
        time.sleep(0.5)
        z.put(keys.tracks(s), encode(track_set(s, 99, t0 + 5, [1, 2, 3], xy, vel, [0.9, 0.0, 0.0])))
        time.sleep(1.0)
        for sub in subs:
            sub.undeclare()
        assert all(p.p.poll() is None for p in procs.values())
    with got.lock:
        scores, alerts, targets, goals = (list(got.items[k])
                                          for k in ("scores", "alerts", "intercept", "goals"))
    roles = {sc.track_id: sc.role for sc in scores[before_role - 1].scores}  # before the operator's
    assert roles[1] == "guard" and roles[3] == "robot" and roles[2] == "unknown"
    raised = [a for a in alerts if a.state == "raised"]
    assert raised and {a.track_id for a in raised} == {2}, "only the hider is alerted, never the guard"
    assert raised[0].evidence["mean_sentry_proximity"] is not None or raised[0].evidence
    assert targets and all(tg.track_id == 2 for tg in targets)
    # goals: CDR PoseStamped for the alerted track's target, rate limited to 2 Hz
    msg = TS.deserialize_cdr(goals[0], "geometry_msgs/msg/PoseStamped")
    assert isinstance(msg, PoseStamped)
    assert msg.header.frame_id == "map"
    assert math.hypot(msg.pose.position.x - targets[0].x, msg.pose.position.y - targets[0].y) < 1e-6
    assert len(goals) <= 2 * (len(targets) + 1)
    assert isinstance(vis_all, VisibilityMapReply) and vis_all.visibility.shape == (40, 50)
    assert vis_all.visibility[15, 15] == -1 and vis_all.max_value > 0
    assert isinstance(vis_pt, VisibilityPointReply) and vis_pt.value
    assert vis_pt.normalized is not None and 0 < vis_pt.normalized <= 1
    assert outside and outside[0].err is not None
    # the operator made track 2 a guard: its alert is cleared
    assert any(a.state == "cleared" and a.track_id == 2 for a in alerts)

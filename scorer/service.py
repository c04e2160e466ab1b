"""The scorer service: tracks -> roles, covert scores, alerts and intercept targets.

Subscribes ``darkpath/<site>/tracks`` (confirmed tracks seen within TRACK_FRESH_S are
scored), ``.../roles`` (operator overrides) and ``.../robot/pose`` (the robot is a friendly:
the confirmed track nearest its pose, within ROBOT_MATCH_M, kept while that track lives);
publishes ``.../scores`` at ``scorer.publish_hz``, ``.../alerts`` on every raise or clear,
and ``.../intercept`` for every alerted intruder (on the raise and then at ``publish_hz``
while its track is fresh). Serves the generalized visibility map on ``.../map/visibility``.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import zenoh

from darkpath.bus.bounds import TimeWindow
from darkpath.bus.service import Service
from darkpath.schemas import keys
from darkpath.schemas.codec import encode
from darkpath.schemas.models import (
    Alert,
    InterceptTarget,
    RobotPose,
    RoleAssignment,
    ScoreSet,
    TrackScore,
    TrackSet,
    VisibilityMapReply,
    VisibilityPointReply,
)
from darkpath.scorer.configure import online_scorer, site_grid_and_visibility
from darkpath.scorer.feed import TrackFeed
from darkpath.scorer.online import AlertEvent, OnlineScorer, alert_message
from darkpath.scorer.open_alerts import OpenAlerts
from darkpath.scorer.roles import ROLE_MAX_AGE_S, RoleOverrides

ROBOT_POSE_FRESH_S = 2.0


def score_set(site: str, seq: int, t: float, scorer: OnlineScorer, epoch: int = 0) -> ScoreSet:
    scores = []
    for row in scorer.state():
        verdict = row["verdict"] if row["verdict"] in ("covert", "overt") else "unknown"
        metrics = {
            k: (None if v is None or not np.isfinite(v) else float(v)) for k, v in row["metrics"].items()
        }
        scores.append(
            TrackScore(
                track_id=row["track_id"],
                role=row["role"],
                covert_score=row["score"],
                verdict=verdict,
                metrics=metrics,
                contributions=row["contributions"],
            )
        )
    return ScoreSet(site=site, epoch=epoch, seq=seq, t=t, scores=scores)


class ScorerService(Service):
    name = "scorer"

    async def setup(self) -> None:
        self.state = "building visibility map"
        last = [0.0]

        def progress(f: float) -> None:
            if f - last[0] >= 0.1 or f >= 1.0:
                last[0] = f
                self.log.info("generalized visibility map: %d%%", int(f * 100))

        self.grid, self.general_vis = await asyncio.to_thread(site_grid_and_visibility, self.site, progress)
        self.scorer = online_scorer(self.site, self.grid, self.general_vis)
        assert self.site.state_dir is not None
        self.role_window = TimeWindow(ROLE_MAX_AGE_S, self.site.clock_skew_s)
        self.overrides = RoleOverrides(self.scorer.params.track_timeout_s,
                                       self.site.state_dir / f"scorer-{self.instance}.roles.json")
        for tid, role in self.overrides.roles.items():
            self.scorer.set_role(tid, role)
        self.open_alerts = OpenAlerts(self.scorer.params.track_timeout_s,
                                      self.site.state_dir / f"scorer-{self.instance}.alerts.json")
        if self.open_alerts.bad_file:
            self.count("open_alerts_file_bad")
        for tid in self.open_alerts.alerts:
            self.scorer.restore_alert(tid)
        self.state = "running"
        self.robot: RobotPose | None = None
        self.robot_seen = -np.inf
        self.feed = TrackFeed(self.scorer, self.site.scorer.update_hz)
        self.t = -np.inf
        self.seq = 0
        self.alerts_out = 0
        s = self.site.site
        self.scores_pub = self.publisher(keys.scores(s))
        self.alerts_pub = self.publisher(keys.alerts(s))
        self.intercept_pub = self.publisher(keys.intercept(s))
        self.subscribe(keys.tracks(s), self.on_tracks)
        self.subscribe(keys.roles(s), self.on_roles)
        self.subscribe(keys.robot_pose(s), self.on_robot)
        self.queryable(keys.visibility_map(s), self.answer_visibility)

    def on_tracks(self, samples: list[zenoh.Sample]) -> None:
        for s in samples:
            ts = self.decode_sample(s, TrackSet)
            if ts is None:
                continue
            robot_xy = None
            if self.robot is not None and time.monotonic() - self.robot_seen < ROBOT_POSE_FRESH_S:
                robot_xy = np.array([self.robot.x, self.robot.y])
            events = self.feed.push(ts, robot_xy)
            if events is None:
                self.count("track_sets_skipped")
                continue
            self.t = self.feed.t
            for ev in events:
                self.publish_event(ev)
            tracks = {tid: (st.first_t, st.last_t, st.xy) for tid, st in self.scorer.tracks.items()}
            for old, new in self.overrides.follow(tracks, ts.t):
                self.scorer.set_role(new, self.overrides.roles[new])
                self.scorer.set_role(old, None)
                self.log.info("operator's role for track %d follows it to track %d", old, new)
            for tid in self.overrides.expire(set(self.scorer.tracks), ts.t):
                self.scorer.set_role(tid, None)
            for tid, was in self.open_alerts.expire(set(self.scorer.tracks), ts.t):
                self.scorer.restore_alert(tid, False)
                self.publish_event(AlertEvent("cleared", tid, ts.t, was.score, {},
                                              reason="track not seen since the scorer restarted"),
                                   was.position)

    def publish_event(self, ev: AlertEvent, where: tuple[float, float] | None = None) -> None:
        st = self.scorer.tracks.get(ev.track_id)
        was = self.open_alerts.alerts.get(ev.track_id)
        where = where or (was.position if was is not None else (float("nan"),) * 2)
        pos = (float(st.xy[0]), float(st.xy[1])) if st is not None else where
        if ev.kind == "raised":  # on disk before it is out: a restart never raises it twice
            self.open_alerts.raised(ev.track_id, ev.t, float(ev.score), pos)
        else:
            self.open_alerts.cleared(ev.track_id)
        evidence = {k: (None if v is None or not np.isfinite(v) else float(v)) for k, v in ev.metrics.items()}
        alert = Alert(
            site=self.site.site,
            t=ev.t,
            track_id=ev.track_id,
            state=ev.kind,
            covert_score=float(ev.score),
            position=pos,
            evidence=evidence,
            contributions=ev.contributions,
            message=alert_message(ev),
        )
        self.put("", alert, self.alerts_pub)
        self.alerts_out += 1
        self.log.info("%s", alert.message)
        if ev.kind == "raised" and ev.intercept is not None:
            self.publish_intercept(ev.track_id, ev.t, ev.intercept, float(ev.score))

    def publish_intercept(self, tid: int, t: float, xy: tuple[float, float], score: float) -> None:
        ahead = self.site.scorer.intercept_lookahead_s
        target = InterceptTarget(
            site=self.site.site,
            t=t,
            t_target=t + ahead,
            track_id=tid,
            x=xy[0],
            y=xy[1],
            covert_score=score,
            confirmed=True,
        )
        self.put("", target, self.intercept_pub)

    def on_roles(self, samples: list[zenoh.Sample]) -> None:
        for s in samples:
            msg = self.decode_sample(s, RoleAssignment)
            if msg is None:
                continue
            late = self.role_window.problem(msg.t, self.t) if np.isfinite(self.t) else None
            if late is not None:
                self.count(f"roles_refused.{late}")
                continue
            role = None if msg.role == "unknown" else msg.role
            known = msg.site == self.site.site and msg.track_id in self.scorer.tracks
            if self.overrides.assign(msg.track_id, role, known, self.t):
                self.scorer.set_role(msg.track_id, role)
                self.log.info("operator set track %d to %s", msg.track_id, msg.role)
            else:
                self.count("roles_refused")

    def on_robot(self, samples: list[zenoh.Sample]) -> None:
        for s in samples:
            msg = self.decode_sample(s, RobotPose)
            if msg is not None:
                self.robot, self.robot_seen = msg, time.monotonic()

    async def main(self) -> None:
        assert self.stopping is not None
        period = 1.0 / self.site.scorer.publish_hz
        while not self.stopping.is_set():
            await asyncio.sleep(period)
            self.seq += 1
            t = self.t if np.isfinite(self.t) else 0.0
            self.put("", score_set(self.site.site, self.seq, t, self.scorer, self.epoch), self.scores_pub)
            for tid, last_t, xy, score in self.scorer.alerted_targets(self.t):
                self.publish_intercept(tid, last_t, xy, score)

    def answer_visibility(self, query: zenoh.Query) -> None:
        params = dict(query.parameters)  # type: ignore[call-overload]  # zenoh's stub: Parameters.__iter__ -> list, not an iterator
        vis = self.general_vis
        top = int(vis.max()) if vis.size else 0
        if "x" in params or "y" in params:
            try:
                xy = np.array([float(params["x"]), float(params["y"])])
            except (KeyError, ValueError):
                raise ValueError("a point query needs numeric x and y, e.g. ?x=1.5;y=2") from None
            rc = self.grid.world_to_cell(xy)
            if not self.grid.in_bounds(rc):
                raise ValueError(f"({xy[0]}, {xy[1]}) is outside the map {self.grid.extent}")
            v = int(vis[rc[0], rc[1]])
            value = None if v < 0 else v
            reply: VisibilityMapReply | VisibilityPointReply = VisibilityPointReply(
                site=self.site.site,
                x=float(xy[0]),
                y=float(xy[1]),
                value=value,
                normalized=None if value is None or top <= 0 else value / top,
            )
        else:
            reply = VisibilityMapReply(
                site=self.site.site,
                resolution=self.grid.resolution,
                origin=self.grid.origin,
                visibility=vis.astype(np.int32),
                max_value=top,
            )
        query.reply(keys.visibility_map(self.site.site), encode(reply))

    def status_info(self) -> dict[str, float | int | str | None]:
        if not hasattr(self, "scorer"):
            return {}
        tracks = self.scorer.tracks.values()
        return {
            "tracks": len(self.scorer.tracks),
            "alerted": sum(st.alerted for st in tracks),
            "alerts_out": self.alerts_out,
            "open_alerts": len(self.open_alerts.alerts),
            "outside_map": self.scorer.dropped_outside,
        }

"""The robot bridge: intercept targets -> ROS 2 goal poses over Zenoh; robot pose -> site.

Publishes geometry_msgs/msg/PoseStamped (CDR) on the key zenoh-bridge-ros2dds maps to
``/<namespace>/goal_pose`` (and optionally the rmw_zenoh form), only for confirmed targets and
at most ``robot.rate_limit_hz`` times a second. Reads the robot's pose (PoseStamped or
Odometry, CDR) from ``robot.pose_key`` and republishes it as a RobotPose so the scorer knows
the robot is a friendly. Targets must also fit the site's clock as the bridge learns it
(StreamClock: ``robot.max_target_age_s`` behind the newest at most, never ahead of where the
site's clock can be by more than ``clock_skew_s``).
"""

from __future__ import annotations

import asyncio
import math
import os
import time

import zenoh

from darkpath.bridge.cdr import (
    POSE_STAMPED_RIHS01,
    POSE_STAMPED_TYPE,
    CdrError,
    decode_odometry,
    decode_pose_stamped,
    encode_pose_stamped,
    rmw_zenoh_attachment,
)
from darkpath.bridge.goals import Goal, GoalLimiter, StreamClock, goal_is_sane, target_problem
from darkpath.bus.bounds import TimeWindow, site_bounds
from darkpath.bus.service import Service
from darkpath.schemas import keys
from darkpath.schemas.models import InterceptTarget, RobotPose

CDR = zenoh.Encoding("application/cdr")


class BridgeService(Service):
    name = "bridge"
    identity = "bridge"

    async def setup(self) -> None:
        r = self.site.robot
        self.limiter = GoalLimiter(r.rate_limit_hz)
        self.bounds = site_bounds(self.site)
        self.clock = StreamClock(TimeWindow(r.max_target_age_s, self.site.clock_skew_s))
        self.robot: RobotPose | None = None
        assert self.session is not None
        self.goal_key = keys.ros2dds_topic(r.namespace, r.goal_topic)
        self.goal_pub = self.session.declare_publisher(self.goal_key, encoding=CDR)
        self._declared.append(self.goal_pub)
        self.rmw_pub = None
        if r.rmw_zenoh:
            key = keys.rmw_zenoh_topic(r.domain_id, r.namespace, r.goal_topic, POSE_STAMPED_TYPE,
                                       POSE_STAMPED_RIHS01)
            self.rmw_pub = self.session.declare_publisher(key, encoding=CDR)
            self._declared.append(self.rmw_pub)
            self._gid = os.urandom(16)
        self.subscribe(keys.intercept(self.site.site), self.on_intercept)
        if r.pose_key:
            self.pose_pub = self.publisher(keys.robot_pose(self.site.site))
            self.subscribe(r.pose_key, self.on_robot_pose)
        self.log.info("goals on %s (frame %s, <= %.1f Hz)", self.goal_key, r.frame_id, r.rate_limit_hz)

    def on_intercept(self, samples: list[zenoh.Sample]) -> None:
        now = time.monotonic()
        for s in samples:
            target = self.decode_sample(s, InterceptTarget)
            if target is None:
                continue
            problem = "wrong_site" if target.site != self.site.site else target_problem(target, self.bounds)
            if problem is None:
                resets = self.clock.resets
                problem = self.clock.judge(target.t, now)
                if self.clock.resets != resets:
                    self.log.warning("the site's clock moved by more than the target window: "
                                     "re-anchored on t=%.3f", target.t)
            if problem is not None:
                self.count(f"rejected.{problem}")
                continue
            yaw = 0.0
            if self.robot is not None:
                yaw = math.atan2(target.y - self.robot.y, target.x - self.robot.x)
            goal = Goal(target.t_target, target.x, target.y, yaw, target.track_id)
            due = self.limiter.offer(goal, target.confirmed, now)
            if due is not None:
                self.send(due)

    def on_robot_pose(self, samples: list[zenoh.Sample]) -> None:
        decode = decode_odometry if self.site.robot.pose_type == "Odometry" else decode_pose_stamped
        for s in samples:
            try:
                pose = decode(s.payload.to_bytes())
            except CdrError as exc:
                self.count("invalid")
                self.log.debug("bad robot pose: %s", exc)
                continue
            if not (all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw))
                    and self.bounds.contains(pose.x, pose.y)):
                self.count("rejected.robot_pose")
                continue
            self.robot = RobotPose(site=self.site.site, t=pose.t or time.time(), x=pose.x, y=pose.y,
                                   yaw=pose.yaw, frame_id=pose.frame_id)
            self.put("", self.robot, self.pose_pub)

    def send(self, goal: Goal) -> None:
        if not goal_is_sane(goal, self.bounds):
            self.count("rejected.goal")
            return
        payload = encode_pose_stamped(time.time(), goal.x, goal.y, goal.yaw, self.site.robot.frame_id)
        self.goal_pub.put(payload)
        self.count("goals_sent")
        if self.rmw_pub is not None:
            att = rmw_zenoh_attachment(self.limiter.sent, time.time_ns(), self._gid)
            self.rmw_pub.put(payload, attachment=att)
        self.log.info("goal for track %d -> (%.2f, %.2f)", goal.track_id, goal.x, goal.y)

    async def main(self) -> None:
        assert self.stopping is not None
        while not self.stopping.is_set():
            await asyncio.sleep(0.05)
            due = self.limiter.due(time.monotonic())
            if due is not None:
                self.send(due)

    def status_info(self) -> dict[str, float | int | str | None]:
        return {"goal_key": self.goal_key, "goals_sent": self.limiter.sent,
                "superseded": self.limiter.superseded, "clock_resets": self.clock.resets,
                "rejected_unconfirmed": self.limiter.rejected_unconfirmed}

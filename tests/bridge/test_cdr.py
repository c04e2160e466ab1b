"""Our CDR against rosbags' independent implementation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__PoseStamped as PoseStamped

from darkpath.bridge.cdr import (
    POSE_STAMPED_RIHS01,
    CdrError,
    decode_odometry,
    decode_pose_stamped,
    encode_pose_stamped,
)
from darkpath.bridge.goals import Goal, GoalLimiter

TS = get_typestore(Stores.ROS2_JAZZY)


def test_pose_stamped_matches_rosbags() -> None:
    raw = encode_pose_stamped(12.25, 1.5, -2.0, math.pi / 3, "map")
    assert raw[:4] == b"\x00\x01\x00\x00" and len(raw) == 76
    msg = TS.deserialize_cdr(raw, "geometry_msgs/msg/PoseStamped")
    assert isinstance(msg, PoseStamped)
    assert msg.header.frame_id == "map"
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 250_000_000
    assert (msg.pose.position.x, msg.pose.position.y) == (1.5, -2.0)
    q = msg.pose.orientation
    assert math.isclose(2 * math.atan2(q.z, q.w), math.pi / 3)
    ref = TS.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped")
    assert bytes(ref) == raw


@pytest.mark.parametrize("frame", ["map", "", "odom_long_frame_name"])
def test_decode_pose_stamped_and_odometry_from_rosbags(frame: str) -> None:
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    P = TS.types["geometry_msgs/msg/Point"]
    Q = TS.types["geometry_msgs/msg/Quaternion"]
    Pose = TS.types["geometry_msgs/msg/Pose"]
    yaw = -2.5
    quat = Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    pose = Pose(position=P(x=3.0, y=4.0, z=0.0), orientation=quat)
    hdr = Header(stamp=Time(sec=5, nanosec=1), frame_id=frame)
    ps = TS.types["geometry_msgs/msg/PoseStamped"](header=hdr, pose=pose)
    got = decode_pose_stamped(bytes(TS.serialize_cdr(ps, "geometry_msgs/msg/PoseStamped")))
    assert (got.x, got.y, got.frame_id) == (3.0, 4.0, frame) and math.isclose(got.yaw, yaw)
    PWC = TS.types["geometry_msgs/msg/PoseWithCovariance"]
    TWC = TS.types["geometry_msgs/msg/TwistWithCovariance"]
    Tw = TS.types["geometry_msgs/msg/Twist"]
    V = TS.types["geometry_msgs/msg/Vector3"]
    odo = TS.types["nav_msgs/msg/Odometry"](
        header=hdr, child_frame_id="base_link", pose=PWC(pose=pose, covariance=np.zeros(36)),
        twist=TWC(twist=Tw(linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)),
                  covariance=np.zeros(36)),
    )
    got = decode_odometry(bytes(TS.serialize_cdr(odo, "nav_msgs/msg/Odometry")))
    assert (got.x, got.y) == (3.0, 4.0) and math.isclose(got.yaw, yaw)


def test_type_hash_is_rosbags_rihs01() -> None:
    assert TS.hash_rihs01("geometry_msgs/msg/PoseStamped") == POSE_STAMPED_RIHS01


def test_bad_cdr() -> None:
    for bad in (b"", b"\x01\x00\x00\x00" + bytes(72), encode_pose_stamped(1, 2, 3)[:40]):
        with pytest.raises(CdrError):
            decode_pose_stamped(bad)


def test_goal_limiter_rate_and_confirmation() -> None:
    lim = GoalLimiter(rate_hz=1.0)
    g = Goal(0, 1, 1, 0, 7)
    assert lim.offer(g, confirmed=False, now=0.0) is None and lim.rejected_unconfirmed == 1
    assert lim.offer(g, confirmed=True, now=0.0) == g
    later = Goal(0, 2, 2, 0, 7)
    assert lim.offer(Goal(0, 9, 9, 0, 7), True, 0.3) is None
    assert lim.offer(later, True, 0.6) is None and lim.superseded == 1
    assert lim.due(0.9) is None
    assert lim.due(1.05) == later and lim.sent == 2
    assert lim.due(5.0) is None

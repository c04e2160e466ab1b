"""ROS 2 messages in CDR (XCDR1, little endian) without ROS: the few the bridge needs.

A CDR payload starts with the 4-byte encapsulation header ``00 01 00 00`` (CDR_LE);
alignment is relative to the byte after it. zenoh-bridge-ros2dds passes payloads to DDS as
they are, so these bytes are exactly what a ROS node receives.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

CDR_LE_HEADER = b"\x00\x01\x00\x00"

# geometry_msgs/msg/PoseStamped type hash (RIHS01), for the rmw_zenoh key form.
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
POSE_STAMPED_RIHS01 = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"


class CdrError(ValueError):
    """A payload that is not the expected CDR message."""


@dataclass(frozen=True)
class Pose2D:
    t: float
    x: float
    y: float
    yaw: float
    frame_id: str


class _Writer:
    def __init__(self) -> None:
        self.buf = bytearray()

    def align(self, n: int) -> None:
        self.buf.extend(b"\x00" * ((-len(self.buf)) % n))

    def pack(self, fmt: str, *values: float | int) -> None:
        self.align(struct.calcsize(fmt[-1]))
        self.buf.extend(struct.pack("<" + fmt, *values))

    def string(self, s: str) -> None:
        raw = s.encode() + b"\x00"
        self.pack("I", len(raw))
        self.buf.extend(raw)


class _Reader:
    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:2] != b"\x00\x01":
            raise CdrError("not a little-endian CDR payload (header must start 00 01)")
        self.data = memoryview(data)[4:]
        self.pos = 0

    def align(self, n: int) -> None:
        self.pos += (-self.pos) % n

    def unpack(self, fmt: str) -> tuple[float | int, ...]:
        self.align(struct.calcsize(fmt[-1]))
        size = struct.calcsize("<" + fmt)
        if self.pos + size > len(self.data):
            raise CdrError("CDR payload is truncated")
        out = struct.unpack_from("<" + fmt, self.data, self.pos)
        self.pos += size
        return out

    def string(self) -> str:
        (n,) = self.unpack("I")
        n = int(n)
        if n == 0 or self.pos + n > len(self.data):
            raise CdrError("bad CDR string length")
        raw = bytes(self.data[self.pos : self.pos + n - 1])
        self.pos += n
        return raw.decode("utf-8", "replace")


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def quaternion_to_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def encode_pose_stamped(t: float, x: float, y: float, yaw: float = 0.0, frame_id: str = "map") -> bytes:
    """geometry_msgs/msg/PoseStamped: header (stamp sec/nanosec, frame_id), pose."""
    w = _Writer()
    sec = math.floor(t)
    nsec = min(round((t - sec) * 1e9), 999_999_999)
    w.pack("iI", int(sec), nsec)
    w.string(frame_id)
    w.pack("ddd", float(x), float(y), 0.0)
    w.pack("dddd", *yaw_to_quaternion(yaw))
    return CDR_LE_HEADER + bytes(w.buf)


def _header_and_pose(r: _Reader) -> tuple[float, str, float, float, float]:
    sec, nsec = r.unpack("iI")
    frame = r.string()
    return float(sec) + float(nsec) * 1e-9, frame, *_pose(r)


def _pose(r: _Reader) -> tuple[float, float, float]:
    px, py, _pz = r.unpack("ddd")
    qx, qy, qz, qw = r.unpack("dddd")
    return float(px), float(py), quaternion_to_yaw(qx, qy, qz, qw)


def decode_pose_stamped(data: bytes) -> Pose2D:
    r = _Reader(data)
    t, frame, x, y, yaw = _header_and_pose(r)
    return Pose2D(t, x, y, yaw, frame)


def decode_odometry(data: bytes) -> Pose2D:
    """nav_msgs/msg/Odometry: header, child_frame_id, pose (PoseWithCovariance), twist."""
    r = _Reader(data)
    sec, nsec = r.unpack("iI")
    frame = r.string()
    r.string()  # child_frame_id
    x, y, yaw = _pose(r)
    return Pose2D(float(sec) + float(nsec) * 1e-9, x, y, yaw, frame)


def rmw_zenoh_attachment(seq: int, t_ns: int, gid: bytes) -> bytes:
    """The attachment rmw_zenoh expects (sequence number, source timestamp, 16-byte gid), in
    zenoh's serializer layout: int64 LE, int64 LE, then a length-prefixed byte array. Its format
    has changed between rmw_zenoh releases: treat this target as optional."""
    if len(gid) != 16:
        raise ValueError("gid must be 16 bytes")
    return struct.pack("<qq", seq, t_ns) + bytes([16]) + gid

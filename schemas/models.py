"""The wire contract: every message darkpath services exchange, as pydantic models.

Per-item quantities travel as columnar numpy arrays (one row per blob or track), encoded by
``schemas.codec`` as (dtype, shape, bytes), never as lists of floats.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer, model_validator

from darkpath.schemas.arrays import array_from_wire
from darkpath.schemas.tracks import TRACK_COLUMNS, TRACK_CONFIRMED, TRACK_FRESH_S

SCHEMA_VERSION = 1

_ALLOWED_KINDS = set("biuf")
# services compute in float32: a float64 beyond it (1e39) would become inf there
FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_ID = 2**53  # ids and sequence numbers stay exact in a float64 (the past rows carry ids)
TrackId = Annotated[int, Field(ge=0, le=MAX_ID)]


def _to_array(value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, dict) and {"dtype", "shape", "data"} <= value.keys():
        arr = array_from_wire(value)
    elif isinstance(value, (list, tuple)):
        arr = np.asarray(value)
        if arr.dtype.kind == "f":
            arr = arr.astype(np.float64)
    else:
        raise ValueError(f"expected an array, got {type(value).__name__}")
    if arr.dtype.kind not in _ALLOWED_KINDS:
        raise ValueError(f"array dtype {arr.dtype} is not numeric")
    return arr


NDArray = Annotated[
    np.ndarray,
    BeforeValidator(_to_array),
    PlainSerializer(lambda a: a, return_type=Any),
]


class Message(BaseModel):
    """Base of every wire message; ``kind`` names it inside the envelope."""

    model_config = ConfigDict(arbitrary_types_allowed=True, extra="forbid", frozen=False,
                              allow_inf_nan=False)
    kind: ClassVar[str] = "message"

    def _rows(self, n: int, columns: dict[str, tuple[int, ...]]) -> None:
        for name, tail in columns.items():
            arr = getattr(self, name)
            if arr.shape != (n, *tail):
                raise ValueError(f"{name} must have shape {(n, *tail)}, got {arr.shape}")
            check_values(name, arr)

    @model_validator(mode="after")
    def _scalars(self) -> Message:
        for name in type(self).model_fields:
            v = getattr(self, name)
            if isinstance(v, float) and abs(v) > FLOAT32_MAX:
                raise ValueError(f"{name} is beyond float32 range")
            if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 2**63 - 1:
                raise ValueError(f"{name} is beyond int64 range")
        return self


def check_values(name: str, arr: np.ndarray) -> None:
    """Floats finite and within float32; integers within MAX_ID."""
    if arr.size == 0:
        return
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} holds NaN or infinite values")
        if float(np.max(np.abs(arr))) > FLOAT32_MAX:
            raise ValueError(f"{name} holds values beyond float32 range")
    elif arr.dtype.kind in "iu" and (int(arr.max()) > MAX_ID or int(arr.min()) < -MAX_ID):
        raise ValueError(f"{name} holds integers beyond ±2**53")


def _empty(*shape: int, dtype: Any = np.float64) -> np.ndarray:
    return np.zeros(shape, dtype=dtype)


class BlobBatch(Message):
    """Ground-plane blobs of one camera frame (one row per blob)."""

    kind: ClassVar[str] = "blobs"
    site: str
    camera: str
    epoch: int = Field(0, ge=0, description="the sender's session: new at each start, seq restarts with it")
    seq: int = Field(ge=0, le=MAX_ID)
    t: float = Field(description="capture time, seconds (edge clock)")
    image_size: tuple[int, int] = Field(description="(width, height) in pixels")
    ground_xy: NDArray = Field(default_factory=lambda: _empty(0, 2), description="(B,2) metres")
    bbox: NDArray = Field(default_factory=lambda: _empty(0, 4), description="(B,4) x0,y0,x1,y1 px")
    foot_px: NDArray = Field(default_factory=lambda: _empty(0, 2), description="(B,2) raw pixels")
    area_px: NDArray = Field(default_factory=lambda: _empty(0), description="(B,) pixels")
    area_m2: NDArray = Field(default_factory=lambda: _empty(0), description="(B,) m² on ground")
    marker: NDArray = Field(default_factory=lambda: _empty(0), description="(B,) friendly score")
    foot_hidden: NDArray | None = Field(
        None, description="(B,) bool: the blob's feet are hidden (behind an obstacle or below the "
        "frame); its ground point is a guess (edge/occluders.py). Absent: none hidden")
    ground_cov: NDArray | None = Field(
        None, description="(B,2,2) m²: each ground point's covariance (edge/ground_noise.py); "
        "fusion checks it (finite, positive definite, bounded). Absent: fusion.gate.sigma")
    state: Literal["training", "running", "calibrating"] = "running"

    @model_validator(mode="after")
    def _shapes(self) -> BlobBatch:
        n = int(self.ground_xy.shape[0]) if self.ground_xy.ndim else -1
        self._rows(
            n,
            {"ground_xy": (2,), "bbox": (4,), "foot_px": (2,), "area_px": (), "area_m2": (),
             "marker": ()},
        )
        if self.foot_hidden is not None:
            self._rows(n, {"foot_hidden": ()})
            if self.foot_hidden.dtype.kind not in "bui":
                raise ValueError(f"foot_hidden must be bool, got dtype {self.foot_hidden.dtype}")
            self.foot_hidden = self.foot_hidden.astype(bool)
        if self.ground_cov is not None:
            self._rows(n, {"ground_cov": (2, 2)})
        return self

    def __len__(self) -> int:
        return int(self.ground_xy.shape[0])


class TrackSet(Message):
    """All tracks of a site after one fusion cycle (one row per track)."""

    kind: ClassVar[str] = "tracks"
    site: str
    epoch: int = Field(0, ge=0, description="the sender's session: new at each start, seq restarts with it")
    seq: int = Field(ge=0, le=MAX_ID)
    t: float
    ids: NDArray = Field(default_factory=lambda: _empty(0, dtype=np.int64))
    status: NDArray = Field(
        default_factory=lambda: _empty(0, dtype=np.uint8), description="0 tentative, 1 confirmed"
    )
    mean: NDArray = Field(default_factory=lambda: _empty(0, 2))
    cov: NDArray = Field(default_factory=lambda: _empty(0, 2, 2))
    spread: NDArray = Field(default_factory=lambda: _empty(0), description="particle std, m")
    velocity: NDArray = Field(default_factory=lambda: _empty(0, 2))
    age: NDArray = Field(default_factory=lambda: _empty(0), description="seconds since start")
    hits: NDArray = Field(default_factory=lambda: _empty(0, dtype=np.int64))
    last_update: NDArray = Field(default_factory=lambda: _empty(0))
    friendly: NDArray = Field(default_factory=lambda: _empty(0), description="evidence in [0,1]")
    past: NDArray = Field(
        default_factory=lambda: _empty(0, 4),
        description="(n,4) t, track_id, x, y: samples from before confirmation of the tracks "
        "confirmed (and seen) for the first time in this set, each sent once",
    )

    @model_validator(mode="after")
    def _shapes(self) -> TrackSet:
        n = int(self.ids.shape[0]) if self.ids.ndim else -1
        self._rows(
            n,
            {"ids": (), "status": (), "mean": (2,), "cov": (2, 2), "spread": (), "velocity": (2,),
             "age": (), "hits": (), "last_update": (), "friendly": ()},
        )
        if self.past.size == 0:
            self.past = _empty(0, 4)
        if self.past.ndim != 2 or self.past.shape[1] != 4:
            raise ValueError(f"past must have shape (n, 4), got {self.past.shape}")
        check_values("past", self.past)
        self.past = self.past.astype(np.float64, copy=False)
        return self

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def observed(self, max_age_s: float = TRACK_FRESH_S) -> np.ndarray:
        """(K,) bool: confirmed tracks with a measurement within ``max_age_s`` of ``t`` (the
        others are coasting on prediction alone)."""
        return (self.status == TRACK_CONFIRMED) & (self.t - self.last_update <= max_age_s)

    def select(self, index: np.ndarray) -> TrackSet:
        """The tracks at ``index`` (indices or a boolean mask), with their past rows."""
        arrays = {k: getattr(self, k)[index] for k in TRACK_COLUMNS}
        past = self.past[np.isin(self.past[:, 1], arrays["ids"])]
        return TrackSet(site=self.site, epoch=self.epoch, seq=self.seq, t=self.t, past=past, **arrays)

    def rows(self) -> list[dict[str, Any]]:
        """Per-track dicts of plain Python values (for JSON and CSV)."""
        return [
            {
                "id": int(self.ids[i]),
                "status": "confirmed" if self.status[i] == TRACK_CONFIRMED else "tentative",
                "x": float(self.mean[i, 0]),
                "y": float(self.mean[i, 1]),
                "cov": self.cov[i].tolist(),
                "spread": float(self.spread[i]),
                "vx": float(self.velocity[i, 0]),
                "vy": float(self.velocity[i, 1]),
                "age": float(self.age[i]),
                "hits": int(self.hits[i]),
                "last_update": float(self.last_update[i]),
                "friendly": float(self.friendly[i]),
            }
            for i in range(len(self))
        ]




class TrackQueryReply(Message):
    """Reply of the tracks queryable: the current set, optionally history and particles."""

    kind: ClassVar[str] = "track_query"
    tracks: TrackSet
    history: dict[int, NDArray] = Field(default_factory=dict, description="id -> (n,3) t,x,y")
    particles: dict[int, NDArray] = Field(default_factory=dict, description="id -> (P,2)")


Role = Literal["guard", "intruder", "robot", "unknown"]
Verdict = Literal["covert", "overt", "unknown"]


class TrackScore(Message):
    kind: ClassVar[str] = "track_score"
    track_id: TrackId
    role: Role = "unknown"
    covert_score: float | None = None
    verdict: Verdict = "unknown"
    metrics: dict[str, float | None] = Field(default_factory=dict)
    contributions: dict[str, float] = Field(
        default_factory=dict, description="each feature's push on the score's logit (+: covert)")


class ScoreSet(Message):
    kind: ClassVar[str] = "scores"
    site: str
    epoch: int = Field(0, ge=0, description="the sender's session: new at each start, seq restarts with it")
    seq: int = Field(ge=0, le=MAX_ID)
    t: float
    scores: list[TrackScore] = Field(default_factory=list)


class Alert(Message):
    kind: ClassVar[str] = "alert"
    site: str
    t: float
    track_id: TrackId
    state: Literal["raised", "cleared"]
    covert_score: float
    position: tuple[float, float]
    evidence: dict[str, float | None] = Field(default_factory=dict)
    contributions: dict[str, float] = Field(
        default_factory=dict, description="each feature's push on the score's logit (+: covert)")
    message: str = ""


class InterceptTarget(Message):
    """A reachable free cell where the intruder is predicted to be at ``t_target``."""

    kind: ClassVar[str] = "intercept"
    site: str
    t: float
    t_target: float
    track_id: TrackId
    x: float
    y: float
    covert_score: float
    confirmed: bool = True


class RoleAssignment(Message):
    """An operator override: ``role`` for ``track_id`` (``unknown`` clears the override)."""

    kind: ClassVar[str] = "role"
    site: str
    track_id: TrackId
    role: Role
    t: float = 0.0


class RobotPose(Message):
    """The robot's pose in the site frame, as the bridge read it from the robot."""

    kind: ClassVar[str] = "robot_pose"
    site: str
    t: float
    x: float
    y: float
    yaw: float
    frame_id: str = "map"


class ServiceStatus(Message):
    kind: ClassVar[str] = "status"
    site: str
    service: str
    instance: str
    t: float
    uptime_s: float
    state: str = "running"
    rates: dict[str, float] = Field(default_factory=dict, description="messages per second")
    counters: dict[str, int] = Field(default_factory=dict)
    info: dict[str, float | int | str | None] = Field(default_factory=dict)
    epoch: int = Field(0, ge=0, description="the sender's session: new at each start")
    connection: str = Field("unknown", description="connected / disconnected from the router; "
                            "a router: listening")
    connection_since: float = Field(0.0, description="when the connection state last changed "
                                    "(sender's clock, Unix seconds)")


class EdgeFrame(Message):
    """Reply of an edge's frame queryable."""

    kind: ClassVar[str] = "edge_frame"
    site: str
    camera: str
    seq: int
    t: float
    jpeg: bytes
    mask_png: bytes | None = None
    bbox: NDArray = Field(default_factory=lambda: _empty(0, 4), description="(B,4) this frame's blobs")
    ground_xy: NDArray = Field(default_factory=lambda: _empty(0, 2), description="(B,2) metres")


class VisibilityMapReply(Message):
    kind: ClassVar[str] = "visibility_map"
    site: str
    resolution: float
    origin: tuple[float, float]
    visibility: NDArray = Field(description="(rows, cols) int32 visible-cell counts, -1 obstacle")
    max_value: int


class VisibilityPointReply(Message):
    kind: ClassVar[str] = "visibility_point"
    site: str
    x: float
    y: float
    value: int | None
    normalized: float | None


MESSAGE_TYPES: dict[str, type[Message]] = {
    m.kind: m
    for m in (
        BlobBatch, TrackSet, TrackQueryReply, TrackScore, ScoreSet, Alert, InterceptTarget,
        RoleAssignment, RobotPose, ServiceStatus, EdgeFrame, VisibilityMapReply, VisibilityPointReply,
    )
}

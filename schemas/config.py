"""The site configuration: one YAML file, validated by pydantic.

``load_site(path)`` returns a :class:`SiteConfig` whose relative paths are resolved against the
file's folder, or raises :class:`ConfigError` naming the file, each field path and what was
expected.

Several hosts: a host's file holds only what the host runs. A camera host's needs ``site``, the
router endpoint (``zenoh.connect``) and its own camera; the core's needs ``map`` and no camera.
One file can still serve every host: ``load_site(path, cameras=[...])`` checks only the sources
of the cameras the host runs (``cameras=()`` on the core).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Collection
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    AwareDatetime,
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

from darkpath.fusion.params import MOVED, TrackerParams
from darkpath.schemas.keys import check_name


class ConfigError(ValueError):
    """An invalid site file; ``str()`` lists ``file: field.path: problem`` lines."""

    def __init__(self, path: str | Path, problems: list[str]) -> None:
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(f"{self.path}: {p}" for p in problems))


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


class TlsConfig(_Section):
    root_ca_certificate: Path
    certificate: Path | None = None
    private_key: Path | None = None
    enable_mtls: bool = False


class AuthConfig(_Section):
    user: str | None = None
    password: str | None = None
    dictionary_file: Path | None = Field(None, description="router only: user:password lines")


class SecurityConfig(_Section):
    """The site's credentials from `darkpath secure init` (bus/credentials.py)."""

    dir: Path = Field(Path("secure"), description="folder of the site CA, certificates and ACL")
    enabled: bool | None = Field(
        None, description="null: on when the folder holds a site CA; false: plain tcp, anyone "
        "who reaches the router may publish (development only)")
    identity: str | None = Field(
        None, description="this host's identity for commands (default operator); services use "
        "their own (core, bridge, camera-<name>)")


class ZenohConfig(_Section):
    mode: Literal["client", "peer", "router"] = "client"
    connect: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    listen: list[str] = Field(default_factory=list)
    config_file: Path | None = Field(None, description="a Zenoh JSON5 file applied first")
    multicast_scouting: bool = False
    connect_timeout_ms: int = Field(-1, description="-1 retries forever (services)")
    tls: TlsConfig | None = None
    auth: AuthConfig | None = None
    security: SecurityConfig = Field(default_factory=SecurityConfig)
    reconnect_ms: int = Field(
        250, gt=0, description="a client retries the router at most this often (back within about "
        "this long of the router's return)")
    router_listen: list[str] = Field(
        default_factory=list,
        description="where `darkpath router` / `darkpath up` listen; empty: the listen endpoints "
        "of config_file, else tcp/127.0.0.1:7447",
    )

    @property
    def secured(self) -> bool:
        """True when sessions use the site's certificates (mutual TLS and the router's ACL)."""
        sec = self.security
        if sec.enabled is not None:
            return sec.enabled
        return (sec.dir / "ca.pem").is_file()

    @field_validator("connect", "listen", "router_listen")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for e in v:
            if "/" not in e:
                raise ValueError(f"endpoint {e!r} must look like tcp/127.0.0.1:7447")
        return v


class MapConfig(_Section):
    path: Path = Field(description="ROS map_server YAML")
    margin_m: float = Field(
        2.0, ge=0, description="coordinates further than this outside the map are invalid input")


class Intrinsics(_Section):
    camera_matrix: list[list[float]]
    distortion: list[float] = Field(default_factory=list)
    model: Literal["standard", "fisheye"] = "standard"

    @field_validator("camera_matrix")
    @classmethod
    def _k(cls, v: list[list[float]]) -> list[list[float]]:
        if len(v) != 3 or any(len(r) != 3 for r in v):
            raise ValueError("camera_matrix must be 3x3")
        if v[0][0] <= 0 or v[1][1] <= 0:
            raise ValueError("camera_matrix focal lengths must be > 0")
        return v

    @model_validator(mode="after")
    def _dist(self) -> Intrinsics:
        n = len(self.distortion)
        if self.model == "fisheye" and n not in (0, 4):
            raise ValueError("fisheye distortion has 4 coefficients")
        if self.model == "standard" and n not in (0, 4, 5, 8, 12, 14):
            raise ValueError("standard distortion has 4, 5, 8, 12 or 14 coefficients")
        return self


class GroundPoint(_Section):
    pixel: tuple[float, float] = Field(description="(u, v) in the raw frame")
    ground: tuple[float, float] = Field(description="(x, y) metres in the site frame")


class _Edge(_Section):
    """An edge component's parameters: the one definition, used directly by edge/ (frozen)."""

    model_config = ConfigDict(extra="forbid", validate_default=True, frozen=True)


class Mog2Config(_Edge):
    """OpenCV's MOG2 (Zivkovic 2004), for ``background.model: mog2``."""

    history: int = Field(500, ge=2, description="frames of history")
    var_threshold: float = Field(16.0, gt=0, description="squared Mahalanobis distance to a mode")
    detect_shadows: bool = Field(True, description="MOG2's own shadow test (its shadows are background)")


class KnnConfig(_Edge):
    """OpenCV's KNN background subtractor, for ``background.model: knn``."""

    history: int = Field(500, ge=2, description="frames of history")
    dist2_threshold: float = Field(400.0, gt=0, description="squared distance to count a sample near")
    detect_shadows: bool = Field(True, description="KNN's own shadow test (its shadows are background)")


class BackgroundConfig(_Edge):
    """The background model (edge/background.py): the paper's band rule, trained robustly."""

    model: Literal["w4", "mog2", "knn"] = Field(
        "w4", description="w4: the paper's band rule (edge/background.py); mog2 / knn: OpenCV's")
    train_frames: int = Field(40, ge=2, description="training samples per pixel")
    train_stride: int = Field(
        3, ge=1, description="after a first model from the first train_frames frames, fit again "
        "from every n-th frame of the first train_frames x n, a window that outlasts a passer-by")
    k: float = Field(4.0, gt=0, description="band width in units of D (PAPER.md, eq. 1)")
    d_mode: Literal["global", "pixel"] = Field("pixel", description="per-pixel D measured better")
    color: bool = False
    update_rate: float = Field(0.02, ge=0, le=1, description="per-frame blend of background pixels")
    absorb_after_s: float = Field(
        120.0, gt=0, description="a blob still this long becomes background (people stand and "
        "wait for minutes: a hider most of all)")
    retrain_fraction: float = Field(0.6, gt=0, le=1, description="this much foreground at once: retrain")
    retrain_after_frames: int = Field(2, ge=1)
    update_every: int = Field(8, ge=1, description="upkeep (update, band, ghosts) every n frames")
    reject_sigma: float = Field(
        2.5, gt=0, description="training samples farther than this many robust sigmas (MAD) from "
        "the pixel's median are not background")
    d_floor: float = Field(2.0, ge=0, description="D is at least this many grey levels")
    flutter_fraction: float = Field(
        0.2, ge=0, le=0.5, description="a second band where the rejected training samples recur "
        "near one value in at least this fraction of the samples (tape, leaves in the wind; "
        "edge/background.py); 0: off")
    flutter_runs: int = Field(
        4, ge=2, description="... and come back in at least this many separate runs (a person "
        "standing through training is one)")
    gain_compensation: bool = True
    gain_sample_step: int = Field(8, ge=1)
    band_quantile: float = Field(
        0.1, gt=0, lt=0.5, description="after training N and M keep tracking this low / high "
        "quantile of the pixels classified background")
    band_step: float = Field(2.0, ge=0, description="grey levels N and M move per upkeep (0: fixed)")
    ghost_edge_ratio: float = Field(
        0.5, ge=0, lt=1, description="a blob whose outline has less than this fraction of the "
        "background's edge strength in the frame is a ghost and is absorbed (0: off)")
    mog2: Mog2Config = Field(default_factory=Mog2Config)
    knn: KnnConfig = Field(default_factory=KnnConfig)


class BlobConfig(_Edge):
    """Mask to blobs (edge/blobs.py)."""

    scale: int = Field(2, ge=1, description="morphology and labelling on the mask reduced by this")
    min_fill: float = Field(0.3, gt=0, le=1, description="a reduced pixel is on at this fill")
    morph_kernel: int = Field(3, ge=1, description="closing kernel size, reduced pixels")
    open_iterations: int = Field(0, ge=0)
    close_iterations: int = Field(1, ge=0)
    min_area_px: int = Field(60, ge=1, description="smallest blob in pixels")
    min_area_m2: float = Field(0.02, ge=0, description="smallest blob on the ground")
    connectivity: Literal[4, 8] = 8


class ShadowConfig(_Edge):
    """Shadow removal, eq. 2 (edge/shadows.py)."""

    enabled: bool = True
    beta: float = Field(0.8, gt=0)
    gamma: float = Field(1.0, gt=0)
    chroma_tol: float = Field(0.1, ge=0, description="colour: the channels' ratios agree this well")

    @model_validator(mode="after")
    def _band(self) -> ShadowConfig:
        if self.beta >= self.gamma:
            raise ValueError(f"beta ({self.beta}) must be below gamma ({self.gamma})")
        return self


class FootConfig(_Edge):
    """Where on a blob a person stands (edge/foot.py) and how big a person is (edge/person.py)."""

    axis: Literal["centroid", "box"] = Field(
        "centroid", description="centroid: on the camera ray through the blob centroid; box: the "
        "paper's bottom centre of the bounding box")
    half_depth_m: float = Field(0.18, ge=0, le=1, description="footprint centre behind the near edge")
    shadow_reach_m: float = Field(0.5, ge=0, description="legs lost as shadow are looked for this far")
    occluder_height_m: float = Field(
        1.5, ge=0, description="height of the map's obstacles for the hidden-foot test (edge/occluders.py): "
        "at least the site's tallest furniture a person can stand behind; 0 disables it")
    hidden_fraction: float = Field(
        0.5, ge=0, le=1, description="a hidden foot is placed this far along the floor hidden behind "
        "the obstacle (0: right behind it, 1: where the blob's lower edge meets the floor)")
    stack_ratio: float = Field(
        1.6, ge=0, description="a blob taller than this times a person's height at its ground "
        "point is two people, one behind the other, and is cut at the near one's head "
        "(edge/stacked.py); 0 disables")
    person_height_m: float = Field(1.7, ge=0.5, le=2.5, description="a standing person's height")
    person_width_m: float = Field(0.5, ge=0.2, le=1.5, description="a person's width, arms in")
    min_height_m: float = Field(
        0.6, ge=0, description="a blob shorter than a person this tall at its foot point is not a "
        "person (unless its foot is hidden or cut by the border; 0: off)")
    join_gap_m: float = Field(
        1.0, ge=0, description="a blob too short for a person, above another in the same columns "
        "and at most this far above it, is the same person (split clothing); 0: off")
    split_width_ratio: float = Field(
        1.7, ge=0, description="a blob wider than this many person widths is people side by side "
        "and is cut at its column profile's valleys; 0: off")
    seen_height_m: float = Field(
        1.55, ge=0, le=2.5, description="a blob flagged foot-hidden behind an obstacle that is at "
        "least as tall as a person this tall standing at its near edge has its feet in view, and "
        "is located as seen (the map's obstacles have no heights); 0: off")
    noise_ratio: float = Field(
        0.1, ge=0, le=1, description="a foot point's image error, as a fraction of a person's "
        "pixel height there; mapped through the homography into a ground covariance sent with "
        "each blob (edge/ground_noise.py); 0: none sent (fusion uses fusion.gate.sigma)")
    hidden_noise_ratio: float = Field(
        0.5, ge=0, le=2, description="the same, of the foot row when the feet are hidden")
    noise_floor_m: float = Field(
        0.2, ge=0.01, le=2, description="ground error the image cannot show (footprint, "
        "calibration), added to every blob's ground covariance")

    @field_validator("split_width_ratio", "stack_ratio")
    @classmethod
    def _ratio(cls, v: float) -> float:
        if 0 < v < 1:
            raise ValueError(f"must be 0 (off) or >= 1, got {v}")
        return v


class MarkerConfig(_Edge):
    """The guards' marker colour, OpenCV HSV (H 0-179, S and V 0-255) (edge/marker.py)."""

    hsv_lower: tuple[int, int, int] = (5, 150, 120)
    hsv_upper: tuple[int, int, int] = (22, 255, 255)
    min_score: float = Field(0.1, ge=0, le=1)

    @field_validator("hsv_lower", "hsv_upper")
    @classmethod
    def _hsv(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        if not 0 <= v[0] <= 179 or not all(0 <= c <= 255 for c in v[1:]):
            raise ValueError(f"must be (H 0-179, S 0-255, V 0-255), got {v}")
        return v

    @model_validator(mode="after")
    def _ranges(self) -> MarkerConfig:
        for c, name in ((1, "S"), (2, "V")):
            if self.hsv_lower[c] > self.hsv_upper[c]:
                raise ValueError(f"marker {name} range is empty: lower {self.hsv_lower[c]} > "
                                 f"upper {self.hsv_upper[c]}")
        return self


Polygon = list[tuple[float, float]]


def _segments_cross(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
                    d: tuple[float, float]) -> bool:
    """Whether segments ab and cd properly cross or touch (collinear overlap included)."""
    def orient(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> bool:
        return (min(p[0], q[0]) <= r[0] <= max(p[0], q[0])
                and min(p[1], q[1]) <= r[1] <= max(p[1], q[1]))

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if ((o1 > 0) != (o2 > 0)) and ((o3 > 0) != (o4 > 0)) and o1 and o2 and o3 and o4:
        return True
    return any(o == 0 and on(p, q, r) for o, p, q, r in
               ((o1, a, b, c), (o2, a, b, d), (o3, c, d, a), (o4, c, d, b)))


def polygon_problem(poly: Polygon, size: tuple[int, int]) -> str | None:
    """Why ``poly`` (image pixels) is not a usable mask polygon in a ``size`` (w, h) image."""
    w, h = size
    if len(poly) < 3:
        return f"needs at least 3 points, got {len(poly)}"
    for u, v in poly:
        if not (0 <= u <= w and 0 <= v <= h):
            return f"point ({u:g}, {v:g}) is outside the {w}x{h} image"
    n = len(poly)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex
            if _segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                return f"is self-intersecting (edges {i} and {j} cross)"
    area2 = sum(poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1]
                for i in range(n))
    if abs(area2) < 1e-9:
        return "has no area"
    return None


class MaskConfig(_Edge):
    """Image regions the edge ignores (timestamp overlays, fluttering tape, trees, screens)."""

    ignore: list[Polygon] = Field(
        default_factory=list, description="polygons [[u, v], ...] in raw image pixels")


class BacklogConfig(_Section):
    """What an edge keeps while no fusion can receive its batches (edge/backlog.py)."""

    max_bytes: int = Field(4_000_000, ge=0, description="encoded batches held at most (0: none)")
    max_age_s: float = Field(30.0, ge=0, description="a held batch older than this is let go")


class CameraConfig(_Section):
    source: str = Field(description="video file, rtsp://, http://, /dev/videoN, or image folder")
    fps: float | None = Field(None, gt=0, description="overrides the video header")
    loop: bool = False
    pace: bool = Field(True, description="play files at their frame rate (False: as fast as possible)")
    start_time: float = Field(0.0, description="capture time of a file's first frame")
    speed: float = Field(1.0, gt=0, description="paced playback speed of a file (2: twice real time)")
    image_size: tuple[int, int] = (640, 480)
    intrinsics: Intrinsics | None = None
    homography: list[list[float]] | None = None
    ground_points: list[GroundPoint] = Field(default_factory=list)
    background: BackgroundConfig = Field(default_factory=BackgroundConfig)
    blobs: BlobConfig = Field(default_factory=BlobConfig)
    shadow: ShadowConfig = Field(default_factory=ShadowConfig)
    foot: FootConfig = Field(default_factory=FootConfig)
    marker: MarkerConfig = Field(default_factory=MarkerConfig)
    backlog: BacklogConfig = Field(default_factory=BacklogConfig)
    mask: MaskConfig = Field(default_factory=MaskConfig)

    @field_validator("homography")
    @classmethod
    def _h(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and (len(v) != 3 or any(len(r) != 3 for r in v)):
            raise ValueError("homography must be 3x3")
        return v

    @model_validator(mode="after")
    def _mask(self) -> CameraConfig:
        for i, poly in enumerate(self.mask.ignore):
            problem = polygon_problem(poly, self.image_size)
            if problem:
                raise ValueError(f"mask.ignore.{i}: polygon {problem}")
        return self

    @model_validator(mode="after")
    def _ground(self) -> CameraConfig:
        if self.homography is None and len(self.ground_points) < 4:
            raise ValueError(
                "needs a homography or at least 4 ground_points "
                f"(got {len(self.ground_points)}); see `darkpath calibrate ground`"
            )
        return self

    @property
    def is_file_source(self) -> bool:
        s = self.source
        return not ("://" in s or s.startswith("/dev/") or s.isdigit())


class ScorerConfig(_Section):
    fov_deg: float = Field(180.0, gt=0, le=360)
    max_range_m: float | None = Field(None, gt=0)
    proximity_d_max_m: float = Field(10.0, gt=0)
    dark_path_alpha: float = Field(4.0, ge=0)
    calibration: Path | None = Field(None, description="JSON from `darkpath scorer calibrate`")
    threshold: float | None = Field(
        None, ge=0, le=1,
        description="covert-score threshold; null: the calibration's own (the default prior's without one)")
    alert_margin: float = Field(0.05, ge=0, le=0.5)
    min_track_s: float = Field(8.0, ge=0)
    intercept_lookahead_s: float = Field(3.0, ge=0)
    role_rule: Literal["friendly", "second_entity"] = "friendly"
    friendly_threshold: float = Field(0.5, ge=0, le=1)
    visibility_cache: Path | None = None
    publish_hz: float = Field(2.0, gt=0, description="scores and intercept updates per second")
    update_hz: float = Field(10.0, gt=0, description="track sets scored per second (the rest skipped)")
    guard_beat: list[tuple[float, float]] | None = Field(
        None, min_length=3,
        description="the guards' patrol loop (x, y metres) for `scorer calibrate --simulate`; "
                    "None: generated on the map")


class RobotConfig(_Section):
    enabled: bool = True
    namespace: str = ""
    goal_topic: str = "goal_pose"
    frame_id: str = "map"
    rate_limit_hz: float = Field(1.0, gt=0)
    rmw_zenoh: bool = False
    domain_id: int = Field(0, ge=0)
    pose_key: str | None = Field(None, description="Zenoh key of the robot's pose (CDR)")
    pose_type: Literal["PoseStamped", "Odometry"] = "PoseStamped"
    max_target_age_s: float = Field(5.0, gt=0, description="an intercept target older than the "
                                    "newest one by more than this is stale: no goal")


class ConsoleUser(_Section):
    """A web login of the operator's console (console/accounts.py writes these)."""

    role: Literal["operator", "viewer"] = Field(description="operator: may set roles; viewer: looks only")
    password_scrypt: str = Field(description="scrypt$n$r$p$salt$hash, from `darkpath console --add-user`")


class ConsoleConfig(_Section):
    """`darkpath console`: the web page's listener, logins, event history and push rate."""

    listen: str = Field("127.0.0.1", description="address the web server binds (0.0.0.0 for a LAN)")
    port: int = Field(8420, ge=0, le=65535, description="0: any free port (printed)")
    users: dict[str, ConsoleUser] = Field(default_factory=dict)
    events_db: Path | None = Field(None, description="SQLite event history (default next to the site file)")
    retention_days: float = Field(30.0, gt=0, description="events older than this are deleted")
    push_hz: float = Field(15.0, gt=0, description="track updates per second to each browser (at most the "
                           "fusion rate)")
    max_message_bytes: int = Field(4096, ge=256, description="larger WebSocket messages are refused")
    session_hours: float = Field(12.0, gt=0, description="a login lasts this long")

    @field_validator("users")
    @classmethod
    def _users(cls, v: dict[str, ConsoleUser]) -> dict[str, ConsoleUser]:
        for name in v:
            check_name(name, "console user")
        return v


class SiteConfig(_Section):
    site: str
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    map: MapConfig | None = Field(None, description="needed where the scorer runs; the edge "
                                  "takes the obstacles for its hidden-foot test from it when present")
    cameras: dict[str, CameraConfig] = Field(default_factory=dict)
    start_at: AwareDatetime | None = Field(
        None, description="wall-clock time (Unix seconds or ISO 8601 with a zone) at which every "
        "paced file source plays its first frame, so cameras on several hosts replay in step")
    clock_skew_s: float = Field(
        2.0, ge=0, description="how far ahead of its receiver's clock a role or intercept target "
        "may be stamped (the hosts' clocks and the services' lag): further is refused as 'future'")
    # the tracker's own settings (fusion/params.py), validated here and used as they are
    fusion: TrackerParams = Field(default_factory=TrackerParams)
    state_dir: Path | None = Field(
        None, description="where services keep what must survive a restart (fusion's reserved "
        "track ids, the scorer's role overrides); default .darkpath-state beside the site file")
    scorer: ScorerConfig = Field(default_factory=ScorerConfig)
    robot: RobotConfig = Field(default_factory=RobotConfig)
    console: ConsoleConfig = Field(default_factory=ConsoleConfig)
    source_file: Path | None = Field(None, exclude=True)

    @field_validator("site")
    @classmethod
    def _site(cls, v: str) -> str:
        return check_name(v, "site")

    @field_validator("fusion", mode="before")
    @classmethod
    def _moved(cls, v: Any) -> Any:
        if isinstance(v, dict):
            moved = [f"fusion.{k} {MOVED[k]}" for k in v if k in MOVED]
            if moved:
                raise ValueError("; ".join(moved))
        return v

    @field_validator("cameras")
    @classmethod
    def _cams(cls, v: dict[str, CameraConfig]) -> dict[str, CameraConfig]:
        for name in v:
            check_name(name, "camera")
        return v

    def require_map(self, who: str) -> MapConfig:
        """The map, or a ConfigError naming the file: ``who`` needs it on this host."""
        if self.map is None:
            raise ConfigError(self.source_file or "<site>",
                              [f"map: required field is missing ({who} needs the site map)"])
        return self.map

    def camera(self, name: str) -> CameraConfig:
        if name not in self.cameras:
            known = ", ".join(self.cameras) or "none"
            problem = f"cameras.{name}: no such camera (known: {known})"
            raise ConfigError(self.source_file or "<site>", [problem])
        return self.cameras[name]


def fusion_params(section: dict[str, Any], sets: dict[str, Any] | None = None) -> TrackerParams:
    """A ``fusion:`` section (as in a site file, or ``dataclasses.asdict`` of one) with dotted
    ``sets`` applied (``{"gate.sigma": 0.2}``), validated as the site file's is."""
    data = copy.deepcopy(section)
    for name, value in (sets or {}).items():
        *path, leaf = name.split(".")
        node = data
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = value
    try:
        return SiteConfig.model_validate({"site": "x", "map": {"path": "-"}, "fusion": data}).fusion
    except ValidationError as exc:
        raise ConfigError("<fusion settings>", [_describe(dict(e)) for e in exc.errors()]) from None


def _fmt_loc(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc) or "<top>"


def _describe(err: dict[str, Any]) -> str:
    loc = _fmt_loc(tuple(err.get("loc", ())))
    kind = err.get("type", "")
    msg = err.get("msg", "")
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        return f"{loc}: unknown field (not part of the site schema)"
    if kind == "missing":
        return f"{loc}: required field is missing"
    got = err.get("input")
    if isinstance(got, dict):  # a section-wide check: the message names the field
        return f"{loc}: {msg}"
    got_s = repr(got)
    if len(got_s) > 60:
        got_s = got_s[:57] + "..."
    return f"{loc}: {msg} (got {got_s})"


def _resolve_path(base: Path, p: Path) -> Path:
    p = Path(p).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


def _resolve(base: Path, p: Path | None) -> Path | None:
    return None if p is None else _resolve_path(base, p)


def _resolve_paths(cfg: SiteConfig, base: Path, cameras: Collection[str] | None) -> list[str]:
    """Make relative paths absolute and report files that must exist but do not."""
    problems: list[str] = []
    if cfg.map is not None:
        cfg.map.path = _resolve(base, cfg.map.path)  # type: ignore[assignment]
        # a camera host sharing the core's file may lack the map: its edge runs without it
        if not cfg.map.path.is_file() and not cameras:
            problems.append(f"map.path: file {cfg.map.path} does not exist")
    z = cfg.zenoh
    z.config_file = _resolve(base, z.config_file)
    if z.config_file is not None and not z.config_file.is_file():
        problems.append(f"zenoh.config_file: file {z.config_file} does not exist")
    if z.tls is not None:
        for name in ("root_ca_certificate", "certificate", "private_key"):
            p = _resolve(base, getattr(z.tls, name))
            setattr(z.tls, name, p)
            if p is not None and not p.is_file():
                problems.append(f"zenoh.tls.{name}: file {p} does not exist")
    z.security.dir = _resolve(base, z.security.dir)  # type: ignore[assignment]
    if z.security.enabled and not (z.security.dir / "ca.pem").is_file():
        problems.append(f"zenoh.security.dir: no site CA in {z.security.dir} "
                        "(run `darkpath secure init --site SITE`)")
    if z.auth is not None and z.auth.dictionary_file is not None:
        z.auth.dictionary_file = _resolve(base, z.auth.dictionary_file)
    problems += _resolve_sources(cfg, base, cameras)
    cfg.scorer.calibration = _resolve(base, cfg.scorer.calibration)
    if cfg.scorer.calibration is not None and not cfg.scorer.calibration.is_file():
        problems.append(f"scorer.calibration: file {cfg.scorer.calibration} does not exist")
    cfg.state_dir = _resolve(base, cfg.state_dir) or base / ".darkpath-state"
    cfg.scorer.visibility_cache = _resolve(base, cfg.scorer.visibility_cache) or (
        base / ".darkpath-cache"
    )
    cfg.console.events_db = _resolve(base, cfg.console.events_db) or (base / f"{cfg.site}.events.sqlite")
    return problems


def _resolve_sources(cfg: SiteConfig, base: Path, cameras: Collection[str] | None) -> list[str]:
    """Resolve every file source; report the missing ones among ``cameras`` (None: all) and the
    ``cameras`` the file does not name: a host checks only the cameras it runs."""
    problems = [f"cameras.{name}: no such camera (known: {', '.join(cfg.cameras) or 'none'})"
                for name in (cameras or ()) if name not in cfg.cameras]
    for name, cam in cfg.cameras.items():
        if cam.is_file_source:
            src = _resolve_path(base, Path(cam.source))
            cam.source = str(src)
            if not src.exists() and (cameras is None or name in cameras):
                problems.append(f"cameras.{name}.source: {src} does not exist")
    return problems


_START_AT = TypeAdapter(AwareDatetime)


def parse_start_at(text: str) -> float:
    """``--start-at``: Unix seconds or ISO 8601 with a zone -> Unix seconds."""
    try:
        value: datetime = _START_AT.validate_python(float(text) if _is_number(text) else text)
    except ValidationError:
        raise ValueError(f"--start-at {text!r}: expected Unix seconds or ISO 8601 with a zone "
                         "(2026-12-16T23:00:00Z)") from None
    return value.timestamp()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_site(data: Any, path: str | Path = "<site>", check_files: bool = True,
               cameras: Collection[str] | None = None) -> SiteConfig:
    """Validate an already-loaded mapping as a site configuration; ``cameras``: the cameras this
    host runs, whose sources must exist (None: every camera of the file)."""
    path = Path(path)
    if not isinstance(data, dict):
        raise ConfigError(path, [f"<top>: expected a mapping of sections, got {type(data).__name__}"])
    try:
        cfg = SiteConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(path, [_describe(dict(e)) for e in exc.errors()]) from None
    cfg.source_file = path.resolve() if path.exists() else path
    problems = _resolve_paths(cfg, path.resolve().parent, cameras)
    if problems and check_files:
        raise ConfigError(path, problems)
    return cfg


def load_site(path: str | Path, check_files: bool = True,
              cameras: Collection[str] | None = None) -> SiteConfig:
    """Read and validate a site YAML file (``cameras``: see :func:`parse_site`)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(path, ["<file>: site file not found"]) from None
    except OSError as exc:
        raise ConfigError(path, [f"<file>: cannot read: {exc}"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "<file>"
        raise ConfigError(path, [f"{where}: not valid YAML: {getattr(exc, 'problem', exc)}"]) from None
    return parse_site(data, path, check_files=check_files, cameras=cameras)


def _changed(obj: Any, default: Any, prefix: str) -> list[tuple[str, Any]]:
    """(dotted name, value) of the settings that differ from their defaults."""
    out: list[tuple[str, Any]] = []
    for f in dataclasses.fields(obj):
        v, d = getattr(obj, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(v):
            out += _changed(v, d, f"{prefix}{f.name}.")
        elif v != d:
            out.append((prefix + f.name, v))
    return out


def summary(cfg: SiteConfig) -> str:
    """A readable multi-line summary for `darkpath check-config`."""
    lines = [f"site {cfg.site}  ({cfg.source_file})"]
    z = cfg.zenoh
    sec = []
    if z.secured:
        sec.append(f"site credentials in {z.security.dir} (tcp endpoints served as tls)")
    elif z.tls:
        sec.append("TLS" + (" (mTLS)" if z.tls.enable_mtls else ""))
    if z.auth:
        sec.append("user/password")
    lines.append(
        f"  zenoh: mode {z.mode}, connect {', '.join(z.connect) or '-'}, "
        f"router listens on {', '.join(z.router_listen) or 'its config file / 127.0.0.1:7447'}"
        + (f", config file {z.config_file}" if z.config_file else "")
        + (f", {' + '.join(sec)}" if sec else "")
    )
    lines.append(f"  map: {cfg.map.path if cfg.map else 'none (only the scorer needs it)'}")
    if cfg.start_at is not None:
        lines.append(f"  file sources start at {cfg.start_at.isoformat()}")
    lines.append(f"  cameras ({len(cfg.cameras)}):")
    for name, cam in cfg.cameras.items():
        calib = "homography" if cam.homography else f"{len(cam.ground_points)} marked points"
        intr = f", {cam.intrinsics.model} intrinsics" if cam.intrinsics else ""
        fps = f", {cam.fps:g} fps" if cam.fps else ""
        lines.append(
            f"    {name}: {cam.source} {cam.image_size[0]}x{cam.image_size[1]}{fps}, {calib}{intr}, "
            f"k={cam.background.k:g} D={cam.background.d_mode}"
        )
    f = cfg.fusion
    tuned = ", ".join(f"{k}={v}" for k, v in _changed(f, TrackerParams(), "")) or "tracker defaults"
    lines.append(f"  fusion: {tuned}")
    s = cfg.scorer
    thr = f"calibration {s.calibration}" if s.calibration else "the default prior"
    if s.threshold is not None:
        thr += f", threshold {s.threshold:g}"
    lines.append(f"  scorer: FOV {s.fov_deg:g}°, roles by {s.role_rule}, {thr}")
    r = cfg.robot
    goal = r.namespace.strip("/") + "/" + r.goal_topic if r.namespace else r.goal_topic
    lines.append(
        f"  robot: {'on' if r.enabled else 'off'}, goal topic {goal}, frame {r.frame_id}, "
        f"≤{r.rate_limit_hz:g} Hz" + (f", pose from {r.pose_key}" if r.pose_key else "")
    )
    return "\n".join(lines)


"""The site configuration: one YAML file, validated by pydantic.

``load_site(path)`` returns a :class:`SiteConfig` whose relative paths are resolved against the
file's folder, or raises :class:`ConfigError` naming the file, each field path and what was
expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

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


class ZenohConfig(_Section):
    mode: Literal["client", "peer", "router"] = "client"
    connect: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    listen: list[str] = Field(default_factory=list)
    config_file: Path | None = Field(None, description="a Zenoh JSON5 file applied first")
    multicast_scouting: bool = False
    connect_timeout_ms: int = Field(-1, description="-1 retries forever (services)")
    tls: TlsConfig | None = None
    auth: AuthConfig | None = None
    router_listen: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"],
        description="where `darkpath router` / `darkpath up` listen",
    )

    @field_validator("connect", "listen", "router_listen")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for e in v:
            if "/" not in e:
                raise ValueError(f"endpoint {e!r} must look like tcp/127.0.0.1:7447")
        return v


class MapConfig(_Section):
    path: Path = Field(description="ROS map_server YAML")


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


class BackgroundConfig(_Section):
    train_frames: int = Field(40, ge=2)
    k: float = Field(4.0, gt=0)
    d_mode: Literal["global", "pixel"] = Field("pixel", description="per-pixel D measured better")
    color: bool = False
    min_area_px: int = Field(60, ge=1)
    min_area_m2: float = Field(0.02, ge=0)
    update_rate: float = Field(0.02, ge=0, le=1)
    absorb_after_s: float = Field(30.0, gt=0)
    retrain_fraction: float = Field(0.6, gt=0, le=1)
    morph_kernel: int = Field(3, ge=1)


class ShadowConfig(_Section):
    enabled: bool = True
    beta: float = Field(0.8, gt=0)
    gamma: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _band(self) -> ShadowConfig:
        if self.beta >= self.gamma:
            raise ValueError(f"beta ({self.beta}) must be below gamma ({self.gamma})")
        return self


class FootConfig(_Section):
    """Where on a blob a person stands (edge/foot.py)."""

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


class MarkerConfig(_Section):
    hsv_lower: tuple[int, int, int] = (5, 150, 120)
    hsv_upper: tuple[int, int, int] = (22, 255, 255)
    min_score: float = Field(0.1, ge=0, le=1)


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
    shadow: ShadowConfig = Field(default_factory=ShadowConfig)
    foot: FootConfig = Field(default_factory=FootConfig)
    marker: MarkerConfig = Field(default_factory=MarkerConfig)

    @field_validator("homography")
    @classmethod
    def _h(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and (len(v) != 3 or any(len(r) != 3 for r in v)):
            raise ValueError("homography must be 3x3")
        return v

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


class FusionConfig(_Section):
    """Tracker settings; a field left null takes the tracker's own default
    (fusion.tracker.TrackerParams), so tuned defaults live in one place."""

    cycle_hz: float = Field(50.0, gt=0, description="tracker cycles (and track sets) per second")
    particles: int | None = Field(None, ge=10)
    measurement_sigma: float | None = Field(None, gt=0, description="σ_m of eq. 20, metres")
    process_noise: float | None = Field(None, gt=0)
    motion_model: Literal["random_walk", "constant_velocity"] | None = None
    gate_sigmas: float | None = Field(None, gt=0)
    max_batch_age_s: float | None = Field(None, gt=0)
    reorder_window_s: float | None = Field(None, ge=0)
    confirm_hits: int | None = Field(None, ge=1)
    delete_tau: int | None = Field(None, ge=1)
    delete_log_likelihood: float | None = None
    history_length: int | None = Field(None, ge=1)
    hidden_sigma_m: float | None = Field(
        None, ge=0, description="σ with which a foot-hidden blob weights its track (0: presence only)")
    hidden_explain_m: float | None = Field(
        None, ge=0, description="a foot-hidden leftover this close to a track or a seen-foot leftover "
        "does not start a track (0: off)")
    marker_weight_m: float | None = Field(
        None, ge=0, description="metres of association cost per nat of marker disagreement: an "
        "unmarked blob offered to a track believed a guard (0: the marker is not used)")
    seed: int = 0

    def tracker_overrides(self) -> dict[str, Any]:
        """The set fields under fusion.tracker.TrackerParams' names."""
        names = {
            "particles": "n_particles", "measurement_sigma": "measurement_sigma",
            "process_noise": "process_noise", "motion_model": "motion_model",
            "gate_sigmas": "gate_sigmas", "max_batch_age_s": "max_batch_age_s",
            "reorder_window_s": "reorder_window_s", "confirm_hits": "confirm_hits",
            "delete_tau": "deletion_tau", "delete_log_likelihood": "log_lik_threshold",
            "history_length": "history_length", "hidden_sigma_m": "hidden_sigma_m",
            "hidden_explain_m": "hidden_explain_m", "marker_weight_m": "marker_weight_m",
            "seed": "seed",
        }
        return {dst: getattr(self, src) for src, dst in names.items() if getattr(self, src) is not None}


class ScorerConfig(_Section):
    fov_deg: float = Field(180.0, gt=0, le=360)
    max_range_m: float | None = Field(None, gt=0)
    proximity_d_max_m: float = Field(10.0, gt=0)
    dark_path_alpha: float = Field(4.0, ge=0)
    calibration: Path | None = Field(None, description="JSON from `darkpath scorer calibrate`")
    threshold: float = Field(0.5, ge=0, le=1)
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


class SiteConfig(_Section):
    site: str
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    map: MapConfig
    cameras: dict[str, CameraConfig] = Field(default_factory=dict)
    fusion: FusionConfig = Field(default_factory=FusionConfig)
    scorer: ScorerConfig = Field(default_factory=ScorerConfig)
    robot: RobotConfig = Field(default_factory=RobotConfig)
    source_file: Path | None = Field(None, exclude=True)

    @field_validator("site")
    @classmethod
    def _site(cls, v: str) -> str:
        return check_name(v, "site")

    @field_validator("cameras")
    @classmethod
    def _cams(cls, v: dict[str, CameraConfig]) -> dict[str, CameraConfig]:
        for name in v:
            check_name(name, "camera")
        return v

    def camera(self, name: str) -> CameraConfig:
        if name not in self.cameras:
            known = ", ".join(self.cameras) or "none"
            problem = f"cameras.{name}: no such camera (known: {known})"
            raise ConfigError(self.source_file or "<site>", [problem])
        return self.cameras[name]


def _fmt_loc(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc) or "<top>"


def _describe(err: dict[str, Any]) -> str:
    loc = _fmt_loc(tuple(err.get("loc", ())))
    kind = err.get("type", "")
    msg = err.get("msg", "")
    if kind == "extra_forbidden":
        return f"{loc}: unknown field (not part of the site schema)"
    if kind == "missing":
        return f"{loc}: required field is missing"
    got = err.get("input")
    got_s = repr(got)
    if len(got_s) > 60:
        got_s = got_s[:57] + "..."
    return f"{loc}: {msg} (got {got_s})"


def _resolve(base: Path, p: Path | None) -> Path | None:
    if p is None:
        return None
    p = Path(p).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


def _resolve_paths(cfg: SiteConfig, base: Path) -> list[str]:
    """Make relative paths absolute and report files that must exist but do not."""
    problems: list[str] = []
    cfg.map.path = _resolve(base, cfg.map.path)  # type: ignore[assignment]
    if not cfg.map.path.is_file():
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
    if z.auth is not None and z.auth.dictionary_file is not None:
        z.auth.dictionary_file = _resolve(base, z.auth.dictionary_file)
    for name, cam in cfg.cameras.items():
        if cam.is_file_source:
            src = _resolve(base, Path(cam.source))
            cam.source = str(src)
            if not src.exists():
                problems.append(f"cameras.{name}.source: {src} does not exist")
    cfg.scorer.calibration = _resolve(base, cfg.scorer.calibration)
    if cfg.scorer.calibration is not None and not cfg.scorer.calibration.is_file():
        problems.append(f"scorer.calibration: file {cfg.scorer.calibration} does not exist")
    cfg.scorer.visibility_cache = _resolve(base, cfg.scorer.visibility_cache) or (
        base / ".darkpath-cache"
    )
    return problems


def parse_site(data: Any, path: str | Path = "<site>", check_files: bool = True) -> SiteConfig:
    """Validate an already-loaded mapping as a site configuration."""
    path = Path(path)
    if not isinstance(data, dict):
        raise ConfigError(path, [f"<top>: expected a mapping of sections, got {type(data).__name__}"])
    try:
        cfg = SiteConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(path, [_describe(e) for e in exc.errors()]) from None
    cfg.source_file = path.resolve() if path.exists() else path
    problems = _resolve_paths(cfg, path.resolve().parent)
    if problems and check_files:
        raise ConfigError(path, problems)
    return cfg


def load_site(path: str | Path, check_files: bool = True) -> SiteConfig:
    """Read and validate a site YAML file."""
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
    return parse_site(data, path, check_files=check_files)


def summary(cfg: SiteConfig) -> str:
    """A readable multi-line summary for `darkpath check-config`."""
    lines = [f"site {cfg.site}  ({cfg.source_file})"]
    z = cfg.zenoh
    sec = []
    if z.tls:
        sec.append("TLS" + (" (mTLS)" if z.tls.enable_mtls else ""))
    if z.auth:
        sec.append("user/password")
    lines.append(
        f"  zenoh: mode {z.mode}, connect {', '.join(z.connect) or '-'}, "
        f"router listens on {', '.join(z.router_listen)}"
        + (f", config file {z.config_file}" if z.config_file else "")
        + (f", {' + '.join(sec)}" if sec else "")
    )
    lines.append(f"  map: {cfg.map.path}")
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
    tuned = ", ".join(f"{k}={v}" for k, v in f.tracker_overrides().items()) or "tracker defaults"
    lines.append(f"  fusion: {f.cycle_hz:g} Hz cycle, {tuned}")
    s = cfg.scorer
    thr = f"calibration {s.calibration}" if s.calibration else f"threshold {s.threshold:g}"
    lines.append(f"  scorer: FOV {s.fov_deg:g}°, roles by {s.role_rule}, {thr}")
    r = cfg.robot
    goal = r.namespace.strip("/") + "/" + r.goal_topic if r.namespace else r.goal_topic
    lines.append(
        f"  robot: {'on' if r.enabled else 'off'}, goal topic {goal}, frame {r.frame_id}, "
        f"≤{r.rate_limit_hz:g} Hz" + (f", pose from {r.pose_key}" if r.pose_key else "")
    )
    return "\n".join(lines)


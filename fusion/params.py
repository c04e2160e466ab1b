"""Every setting of the tracker, one frozen dataclass per component, each defined once.

The site file's ``fusion:`` section is :class:`TrackerParams` itself (schemas/config.py
validates it with pydantic and hands the instance to the tracker), so a setting has one name,
one default and one check: ``fusion.gate.sigma`` is ``TrackerParams().gate.sigma``. Frame
counts refer to the paper's frames (``frame_s`` of capture time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final, Literal

from darkpath.fusion.errors import FusionInputError

RANDOM_WALK: Final = "random_walk"
CONSTANT_VELOCITY: Final = "constant_velocity"
MOTION_MODELS = (RANDOM_WALK, CONSTANT_VELOCITY)
ASSIGNMENTS = ("optimal", "greedy")

# pydantic reads this when the site config validates a section: unknown keys are errors
_STRICT: dict[str, Any] = {"extra": "forbid"}


def _need(params: object, ok: bool, name: str, rule: str) -> None:
    if not ok:
        raise FusionInputError(
            f"{type(params).__name__}.{name} must be {rule}, got {getattr(params, name)!r}"
        )


def _positive(params: object, *names: str) -> None:
    for n in names:
        v = getattr(params, n)
        _need(params, math.isfinite(v) and v > 0, n, "> 0")


def _non_negative(params: object, *names: str) -> None:
    for n in names:
        v = getattr(params, n)
        _need(params, math.isfinite(v) and v >= 0, n, ">= 0")


@dataclass(frozen=True)
class FilterParams:
    """The particle filters (bank.py): motion model of eq. 19 and resampling."""

    __pydantic_config__ = _STRICT

    particles: int = 500
    motion_model: Literal["random_walk", "constant_velocity"] = CONSTANT_VELOCITY
    # constant velocity: acceleration spectral density q, m²/s³; random walk: m/√s
    process_noise: float = 0.3
    manoeuvre_fraction: float = 0.05  # of the particles, with manoeuvre_scale × noise std
    manoeuvre_scale: float = 3.0
    resample_ess_fraction: float = 1.0  # 1: resample every update, as the paper
    dtype: Literal["float32", "float64"] = "float32"
    seed: int | None = 0

    def __post_init__(self) -> None:
        _need(self, self.particles >= 1, "particles", ">= 1")
        _need(self, self.motion_model in MOTION_MODELS, "motion_model", f"one of {MOTION_MODELS}")
        _positive(self, "process_noise")
        _need(self, 0 <= self.manoeuvre_fraction <= 1, "manoeuvre_fraction", "in [0, 1]")
        _need(self, self.manoeuvre_scale >= 1, "manoeuvre_scale", ">= 1")
        _need(self, 0 < self.resample_ess_fraction <= 1, "resample_ess_fraction", "in (0, 1]")
        _need(self, self.dtype in ("float32", "float64"), "dtype", "'float32' or 'float64'")


@dataclass(frozen=True)
class GateParams:
    """The measurement model and the 1.5σ gate (association.py): σ_m of eq. 20 is ``sigma``,
    used by the gate, the weights and the initiation's velocity prior alike."""

    __pydantic_config__ = _STRICT

    sigma: float = 0.3  # σ_m, metres: the edge's ground error, far people and all
    sigmas: float = 1.5  # gate half-width in standard deviations
    floor_m: float = 1.25
    assignment: Literal["optimal", "greedy"] = "optimal"

    def __post_init__(self) -> None:
        _positive(self, "sigma", "sigmas")
        _non_negative(self, "floor_m")
        _need(self, self.assignment in ASSIGNMENTS, "assignment", f"one of {ASSIGNMENTS}")


@dataclass(frozen=True)
class MarkerParams:
    """The friendly marker: its evidence per track (friendly.py) and its term in the
    association (friendly.marker_penalty)."""

    __pydantic_config__ = _STRICT

    weight_m: float = 1.0  # metres of association cost per nat of penalty; 0: unused
    miss: float = 0.05  # P(a guard's blob is unmarked)
    false: float = 0.1  # P(anybody else's blob is marked)
    min_marked: float = 1.0  # faded marked count before a track is believed friendly
    rate: float = 0.05  # evidence fading per measurement

    def __post_init__(self) -> None:
        _non_negative(self, "weight_m")
        for n in ("miss", "false"):
            _need(self, 0 < getattr(self, n) < 0.5, n, "in (0, 0.5)")
        _positive(self, "min_marked")
        _need(self, 0 <= self.rate <= 1, "rate", "in [0, 1]")


@dataclass(frozen=True)
class HiddenParams:
    """Blobs whose feet their camera could not see (edge/occluders.py)."""

    __pydantic_config__ = _STRICT

    # σ with which such a blob weights its track; 0: it only counts as presence
    sigma_m: float = 0.0
    # such a leftover this near a track or a seen leftover starts no track; 0: off
    explain_m: float = 2.0
    # farther from everyone, such a leftover may start a track (a person entering with his
    # feet cut by the image border); False: only seen feet start tracks
    start_tracks: bool = False
    # such a blob that carries its edge's ground covariance (long along the camera's ray when the
    # feet are hidden, edge/ground_noise.py) weights its track with it; False: presence only
    weigh_with_cov: bool = True

    def __post_init__(self) -> None:
        _non_negative(self, "sigma_m", "explain_m")


@dataclass(frozen=True)
class InitiationParams:
    """K-of-N persistence of clustered leftovers (initiation.py)."""

    __pydantic_config__ = _STRICT

    radius_m: float = 0.5
    max_speed_mps: float = 2.5
    window: int = 3  # N frames
    hits: int = 2  # K of them
    min_span_s: float = 0.3  # and spanning at least this long
    max_candidates: int = 4096
    past_length: int = 16
    speed_sigma_mps: float = 1.0  # prior per-axis walking velocity spread

    def __post_init__(self) -> None:
        _positive(self, "radius_m", "speed_sigma_mps")
        _non_negative(self, "max_speed_mps", "min_span_s")
        _need(self, 1 <= self.window <= 62, "window", "in 1..62 frames")
        _need(self, 1 <= self.hits <= self.window, "hits", f"in 1..window ({self.window})")
        _need(self, self.max_candidates >= 1, "max_candidates", ">= 1")
        _need(self, self.past_length >= 1, "past_length", ">= 1")


@dataclass(frozen=True)
class DeletionParams:
    """Confirmation, the τ-majority deletion rule, duplicate suppression and identity
    stitching (deletion.py)."""

    __pydantic_config__ = _STRICT

    tau: int = 10
    tentative_tau: int = 4
    log_lik_threshold: float = -4.0
    confirm_hits: int = 2
    merge_distance_m: float = 0.25
    merge_speed_mps: float = 0.5
    merge_frames: int = 5
    stitch_birth_m: float = 0.5
    stitch_keep_m: float = 1.0
    stitch_within_s: float = 5.0

    def __post_init__(self) -> None:
        _need(self, self.tau >= 1, "tau", ">= 1")
        _need(self, 1 <= self.tentative_tau <= self.tau, "tentative_tau", f"in 1..tau ({self.tau})")
        _need(self, math.isfinite(self.log_lik_threshold), "log_lik_threshold", "finite")
        _need(self, self.confirm_hits >= 1, "confirm_hits", ">= 1")
        _non_negative(self, "merge_distance_m", "merge_speed_mps")
        _need(self, self.merge_frames >= 1, "merge_frames", ">= 1")
        _non_negative(self, "stitch_birth_m", "stitch_keep_m", "stitch_within_s")


@dataclass(frozen=True)
class OcclusionParams:
    """Tracks of people hidden by people (occlusion.py): a track that no camera's blob met, whose
    predicted ground point lies in some camera's image inside the box of a blob that went to
    another track, is held (presence for the τ rule; it coasts, unreported) instead of deleted."""

    __pydantic_config__ = _STRICT

    # the longest a track is held since its last measurement, seconds; 0: never held (the
    # default: on held-out runs holding did not help, bench/RESULTS.md)
    hold_s: float = 0.0
    # the other blob's box widened by this fraction of its width on each side (a person just
    # beside the line of sight); its foot row bounds it below (he is behind, not in front)
    box_margin: float = 0.1
    # a held track's particles whose ground point falls outside that box in that camera are
    # weighted by this (he is behind the blob, not beside it); 1: the hold moves no particle
    outside_likelihood: float = 0.05
    # a track nearer than this to the hiding blob's ground point is not held: the blob is his
    # own or a duplicate's, he is not behind it
    min_apart_m: float = 0.75
    # only a track seen over at least this long is held (a young one may be a ghost)
    min_age_s: float = 2.0

    def __post_init__(self) -> None:
        _non_negative(self, "hold_s", "box_margin", "min_apart_m", "min_age_s")
        _need(self, 0 < self.outside_likelihood <= 1, "outside_likelihood", "in (0, 1]")


@dataclass(frozen=True)
class FeederParams:
    """Time alignment of the cameras' batches (feeder.py)."""

    __pydantic_config__ = _STRICT

    # older than the site clock by more: too old for the filters; the batch refines the
    # tracks' history instead (fusion/late.py)
    max_batch_age_s: float = 2.0
    # older by more: dropped as late (30 s: an edge's backlog, edge.backlog.max_age_s)
    max_late_s: float = 30.0
    max_future_s: float = 10.0  # newer by more: its camera's clock is ahead, dropped
    # a frame waits for a camera at most its learned lateness, and never longer than this
    max_wait_s: float = 0.1
    silent_s: float = 1.0  # a camera silent this long is no longer waited for
    max_pending: int = 10000
    # batches one camera may send per second of capture time; more are dropped and counted (a
    # camera flooding its key must not drown the others' evidence, while an outage's backlog,
    # seconds of capture time arriving at once, passes)
    max_camera_hz: float = 60.0

    def __post_init__(self) -> None:
        _positive(self, "max_batch_age_s", "max_future_s", "silent_s", "max_camera_hz")
        _need(self, self.max_late_s >= self.max_batch_age_s, "max_late_s",
              f">= max_batch_age_s ({self.max_batch_age_s})")
        _non_negative(self, "max_wait_s")
        _need(self, self.max_pending >= 1, "max_pending", ">= 1")


@dataclass(frozen=True)
class TrackerParams:
    """The tracker: its components' settings and the frame/slot schedule."""

    __pydantic_config__ = _STRICT

    filter: FilterParams = field(default_factory=FilterParams)
    gate: GateParams = field(default_factory=GateParams)
    marker: MarkerParams = field(default_factory=MarkerParams)
    hidden: HiddenParams = field(default_factory=HiddenParams)
    initiation: InitiationParams = field(default_factory=InitiationParams)
    deletion: DeletionParams = field(default_factory=DeletionParams)
    occlusion: OcclusionParams = field(default_factory=OcclusionParams)
    feeder: FeederParams = field(default_factory=FeederParams)
    frame_s: float = 1.0 / 15.0  # a "frame" of the paper: the cameras' frame period
    time_slot_s: float = 0.034  # batches this close to a filter's time share its predict
    history_length: int = 256
    max_tracks: int = 2000

    def __post_init__(self) -> None:
        _positive(self, "frame_s")
        _non_negative(self, "time_slot_s")
        _need(self, self.history_length >= 1, "history_length", ">= 1")
        _need(self, self.max_tracks >= 1, "max_tracks", ">= 1")


# Where each field of the flat ``fusion:`` section of older site files went.
MOVED = {
    "particles": "moved to fusion.filter.particles",
    "process_noise": "moved to fusion.filter.process_noise",
    "motion_model": "moved to fusion.filter.motion_model",
    "seed": "moved to fusion.filter.seed",
    "measurement_sigma": "moved to fusion.gate.sigma",
    "gate_sigmas": "moved to fusion.gate.sigmas",
    "marker_weight_m": "moved to fusion.marker.weight_m",
    "hidden_sigma_m": "moved to fusion.hidden.sigma_m",
    "hidden_explain_m": "moved to fusion.hidden.explain_m",
    "confirm_hits": "moved to fusion.deletion.confirm_hits",
    "delete_tau": "moved to fusion.deletion.tau",
    "delete_log_likelihood": "moved to fusion.deletion.log_lik_threshold",
    "max_batch_age_s": "moved to fusion.feeder.max_batch_age_s",
    "reorder_window_s": "moved to fusion.feeder.max_wait_s (the longest wait; each camera has its own)",
    "cycle_hz": "is gone: fusion processes a frame as soon as its cameras have delivered",
}

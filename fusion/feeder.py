"""The feeder: the cameras' batches put in capture-time order, each frame as soon as it is whole.

Batches (one camera frame each) arrive in any order and carry their camera's capture time
``t``. ``push`` checks and buffers them; ``ready(now)`` hands on, sorted by capture time, the
buffered batches that no camera can still precede:

- A camera's frame period is learned from its capture times, so after its batch at t_c the
  next one is not due before t_c + period (less a slack of its jitter): cameras staggered in
  phase hold nobody up.
- A camera that misses a frame is waited for as long as it is usually late (its lateness,
  learned per camera: capture time against the site clock at arrival, mean plus four
  deviations), never longer than ``max_wait_s``; then the others go on without it, and its
  batch, if it still comes, is processed out of order.
- A camera silent for ``silent_s`` is no longer waited for.

The site clock (``clock``) maps the caller's arrival times to capture time: per camera its
newest capture time plus the time since that batch arrived, and of those the low median over
the cameras heard within ``silent_s``. A camera whose clock jumps ahead therefore never leads
it: its batches more than ``AHEAD_S`` ahead are held until the site clock reaches them and the
camera is flagged (``ahead``: its lead, seconds), those more than ``max_future_s`` ahead are
dropped (reason "future"); the other cameras' batches are untouched either way. When no
camera was heard within ``silent_s`` (every edge stalled, say at its start, or the site was
idle) the clock is set again by the next batch, and for ``max_batch_age_s`` (later its
batches would be too old for the filters anyway) the cameras silent through it are waited for:
each one's next batch sets its own offset however late it looks (up to ``max_future_s -
AHEAD_S``: the others are then held, not dropped), so edges that stalled together and come
back apart are processed in capture-time order, not judged late.

Late batches (an outage's backlog, a camera far behind): one older than ``max_batch_age_s``
behind the site clock is too old for the filters but not for the tracks' past, so it is kept
apart (``take_late``, counted per camera in ``to_history``) for the tracker to refine the
history with (fusion/late.py); only one older than ``max_late_s`` is dropped ("late").

The rate of a camera is judged on capture time, not arrival: at most ``max_camera_hz``
batches per second of its capture time (``_RateBuckets``), so a backlog of seconds arriving
at once passes while a flood (many batches stamped now, or one time over and over) is dropped
("over_rate"). Duplicates are found per (camera, epoch): a new epoch (the camera restarted,
its seq starts over) is accepted at once. Every drop is counted per camera and reason
(``drops``), and every batch that never arrived (``missing``: per camera and epoch, the
sequence numbers between the lowest and the highest heard that have not come, dropped ones
included as arrived; the gaps of an epoch no longer remembered stay counted) shows what the
network lost.

Without arrival times (``arrival=None``: offline, replays, tests) a batch arrives at its own
capture time, so the site clock is the caller's ``now``, and "late" and "future" are judged
against the newest ``now`` given to ``ready``.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from darkpath.fusion.params import FeederParams

DROP_REASONS = ("malformed", "duplicate", "late", "future", "over_rate", "overflow")
_SEEN = 4096  # seqs remembered per (camera, epoch)
_EPOCHS = 2  # epochs remembered per camera (a restart may overlap its last batches)
_RATE = 0.1  # of the period and lateness averages
_MARGIN_S = 0.002  # a camera's wait beyond its learned lateness
AHEAD_S = 1.0  # a camera whose batches lead the site clock by more is flagged
# a measurement covariance's standard deviations must lie within these (metres)
COV_MIN_M = 0.01
COV_MAX_M = 20.0


@dataclass(frozen=True)
class Batch:
    """One camera frame's measurements, checked."""

    camera: str
    seq: int
    t: float
    xy: np.ndarray  # (M, 2) ground metres
    marker: np.ndarray  # (M,) friendly marker score in [0, 1]
    hidden: np.ndarray | None = None  # (M,) bool: foot hidden (edge/occluders.py); None: none
    epoch: int = 0
    cov: np.ndarray | None = None  # (M, 2, 2) ground covariance, m² (edge/ground_noise.py); None: σ_m² I
    bbox: np.ndarray | None = None  # (M, 4) image boxes x0, y0, x1, y1 px (occlusion.py); None: unknown


class _RateBuckets:
    """Batches admitted per whole second of capture time."""

    def __init__(self) -> None:
        self.count: dict[int, int] = {}

    def admit(self, t: float, hz: float, oldest: float) -> bool:
        """Room for one more batch at capture time ``t``; seconds before ``oldest`` (no batch
        from then can still be taken) are forgotten, so memory stays bounded."""
        second = math.floor(t)
        n = self.count.get(second, 0)
        if n >= hz:
            return False
        self.count[second] = n + 1
        if len(self.count) > 64 and math.isfinite(oldest):
            for k in [k for k in self.count if k < oldest - 1]:
                del self.count[k]
        return True


class _Camera:
    """What the feeder knows of one camera."""

    def __init__(self) -> None:
        self.rate = _RateBuckets()
        self.seen: dict[int, tuple[deque[int], set[int]]] = {}
        self.span: dict[int, list[int]] = {}  # per epoch: lowest and highest seq, how many came
        self.missing_before = 0  # seqs that never came in the epochs no longer remembered
        self.newest_t = -math.inf
        self.arrival = -math.inf  # caller's time of the newest batch's arrival
        self.period = math.nan
        self.period_dev = 0.0
        self.late_mean = 0.0
        self.late_dev = 0.0

    def duplicate(self, epoch: int, seq: int) -> bool:
        """Whether (epoch, seq) arrived before; if not, it is remembered and its gap closed."""
        if epoch not in self.seen:
            if len(self.seen) >= _EPOCHS:
                old = next(iter(self.seen))
                self.seen.pop(old)
                lo, hi, n = self.span.pop(old)
                self.missing_before += hi - lo + 1 - n
            self.seen[epoch] = (deque(), set())
        order, members = self.seen[epoch]
        if seq in members:
            return True
        order.append(seq)
        members.add(seq)
        if len(order) > _SEEN:
            members.discard(order.popleft())
        span = self.span.setdefault(epoch, [seq, seq, 0])
        span[0], span[1], span[2] = min(span[0], seq), max(span[1], seq), span[2] + 1
        return False

    @property
    def missing(self) -> int:
        """Seqs between the lowest and the highest heard of an epoch that have not come."""
        return self.missing_before + sum(hi - lo + 1 - n for lo, hi, n in self.span.values())

    def learn(self, t: float, arrival: float, late: float) -> None:
        if t > self.newest_t:
            gap = t - self.newest_t
            if math.isnan(self.period):
                if gap < 1.0:
                    self.period = gap
            elif gap < 1.5 * self.period:  # not across a missed frame
                self.period_dev += _RATE * (abs(gap - self.period) - self.period_dev)
                self.period += _RATE * (gap - self.period)
            self.newest_t, self.arrival = t, arrival
        self.late_dev += _RATE * (abs(late - self.late_mean) - self.late_dev)
        self.late_mean += _RATE * (late - self.late_mean)

    def next_due(self) -> float:
        """Capture time before which this camera has delivered everything it will."""
        if math.isnan(self.period):
            return self.newest_t
        return self.newest_t + self.period - max(3.0 * self.period_dev, 0.1 * self.period)

    def wait(self, max_wait_s: float) -> float:
        return min(max_wait_s, max(0.0, self.late_mean + 4.0 * self.late_dev) + _MARGIN_S)


class Feeder:
    """Checks, buffers and orders the batches of every camera (module docstring)."""

    def __init__(self, params: FeederParams = FeederParams()) -> None:
        self.params = params
        self.cameras: dict[str, _Camera] = {}
        self.drops: dict[str, Counter[str]] = {}
        self.pending: list[Batch] = []
        self.late: list[Batch] = []  # too old for the filters, in time for the history
        self.to_history: Counter[str] = Counter()  # per camera: batches kept as late
        self.ahead: dict[str, float] = {}  # cameras leading the site clock: by how much, s
        self._offset = math.nan  # site clock minus the caller's time, at the last check
        self._now = -math.inf  # newest site clock given to ready
        self._clock_wall = math.nan  # the caller's time of the last clock reading
        self._rejoin: set[str] = set()  # silent through the last reset of the clock
        self._rejoin_until = -math.inf

    def _active(self, wall: float) -> list[_Camera]:
        s = self.params.silent_s
        return [c for c in self.cameras.values() if wall - c.arrival <= s]

    def clock(self, wall: float) -> float:
        """The site clock (capture time) at the caller's time ``wall``; -inf before any batch.
        One burst of batches arriving together is judged against one reading."""
        if wall != self._clock_wall or math.isnan(self._offset):
            offsets = sorted(c.newest_t - c.arrival for c in self._active(wall))
            if offsets:
                self._offset = offsets[(len(offsets) - 1) // 2]
            self._clock_wall = wall
        return -math.inf if math.isnan(self._offset) else wall + self._offset

    def _drop(self, camera: str, reason: str) -> str:
        self.drops.setdefault(camera, Counter())[reason] += 1
        return reason

    def push(self, batch: Batch | None, camera: str, arrival: float | None = None) -> str | None:
        """Buffer one checked batch (None: it was malformed) from ``camera``, arrived at the
        caller's time ``arrival`` (None: at its capture time). Returns None when it is kept,
        else why it was dropped (one of DROP_REASONS)."""
        if batch is None:
            return self._drop(camera, "malformed")
        p = self.params
        if arrival is None:
            wall, now = batch.t, self._now
        else:
            wall = float(arrival)
            if not self._active(wall):  # nobody feeds the site clock now: it is set again
                self._offset = math.nan
                self._rejoin, self._rejoin_until = {*self.cameras, camera}, wall + p.max_batch_age_s
            now = self.clock(wall)
        cam = self.cameras.get(camera)
        if cam is None:
            cam = self.cameras[camera] = _Camera()
        if cam.duplicate(batch.epoch, batch.seq):
            return self._drop(camera, "duplicate")
        rejoin = (camera in self._rejoin and wall <= self._rejoin_until
                  and not batch.t < now - (p.max_future_s - AHEAD_S))
        if math.isfinite(now) and batch.t > now + p.max_future_s:
            self.ahead[camera] = batch.t - now
            return self._drop(camera, "future")
        if math.isfinite(now) and batch.t > now + AHEAD_S:
            self.ahead[camera] = batch.t - now
        else:
            self.ahead.pop(camera, None)
        if math.isfinite(now) and batch.t < now - p.max_late_s:
            return self._drop(camera, "late")
        if not cam.rate.admit(batch.t, p.max_camera_hz, now - p.max_late_s):
            return self._drop(camera, "over_rate")
        if len(self.pending) + len(self.late) >= p.max_pending:
            return self._drop(camera, "overflow")
        if rejoin:
            self._rejoin.discard(camera)
            cam.newest_t = -math.inf  # its offset is set by this batch
            self._clock_wall = math.nan  # and the clock read again with it
        elif math.isfinite(now) and batch.t < now - p.max_batch_age_s:
            self.late.append(batch)
            self.to_history[camera] += 1
            return None
        cam.learn(batch.t, wall, (now - batch.t) if arrival is not None and math.isfinite(now) else 0.0)
        if arrival is not None and math.isnan(self._offset):  # the clock set again, by this one
            self._offset = cam.newest_t - cam.arrival
        self.pending.append(batch)
        return None

    def missing(self) -> dict[str, int]:
        """Per camera: batches its edge sent that have not arrived (module docstring)."""
        return {name: cam.missing for name, cam in self.cameras.items()}

    def take_late(self) -> list[Batch]:
        """The late batches kept since the last call, in capture-time order."""
        out, self.late = self.late, []
        out.sort(key=lambda b: (b.t, b.camera, b.seq))
        return out

    def _cutoff(self, now: float) -> float:
        """Capture time up to which every expected camera has delivered or was waited out."""
        wall = now - (0.0 if math.isnan(self._offset) else self._offset)
        cut = math.inf
        for c in self._active(wall):
            cut = min(cut, max(c.next_due(), now - c.wait(self.params.max_wait_s)))
        if wall <= self._rejoin_until:
            for name in self._rejoin:
                cut = min(cut, self.cameras[name].newest_t) if name in self.cameras else cut
        return now if cut == math.inf else cut

    def ready(self, now: float) -> tuple[list[Batch], float]:
        """The batches that can be processed at site clock ``now``, in capture-time order,
        and the capture time up to which the input is complete."""
        self._now = max(self._now, now)
        cut = self._cutoff(now)
        if not self.pending:
            return [], cut
        out = [b for b in self.pending if b.t <= cut]
        if out:
            self.pending = [b for b in self.pending if b.t > cut]
            out.sort(key=lambda b: (b.t, b.camera, b.seq))
        return out, cut

    def due(self, now: float) -> float:
        """Site-clock time at which the oldest pending batch is processed even if a camera it
        waits for sends nothing (inf: nothing pending)."""
        if not self.pending:
            return math.inf
        first = min(b.t for b in self.pending)
        wall = now - (0.0 if math.isnan(self._offset) else self._offset)
        due = first
        for c in self._active(wall):
            if c.next_due() < first:
                due = max(due, first + c.wait(self.params.max_wait_s))
        return due

    def wall_of(self, clock: float) -> float:
        """The caller's time at which the site clock reads ``clock``."""
        return clock - (0.0 if math.isnan(self._offset) else self._offset)


def checked_cov(cov: object, m: int) -> np.ndarray | None:
    """``cov`` as (m, 2, 2) float64 covariances, symmetric and positive definite with standard
    deviations within [COV_MIN_M, COV_MAX_M] (an eigenvalue check), or None when anything is off."""
    try:
        r = np.array(cov, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if r.shape != (m, 2, 2) or not np.isfinite(r).all():
        return None
    a, b, c = r[:, 0, 0], r[:, 0, 1], r[:, 1, 1]
    if np.any(np.abs(b - r[:, 1, 0]) > 1e-9 * (np.abs(a) + np.abs(c))):
        return None
    half, mid = np.sqrt(0.25 * (a - c) ** 2 + b * b), 0.5 * (a + c)
    if m and (float((mid - half).min()) < COV_MIN_M**2 or float((mid + half).max()) > COV_MAX_M**2):
        return None
    return r


def parse_batch(
    camera: object, seq: object, t: object, xy: object, marker: object = None,
    hidden: object = None, epoch: object = 0, cov: object = None, bbox: object = None,
) -> Batch | int:
    """A checked Batch, or the number of measurements (0 if unknown) of a malformed one
    (``cov``, the measurements' ground covariances, is checked by ``checked_cov``; ``bbox``,
    their image boxes, must be (M, 4) finite with x0 <= x1, y0 <= y1)."""
    try:
        arr = np.array(xy, dtype=np.float64)  # a copy: the caller may reuse its buffer
    except (TypeError, ValueError):
        return 0
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        return 0
    m = int(arr.shape[0])
    if not isinstance(camera, str) or not camera:
        return m
    if isinstance(seq, bool) or not isinstance(seq, int | np.integer):
        return m
    if isinstance(epoch, bool) or not isinstance(epoch, int | np.integer):
        return m
    if not isinstance(t, int | float | np.integer | np.floating) or isinstance(t, bool):
        return m
    tf = float(t)
    if not math.isfinite(tf) or not np.isfinite(arr).all():
        return m
    if marker is None:
        mk = np.zeros(m)
    else:
        try:
            mk = np.array(marker, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return m
        if mk.shape[0] != m:
            return m
        if m:
            lo, hi = float(mk.min()), float(mk.max())  # NaN or inf anywhere shows here
            if not (math.isfinite(lo) and math.isfinite(hi)):
                return m
            if lo < 0.0 or hi > 1.0:
                np.clip(mk, 0.0, 1.0, out=mk)
    hid = None
    if hidden is not None:
        try:
            hid = np.asarray(hidden).reshape(-1)
        except (TypeError, ValueError):
            return m
        if hid.shape[0] != m or hid.dtype.kind not in "bui":
            return m
        hid = hid.astype(bool)
        if not hid.any():
            hid = None
    r = None
    if cov is not None:
        r = checked_cov(cov, m)
        if r is None:
            return m
    box = None
    if bbox is not None:
        try:
            box = np.array(bbox, dtype=np.float64).reshape(-1, 4)
        except (TypeError, ValueError):
            return m
        if box.shape[0] != m or not np.isfinite(box).all():
            return m
        if np.any(box[:, 2] < box[:, 0]) or np.any(box[:, 3] < box[:, 1]):
            return m
    return Batch(camera, int(seq), tf, arr, mk, hid, int(epoch), r, box)

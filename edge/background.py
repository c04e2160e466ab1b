"""The W4-style background model (paper section 2), vectorised, for gray and colour frames.

Training over N samples gives, per pixel, the minimum N(x), the maximum M(x), the largest
inter-frame difference D(x) and the mean I_b(x). As in W4 (Haritaoglu et al. 2000), a training
sample counts only where it lies near the pixel's median, so something moving through the view
while the model trains does not widen the band. W4 measures "near" in standard deviations, which
people walking through inflate (a pixel covered a third of the time has a σ of tens of grey
levels); here it is ``reject_sigma`` robust sigmas, 1.4826 × the median absolute deviation,
which stays the sensor's noise while the background is seen in more than half the samples. A
first model comes from the first ``train_frames`` frames, so detection starts early; the
model is then fitted again from every ``train_stride``-th frame of a window ``train_stride``
times as long, which outlasts a passer-by.

Flutter (W4 has one band per pixel; the paper is silent): the rejection above also throws out
what moves *in place* — barrier tape or a flag in the wind, leaves, a screen — which then stays
foreground for good, a row of false blobs. So the samples a pixel rejected are looked at once
more: where most of them lie near their own median (within ``FLUTTER_SPREAD`` grey levels), far
from the pixel's median, in at least ``flutter_fraction`` of the samples and in at least
``flutter_runs`` separate runs over the window, the pixel has a second, recurring appearance,
and its range of those samples is a second band (with the same k·D margin). A person
standing through the window is one run; people walking through a pixel look different from
each other, so their samples do not gather near one value often enough.

Foreground (the band form adopted in PAPER.md; eq. 1 as printed is inverted):

    I(x) < N(x) − k·D  or  I(x) > M(x) + k·D,      k = 4

and, at a fluttering pixel, also outside its second band [N₂ − k·D, M₂ + k·D].

D is either the pixel's own D(x) (``d_mode="pixel"``) or one global D, the median of D(x)
over the image, per channel (``d_mode="global"``, W4's choice). Colour frames: the band is
applied per channel and a pixel is foreground when *any* channel is out of its band (a change
in hue alone is a change). D is floored at ``d_floor`` grey levels.

Default ``d_mode="pixel"``, chosen by measurement (bench/edge.py, recorded in
bench/RESULTS.md): pixel-level F1 of the band rule on objects with known masks pasted into the
real bgslibrary footage (video.avi's empty road) is equal for both (0.941 gray, 0.938 colour:
MPEG-4 coding copies static blocks, so D(x) is 0 almost everywhere and the floor ``d_floor``
sets the band for both), and on simulated footage whose noise grows with brightness (σ 1.5-4,
a dim region, a flickering lamp, JPEG coding) per-pixel D is better (F1 0.918 vs 0.912 gray,
0.986 vs 0.979 colour): one global D is the median noise, too wide for the quiet dim parts,
where it misses dark objects. Per-pixel D(x) under-estimates the noise only where training saw
none, which the floor ``d_floor`` (2 grey levels, so a band of at least ±8) covers. W4's
global D remains available.

Maintenance (the paper is silent; W4 has pixel and object updates), every ``update_every``
frames, from the pixels classified background only:
- slow update: I_b ← I_b + α (I − I_b) (the band moves with I_b);
- band upkeep: N and M (kept relative to I_b) go on tracking the ``band_quantile`` low and high
  quantiles of the background pixels, ``band_step`` grey levels at a time (a stochastic quantile
  estimate: N rises by step·q, falls by step·(1 − q) when I < N), so a band trained too wide
  narrows and one trained too narrow widens; the rule I < N − kD or I > M + kD is unchanged;
- ghosts: edge/ghosts.py finds foreground that is the background's own object gone (its outline
  has the background's edges, not the frame's); ``absorb`` makes it background at once;
- absorption: a pixel foreground for ``absorb_after_s`` without a break (sampled at the upkeep
  frames) takes the current value as its background (an object that stopped and stays
  becomes background);
- an absorbed pixel (ghost or stopped object) relearns its band too: N = M = I_b and D the
  image's median D(x), for the band it had was the object's (a person swaying where he stood
  leaves a wide D, a blind spot); band upkeep then fits N and M to what is there. The strided
  refit keeps the absorbed pixels as they are (its samples are older than that knowledge);
- an absorbed region then trains again, as the model did at its start: its box's next
  ``train_frames`` samples, every ``train_stride``-th frame, give its I_b, band, D and flutter
  band (what the object hid may flutter: tape behind a person who stood through the training
  is foreground for good otherwise);
- exposure (gain) compensation: cameras with automatic gain brighten or darken the whole frame
  when a large object enters; the frame's gain against the background, the median of
  I/I_b over a sparse grid of pixels, is divided out (a 256-entry lookup table)
  before the band rule, so a gain step does not turn the frame into foreground (within
  ``GAIN_TOLERANCE`` of unity the frame is left as is: 2 % is 2.5 grey levels at mid-grey,
  well inside the band's floor of ±4·d_floor);
- global retrain: when more than ``retrain_fraction`` of the frame is foreground for
  ``retrain_after_frames`` frames in a row (lights switched), the model retrains from the
  next N frames; meanwhile its state is "calibrating".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from darkpath.schemas.config import BackgroundConfig

DMode = Literal["global", "pixel"]
State = Literal["training", "running", "calibrating"]
ProgressFn = Callable[[int, int], None]


class BackgroundError(ValueError):
    """Bad background-model input (wrong frame size or channels)."""


@dataclass
class W4Stats:
    """Per-pixel training statistics: min N, max M, max inter-frame difference D, mean I_b,
    and the flutter band N₂, M₂ (N₂ = 255 > M₂ = 0 where a channel has none)."""

    N: np.ndarray  # uint8
    M: np.ndarray  # uint8
    D: np.ndarray  # uint8
    mean: np.ndarray  # float32
    N2: np.ndarray  # uint8
    M2: np.ndarray  # uint8


def in_range_all(img: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """uint8 mask, 255 where lower ≤ img ≤ upper in every channel (= cv2.inRange), faster.

    For (H, W, 3) images the test runs on the interleaved bytes as one (H, 3W) plane, and the
    three per-channel answers (0/255) are combined by a gray conversion: its weights sum to
    one, so only 255 in all three channels gives 255.
    """
    if img.ndim == 2:
        return cv2.inRange(img, lower, upper)
    h, w, c = img.shape
    flat = cv2.inRange(img.reshape(h, w * c), lower.reshape(h, w * c), upper.reshape(h, w * c))
    both = cv2.cvtColor(flat.reshape(h, w, c), cv2.COLOR_BGR2GRAY)
    return cv2.threshold(both, 254, 255, cv2.THRESH_BINARY)[1]


GAIN_TOLERANCE = 0.02
MAD_SIGMA = 1.4826  # σ of a normal distribution per median absolute deviation
MIN_SPREAD = 2.0  # grey levels: a sample this near the median is always used (coding, rounding)
FLUTTER_SPREAD = 24  # grey levels: a flutter appearance's samples lie this near their median
LOCAL_FITS = 4  # absorbed regions training again at once, at most
LOCAL_MAX_SHARE = 0.125  # of the frame: a larger absorbed region's box is not trained again


def train_w4(stack: np.ndarray, reject_sigma: float = 2.5, flutter_fraction: float = 0.0,
             flutter_runs: int = 4, rows_per_chunk: int = 8) -> W4Stats:
    """W4 statistics of a (T, H, W[, C]) uint8 stack of training frames.

    A sample is used where |I − median| ≤ max(reject_sigma · 1.4826 · MAD, 2); D(x) is the
    largest |I_t − I_{t−1}| over consecutive samples that are both used. The flutter band
    (module docstring) comes from the rejected samples within ``FLUTTER_SPREAD`` of their
    (lower) median, where those are at least ``flutter_fraction`` of the T samples, in at least
    ``flutter_runs`` runs, and their median is more than ``FLUTTER_SPREAD`` from the pixel's
    (``flutter_fraction`` 0: none). Worked in row chunks so the temporaries stay small.
    """
    if stack.ndim not in (3, 4) or stack.dtype != np.uint8 or stack.shape[0] < 2:
        raise BackgroundError(f"training stack must be (T>=2, H, W[, C]) uint8, got "
                              f"{stack.shape} {stack.dtype}")
    T, shape = stack.shape[0], stack.shape[1:]
    N = np.empty(shape, np.uint8)
    M = np.empty(shape, np.uint8)
    D = np.empty(shape, np.uint8)
    N2 = np.full(shape, 255, np.uint8)
    M2 = np.zeros(shape, np.uint8)
    mean = np.empty(shape, np.float32)
    for r0 in range(0, shape[0], rows_per_chunk):
        rows = slice(r0, r0 + rows_per_chunk)
        s = stack[:, rows].astype(np.int16)
        med = np.median(s, axis=0)
        dev = np.abs(s - med)
        sigma = MAD_SIGMA * np.median(dev, axis=0)
        used = dev <= np.maximum(reject_sigma * sigma, MIN_SPREAD)
        N[rows] = np.where(used, s, 255).min(axis=0)
        M[rows] = np.where(used, s, 0).max(axis=0)
        both = used[1:] & used[:-1]
        d = np.where(both, np.abs(s[1:] - s[:-1]), 0).max(axis=0)
        D[rows] = d
        cnt = used.sum(axis=0)
        mean[rows] = (np.where(used, s, 0).sum(axis=0, dtype=np.float32) / np.maximum(cnt, 1))
        if flutter_fraction > 0:
            n2, m2 = _flutter_band(s, ~used, med, flutter_fraction * T, flutter_runs)
            N2[rows], M2[rows] = n2, m2
    return W4Stats(N=N, M=M, D=D, mean=mean, N2=N2, M2=M2)


def _flutter_band(s: np.ndarray, rejected: np.ndarray, med: np.ndarray, min_count: float,
                  min_runs: int) -> tuple[np.ndarray, np.ndarray]:
    """N₂, M₂ of one row chunk (``train_w4``): the range of the rejected samples near their
    median where they recur (empty, 255 > 0, elsewhere)."""
    n_rej = rejected.sum(axis=0)
    order = np.sort(np.where(rejected, s, np.int16(32767)), axis=0)
    k = np.maximum(n_rej - 1, 0) // 2
    m2 = np.take_along_axis(order, k[None], axis=0)[0]
    near = rejected & (np.abs(s - m2) <= FLUTTER_SPREAD)
    runs = near[0].astype(np.int32) + (near[1:] & ~near[:-1]).sum(axis=0)
    ok = (near.sum(axis=0) >= min_count) & (runs >= min_runs) \
        & (np.abs(m2 - med) > FLUTTER_SPREAD)
    near &= ok
    return (np.where(near, s, 255).min(axis=0).astype(np.uint8),
            np.where(near, s, 0).max(axis=0).astype(np.uint8))


def band_width(stats: W4Stats, d_mode: DMode, d_floor: float = 1.0) -> np.ndarray:
    """D used in the band rule: D(x) itself, or the median of D(x) per channel (float32)."""
    D = stats.D.astype(np.float32)
    if d_mode == "pixel":
        return np.maximum(D, d_floor)
    if D.ndim == 3:
        g = np.median(D.reshape(-1, D.shape[2]), axis=0).astype(np.float32)
        return np.broadcast_to(np.maximum(g, d_floor), D.shape).copy()
    return np.full(D.shape, max(float(np.median(D)), d_floor), np.float32)


def _any_channel(ok: np.ndarray) -> np.ndarray:
    """bool (H, W) of a per-channel (H, W[, C]) bool: true in some channel."""
    return ok if ok.ndim == 2 else np.any(ok, axis=2)


def _fluttering(stats: W4Stats) -> np.ndarray:
    """bool (H, W): pixels with a flutter band in some channel."""
    return _any_channel(np.less_equal(stats.N2, stats.M2))


def _box(mask: np.ndarray) -> tuple[slice, slice]:
    """The smallest (rows, cols) box holding every true pixel of ``mask`` (some must be)."""
    ys, xs = np.nonzero(mask)
    return slice(int(ys.min()), int(ys.max()) + 1), slice(int(xs.min()), int(xs.max()) + 1)


def _flutter_range(stats: W4Stats, roi: tuple[slice, slice], px: np.ndarray, dk: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The flutter band's in-band range [N₂ − kD, M₂ + kD] over ``roi`` of ``stats`` at the
    pixels ``px`` (bool, the roi's shape; empty, 255 > 0, elsewhere), with ``dk`` (k·D over the
    roi). At a fluttering colour pixel a channel without a flutter band keeps its own band
    (the appearance must match in every channel)."""
    n2, m2 = stats.N2[roi].astype(np.float32), stats.M2[roi].astype(np.float32)
    if n2.ndim == 3:
        own = ~np.less_equal(stats.N2[roi], stats.M2[roi]) & px[..., None]
        n2[own], m2[own] = stats.N[roi][own], stats.M[roi][own]
    half = np.float32(0.4999)
    lower = np.clip(n2 - dk + half, 0, 255)
    upper = np.clip(m2 + dk - half, 0, 255)
    lower[~px], upper[~px] = 255, 0
    return np.rint(lower).astype(np.uint8), np.rint(upper).astype(np.uint8)


@dataclass
class _LocalFit:
    """An absorbed region training again: its box, its pixels (bool, the box's shape) and
    the samples so far."""

    roi: tuple[slice, slice]
    where: np.ndarray
    stack: np.ndarray
    n: int = 0


class BackgroundModel:
    """Band-rule foreground with training, slow update, absorption and global retrain.

    Call ``apply(frame)`` once per frame: it returns None while training or calibrating and
    otherwise the foreground mask (uint8 0/255) before shadow removal, and it keeps the model
    up to date. ``state`` is "training", "running" or "calibrating"; ``version`` increases each
    time the background (``mean``) changes, so dependent bounds can be refreshed.
    """

    def __init__(self, params: BackgroundConfig | None = None, fps: float = 15.0,
                 progress: ProgressFn | None = None) -> None:
        self.params = params or BackgroundConfig()
        if fps <= 0:
            raise BackgroundError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)
        self.progress = progress
        self.state: State = "training"
        self.version = 0
        self.retrain_count = 0
        self._stack: np.ndarray | None = None
        self._n_train = 0
        self._n_seen = 0
        self._n_wide = 0
        self._wide: np.ndarray | None = None
        self._shape: tuple[int, ...] | None = None
        self.mean: np.ndarray | None = None
        self.lower: np.ndarray | None = None
        self.upper: np.ndarray | None = None
        self._lo_off: np.ndarray | None = None
        self._hi_off: np.ndarray | None = None
        self._fg_run: np.ndarray | None = None
        self._flutter: tuple[tuple[slice, slice], np.ndarray, np.ndarray] | None = None
        self._absorbed: np.ndarray | None = None  # bool, pixels absorbed while refining
        self._local: list[_LocalFit] = []  # absorbed regions training again
        self._big_run = 0
        self._frame_no = 0
        self.last_fraction = 0.0
        self.gain = 1.0
        self.last_input: np.ndarray | None = None  # last frame as segmented (gain removed)
        self._grid: tuple[slice, slice] = (slice(None), slice(None))
        self._grid_at = np.zeros(0, np.intp)  # flat indices of the gain grid's samples
        self._ref_at = np.zeros(0, np.intp)  # those where I_b > 8
        self.absorb_frames = max(1, round(self.params.absorb_after_s * self.fps))

    # ------------------------------------------------------------------ training
    @property
    def channels(self) -> int:
        return 3 if self.params.color else 1

    def _check(self, frame: np.ndarray) -> np.ndarray:
        if frame is None or frame.dtype != np.uint8:
            raise BackgroundError("frames must be uint8 arrays")
        want = 3 if self.params.color else 2
        if frame.ndim != want or (want == 3 and frame.shape[2] != 3):
            raise BackgroundError(f"expected a {'BGR (H, W, 3)' if want == 3 else 'gray (H, W)'}"
                                  f" frame, got shape {frame.shape}")
        if self._shape is not None and frame.shape != self._shape:
            raise BackgroundError(f"frame shape {frame.shape} differs from the model's "
                                  f"{self._shape}")
        return frame

    def train_step(self, frame: np.ndarray) -> bool:
        """Offer one frame; True when it completed a (re)fit.

        The first ``train_frames`` frames give a first model at once; every
        ``train_stride``-th frame is a sample of the second fit, which comes when
        ``train_frames`` of those are in (the window then outlasts a passer-by). One buffer of
        ``train_frames`` frames serves both: after the first fit, its strided frames are moved
        to its front and the later samples fill the rest.
        """
        frame = self._check(frame)
        T, stride = self.params.train_frames, self.params.train_stride
        if self._shape is None:
            self._shape = frame.shape
        self._n_seen += 1
        if self.state != "running":
            if self._stack is None:
                self._stack = np.empty((T, *frame.shape), np.uint8)
            self._stack[self._n_train] = frame
            self._n_train += 1
            if self.progress is not None:
                self.progress(self._n_train, T)
            if self._n_train < T:
                return False
            self.fit(self._stack)
            if stride > 1:
                keep = range(0, T, stride)
                for j, i in enumerate(keep):
                    self._stack[j] = self._stack[i]
                self._wide, self._n_wide = self._stack, len(keep)
            self._stack = None
            return True
        if self._wide is None or (self._n_seen - 1) % stride:
            return False
        self._wide[self._n_wide] = frame
        self._n_wide += 1
        if self._n_wide < T:
            return False
        wide, self._wide = self._wide, None
        kept = self._absorbed_planes()
        self.fit(wide)
        if kept is not None:
            where, planes = kept
            for name, values in planes.items():
                getattr(self, name)[where] = values
            self._offsets()
            self._refresh()
        return True

    def _absorbed_planes(self) -> tuple[tuple[np.ndarray, ...], dict[str, np.ndarray]] | None:
        """The model's values where it absorbed something since the first fit (a ghost, a
        stopped object): the strided refit's samples are older than that knowledge."""
        if self._absorbed is None or not self._absorbed.any():
            return None
        where = np.nonzero(self._absorbed)
        return where, {n: getattr(self, n)[where].copy() for n in ("mean", "_n_off", "_m_off", "_Dk")}

    @property
    def refining(self) -> bool:
        """Running on the first model while the strided samples are still coming in."""
        return self.state == "running" and self._wide is not None

    def fit(self, stack: np.ndarray) -> None:
        """Train at once from a (T, H, W[, C]) stack; the model is then running."""
        p = self.params
        # a refit replaces every plane of the model: let the old ones go first (resident memory
        # peaks here, beside the training buffer)
        self.mean = self.lower = self.upper = self._lo_off = self._hi_off = self._fg_run = None
        for plane in ("_Dk", "_n_off", "_m_off"):
            self.__dict__.pop(plane, None)
        stats = train_w4(stack, p.reject_sigma, p.flutter_fraction, p.flutter_runs)
        self._Dk = p.k * band_width(stats, p.d_mode, p.d_floor)
        self._flutter = self._flutter_bounds(stats)
        self._Dk_typical = p.k * band_width(stats, "global", p.d_floor).reshape(
            -1, *self._Dk.shape[2:])[0]
        self._shape = stack.shape[1:]
        self.mean = stats.mean  # the statistics are not kept: N and M live on as offsets
        self._n_off = stats.N.astype(np.float32)
        self._n_off -= stats.mean  # N − I_b ≤ 0
        self._m_off = stats.M.astype(np.float32)
        self._m_off -= stats.mean  # M − I_b ≥ 0
        del stats
        self._offsets()
        self._fg_run = np.zeros(self._shape[:2], np.uint16)
        self._absorbed = None
        self._local = []
        self._big_run = 0
        step = p.gain_sample_step
        self._grid = (slice(step // 2, None, step), slice(step // 2, None, step))
        h, w = self._shape[:2]
        at = np.arange(step // 2, h, step)[:, None] * w + np.arange(step // 2, w, step)
        if len(self._shape) == 3:
            c = self._shape[2]
            at = at[..., None] * c + np.arange(c)
        self._grid_at = at.reshape(-1)
        self.gain = 1.0
        self._refresh()
        self.state = "running"

    def _flutter_bounds(self, stats: W4Stats) -> tuple[tuple[slice, slice], np.ndarray,
                                                       np.ndarray] | None:
        """The flutter band's in-band range [N₂ − kD, M₂ + kD] over the smallest box holding
        every fluttering pixel, or None where none flutters. At a fluttering colour pixel, a
        channel without a flutter band keeps its own band there (the appearance must match in
        every channel)."""
        px = _fluttering(stats)
        if not px.any():
            return None
        roi = _box(px)
        return (roi, *_flutter_range(stats, roi, px[roi], self._Dk[roi]))

    def _merge_flutter(self, roi: tuple[slice, slice], where: np.ndarray, stats: W4Stats) -> None:
        """The flutter band at ``where`` (bool, within ``roi``) from ``stats`` of ``roi``
        (a local fit): pixels there that flutter get its range, the others lose theirs (it was
        learned over what stood there); the band's box is then the smallest holding every
        pixel with a band (the per-frame test runs over it)."""
        whole = (slice(0, roi[0].stop - roi[0].start), slice(0, roi[1].stop - roi[1].start))
        px = _fluttering(stats) & where
        lower, upper = _flutter_range(stats, whole, px, self._Dk[roi])
        old = self._flutter
        if old is None and not px.any():
            return
        box = roi if old is None else (
            slice(min(roi[0].start, old[0][0].start), max(roi[0].stop, old[0][0].stop)),
            slice(min(roi[1].start, old[0][1].start), max(roi[1].stop, old[0][1].stop)))
        shape = (box[0].stop - box[0].start, box[1].stop - box[1].start, *lower.shape[2:])
        lo, hi = np.full(shape, 255, np.uint8), np.zeros(shape, np.uint8)

        def at(r: tuple[slice, slice]) -> tuple[slice, slice]:
            return (slice(r[0].start - box[0].start, r[0].stop - box[0].start),
                    slice(r[1].start - box[1].start, r[1].stop - box[1].start))
        if old is not None:
            lo[at(old[0])], hi[at(old[0])] = old[1], old[2]
        mine = at(roi)
        lo[mine][where], hi[mine][where] = lower[where], upper[where]
        has = _any_channel(np.less_equal(lo, hi))
        if not has.any():
            self._flutter = None
            return
        trim = _box(has)
        self._flutter = ((slice(box[0].start + trim[0].start, box[0].start + trim[0].stop),
                          slice(box[1].start + trim[1].start, box[1].start + trim[1].stop)),
                         lo[trim].copy(), hi[trim].copy())

    def _flutter_in_roi(self) -> tuple[tuple[slice, slice], np.ndarray] | None:
        """The flutter band's box and, within it, which pixels have the band (bool)."""
        if self._flutter is None:
            return None
        roi, lower, upper = self._flutter
        return roi, _any_channel(np.less_equal(lower, upper))

    def flutter_mask(self) -> np.ndarray | None:
        """uint8 (H, W) mask, 255 at the pixels with a flutter band (module docstring); None
        where none has one."""
        got = self._flutter_in_roi()
        if got is None or self._shape is None:
            return None
        mask = np.zeros(self._shape[:2], np.uint8)
        mask[got[0]] = np.where(got[1], 255, 0)
        return mask

    @property
    def flutter_pixels(self) -> int:
        """How many pixels have a flutter band."""
        got = self._flutter_in_roi()
        return 0 if got is None else int(np.count_nonzero(got[1]))

    def _offsets(self) -> None:
        # I < L for integer I and real L  ⇔  I < ceil(L): the in-band range is [ceil L, floor U];
        # the ±0.4999 turns cv2's round-to-nearest into ceil / floor
        lo, hi = self._lo_off, self._hi_off
        if lo is None or hi is None or lo.shape != self._n_off.shape:
            lo, hi = np.empty_like(self._n_off), np.empty_like(self._m_off)
            self._lo_off, self._hi_off = lo, hi
        half = np.float32(0.4999)
        np.add(np.subtract(self._n_off, self._Dk, out=lo), half, out=lo)
        np.subtract(np.add(self._m_off, self._Dk, out=hi), half, out=hi)

    def _refresh(self) -> None:
        assert self.mean is not None and self._lo_off is not None and self._hi_off is not None
        self.lower = cv2.add(self.mean, self._lo_off, dtype=cv2.CV_8U)
        self.upper = cv2.add(self.mean, self._hi_off, dtype=cv2.CV_8U)
        ref = self.mean[self._grid].reshape(-1)
        ok = np.flatnonzero(ref > 8.0)
        self._ref_at = self._grid_at[ok]
        self._ref_inv = (1.0 / ref[ok]).astype(np.float32)
        self.version += 1

    def start_retrain(self) -> None:
        """Forget the model and train again from the next frames (state "calibrating")."""
        self.state = "calibrating"
        self.retrain_count += 1
        self._n_train = 0
        self._n_seen = 0
        self._n_wide = 0
        self._stack = None
        self._wide = None
        self._local = []

    # ------------------------------------------------------------------ per frame
    def in_band(self, frame: np.ndarray) -> np.ndarray:
        """uint8 mask, 255 where every channel lies inside its band or, at a fluttering
        pixel, inside its flutter band (background)."""
        return self._in_bands(frame)[1]

    def _in_bands(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The band's own in-band mask and the background (it or the flutter band)."""
        assert self.lower is not None and self.upper is not None, "the model is trained"
        own = in_range_all(frame, self.lower, self.upper)
        if self._flutter is None:
            return own, own
        roi, lower, upper = self._flutter
        bg = own.copy()
        np.bitwise_or(bg[roi], in_range_all(frame[roi], lower, upper), out=bg[roi])
        return own, bg

    def foreground(self, frame: np.ndarray) -> np.ndarray:
        """The band rule: 255 where I < N − kD or I > M + kD in any channel."""
        return cv2.bitwise_not(self.in_band(frame))

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        """Train, or segment and maintain; the foreground mask, or None while (re)training.

        The frame actually compared (after gain compensation) is kept in ``last_input``.
        """
        frame = self._check(frame)
        if self.state != "running":
            self.train_step(frame)
            return None
        raw = frame
        if self.params.gain_compensation:
            frame = self.compensate_gain(frame)
        self.last_input = frame
        own, bg = self._in_bands(frame)
        fg = cv2.bitwise_not(bg)
        if self.maintain(frame, fg, bg, own):
            return None
        if self._wide is not None:
            self.train_step(raw)
        if self._local:
            self._feed_local(frame)
        return fg

    def compensate_gain(self, frame: np.ndarray) -> np.ndarray:
        """The frame with the camera's global gain against the background divided out.

        One gain for all channels (automatic gain control scales them alike): the median of
        I/I_b over a sparse pixel grid where I_b > 8. Left as is near unity.
        """
        n = self._ref_at.size
        if n <= 16:
            self.gain = g = 1.0
        else:
            r = np.take(frame.reshape(-1), self._ref_at) * self._ref_inv
            g = float(np.partition(r, n // 2)[n // 2])
            self.gain = g
        if abs(g - 1.0) < GAIN_TOLERANCE:
            return frame
        lut = np.clip(np.rint(np.arange(256, dtype=np.float32) / g), 0, 255).astype(np.uint8)
        return cv2.LUT(frame, lut)

    @property
    def upkeep_now(self) -> bool:
        """Whether the frame just segmented was an upkeep frame (every ``update_every``)."""
        return self.state == "running" and self._frame_no % self.params.update_every == 0

    def absorb(self, region: np.ndarray) -> None:
        """Make the pixels of ``region`` (uint8 mask) background at once: I_b takes the last
        frame's values there, the band keeps its widths (a ghost's removal)."""
        if self.last_input is None or self.mean is None or not cv2.countNonZero(region):
            return
        where = region > 0
        self._relearn(self.last_input, where)
        if self._fg_run is not None:
            self._fg_run[where] = 0
        self._refresh()

    def _relearn(self, frame: np.ndarray, where: np.ndarray) -> None:
        """Background from ``frame`` at ``where`` (bool (H, W)): I_b takes its values and the
        band restarts there at the image's typical width (N = M = I_b, D the median of D(x)):
        the band learned there belonged to the object that stood there, not to what it
        uncovered (a person's sway widens D where he stood); band upkeep then fits N and M."""
        assert self.mean is not None
        np.copyto(self.mean, frame, where=where if frame.ndim == 2 else where[..., None])
        self._n_off[where] = 0.0
        self._m_off[where] = 0.0
        self._Dk[where] = self._Dk_typical
        self._offsets()
        self._note_absorbed(where)
        self._start_local(frame, where)

    def _start_local(self, frame: np.ndarray, where: np.ndarray) -> None:
        """Train the absorbed pixels ``where`` again from the next frames (module docstring),
        unless ``LOCAL_FITS`` are under way or their box is over ``LOCAL_MAX_SHARE`` of the
        frame (a change that large is a retrain's)."""
        if len(self._local) >= LOCAL_FITS:
            return
        roi = _box(where)
        h, w = roi[0].stop - roi[0].start, roi[1].stop - roi[1].start
        if h * w > LOCAL_MAX_SHARE * where.size:
            return
        stack = np.empty((self.params.train_frames, h, w, *frame.shape[2:]), np.uint8)
        self._local.append(_LocalFit(roi, where[roi].copy(), stack))

    def _feed_local(self, frame: np.ndarray) -> None:
        """Every ``train_stride``-th frame is a sample of each local fit; a full one is fitted."""
        if self._frame_no % self.params.train_stride:
            return
        done = []
        for fit in self._local:
            fit.stack[fit.n] = frame[fit.roi]
            fit.n += 1
            if fit.n == fit.stack.shape[0]:
                done.append(fit)
        for fit in done:
            self._local.remove(fit)
            self._fit_local(fit)

    def _fit_local(self, fit: _LocalFit) -> None:
        """W4 statistics of a local fit's samples replace the model at its pixels: I_b, the
        band, D (per-pixel D only) and the flutter band."""
        p = self.params
        assert self.mean is not None
        stats = train_w4(fit.stack, p.reject_sigma, p.flutter_fraction, p.flutter_runs)
        roi, where = fit.roi, fit.where
        self.mean[roi][where] = stats.mean[where]
        self._n_off[roi][where] = stats.N[where].astype(np.float32) - stats.mean[where]
        self._m_off[roi][where] = stats.M[where].astype(np.float32) - stats.mean[where]
        if p.d_mode == "pixel":
            self._Dk[roi][where] = p.k * band_width(stats, "pixel", p.d_floor)[where]
        self._merge_flutter(roi, where, stats)
        self._offsets()
        self._refresh()

    def _note_absorbed(self, where: np.ndarray) -> None:
        if self._wide is None:
            return
        if self._absorbed is None:
            self._absorbed = np.zeros(where.shape, bool)
        self._absorbed |= where

    def _track_band(self, frame: np.ndarray, bg: np.ndarray) -> None:
        """N and M follow the ``band_quantile`` quantiles of the background pixels (the
        caller then updates the band's offsets)."""
        p = self.params
        q, step = float(p.band_quantile), float(p.band_step)
        h, w = frame.shape[:2]
        c = 1 if frame.ndim == 2 else frame.shape[2]
        # colour planes as one (H, W·C) plane, the mask repeated per channel: no temporaries
        # beyond two float planes, the offsets updated in place
        f = frame.reshape(h, w * c).astype(np.float32)
        assert self.mean is not None
        mean = self.mean.reshape(h, w * c)
        n_off, m_off = self._n_off.reshape(h, w * c), self._m_off.reshape(h, w * c)
        on = bg if c == 1 else cv2.merge([bg] * c).reshape(h, w * c)
        bound = cv2.add(mean, n_off)
        low = cv2.compare(f, bound, cv2.CMP_LT)
        high = cv2.compare(f, cv2.add(mean, m_off, dst=bound), cv2.CMP_GT)
        cv2.bitwise_and(low, on, dst=low)
        cv2.bitwise_and(high, on, dst=high)
        # N: +step·q on background pixels, −step where below; M the mirror image
        cv2.add(n_off, step * q, dst=n_off, mask=on)
        cv2.subtract(n_off, step, dst=n_off, mask=low)  # type: ignore[call-overload]  # cv2 stub: no scalar src2
        cv2.subtract(m_off, step * q, dst=m_off, mask=on)  # type: ignore[call-overload]  # cv2 stub: no scalar src2
        cv2.add(m_off, step, dst=m_off, mask=high)
        cv2.min(n_off, 0.0, dst=n_off)
        cv2.max(m_off, 0.0, dst=m_off)

    def maintain(self, frame: np.ndarray, fg: np.ndarray, bg: np.ndarray | None = None,
                 own: np.ndarray | None = None) -> bool:
        """Slow update, band upkeep, absorption and the retrain trigger; True when a retrain
        started. ``own``: the pixels inside the band itself (default ``bg``); only they update
        I_b, N and M (a flutter appearance must not pull the band to it)."""
        p = self.params
        if bg is None:
            bg = cv2.bitwise_not(fg)
        if own is None:
            own = bg
        self._frame_no += 1
        npix = fg.shape[0] * fg.shape[1]
        self.last_fraction = cv2.countNonZero(fg) / npix
        if self.last_fraction > p.retrain_fraction:
            self._big_run += 1
            if self._big_run >= p.retrain_after_frames:
                self.start_retrain()
                return True
        else:
            self._big_run = 0
        if self._frame_no % p.update_every:
            return False
        # how long each pixel has been foreground, sampled at the upkeep frames
        run = self._fg_run
        assert run is not None and self.mean is not None
        cv2.add(run, p.update_every, dst=run, mask=fg)
        cv2.subtract(run, run, dst=run, mask=bg)
        changed = False
        if p.update_rate > 0:
            a = 1.0 - (1.0 - p.update_rate) ** p.update_every
            cv2.accumulateWeighted(frame, self.mean, a, mask=own)
            changed = True
        if p.band_step > 0:
            self._track_band(frame, own)
            changed = True
        absorb = cv2.compare(run, self.absorb_frames, cv2.CMP_GE)  # type: ignore[call-overload]  # cv2 stub: no scalar src2
        if cv2.countNonZero(absorb):
            self._relearn(frame, absorb > 0)  # its offsets include the band's new N and M
            cv2.subtract(run, run, dst=run, mask=absorb)
            changed = True
        elif p.band_step > 0:
            self._offsets()
        if changed:
            self._refresh()
        return False

    @property
    def background(self) -> np.ndarray:
        """The background image I_b as uint8."""
        if self.mean is None:
            raise BackgroundError("the model is not trained yet")
        return cv2.convertScaleAbs(self.mean)


class OpenCVBackground:
    """OpenCV's MOG2 or KNN subtractor behind the ``BackgroundModel`` interface.

    Their own shadow label (127) counts as background; eq. 2 (edge/shadows.py) then runs on
    their background image, refreshed at each upkeep. They learn from the first frame; the
    first ``train_frames × train_stride`` frames return None, as W4's training does, so the
    three start detecting at the same time.
    """

    def __init__(self, params: BackgroundConfig, fps: float = 15.0,
                 progress: ProgressFn | None = None) -> None:
        if fps <= 0:
            raise BackgroundError(f"fps must be > 0, got {fps}")
        self.params = params
        self.fps = float(fps)
        self.progress = progress
        self.sub: cv2.BackgroundSubtractor
        if params.model == "mog2":
            m = params.mog2
            self.sub = cv2.createBackgroundSubtractorMOG2(m.history, m.var_threshold,
                                                          m.detect_shadows)
        elif params.model == "knn":
            n = params.knn
            self.sub = cv2.createBackgroundSubtractorKNN(n.history, n.dist2_threshold,
                                                         n.detect_shadows)
        else:
            raise BackgroundError(f"background.model {params.model!r} is not an OpenCV model")
        self.state: State = "training"
        self.version = 0
        self.retrain_count = 0
        self.gain = 1.0
        self.last_fraction = 0.0
        self.last_input: np.ndarray | None = None
        self.mean: np.ndarray | None = None
        self._frame_no = 0
        self._warmup = params.train_frames * params.train_stride
        self._shape: tuple[int, ...] | None = None

    @property
    def upkeep_now(self) -> bool:
        return self.state == "running" and self._frame_no % self.params.update_every == 0

    refining = False
    flutter_pixels = 0

    def flutter_mask(self) -> np.ndarray | None:
        """MOG2 and KNN model flutter as modes of their own: no separate mask."""
        return None

    def absorb(self, region: np.ndarray) -> None:
        """The OpenCV models keep their own upkeep; nothing to do."""

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        if frame is None or frame.dtype != np.uint8:
            raise BackgroundError("frames must be uint8 arrays")
        if self._shape is not None and frame.shape != self._shape:
            raise BackgroundError(f"frame shape {frame.shape} differs from the model's "
                                  f"{self._shape}")
        self._shape = frame.shape
        raw = self.sub.apply(frame)
        self._frame_no += 1
        self.last_input = frame
        if self._frame_no <= self._warmup:
            if self.progress is not None:
                self.progress(self._frame_no, self._warmup)
            return None
        if self.state != "running" or self._frame_no % self.params.update_every == 0:
            self.mean = self.sub.getBackgroundImage().astype(np.float32)
            self.version += 1
        self.state = "running"
        fg = cv2.threshold(raw, 200, 255, cv2.THRESH_BINARY)[1]
        self.last_fraction = cv2.countNonZero(fg) / fg.size
        return fg

    def foreground(self, frame: np.ndarray) -> np.ndarray:
        """The mask the model would give, without learning from the frame."""
        return cv2.threshold(self.sub.apply(frame, learningRate=0), 200, 255,
                             cv2.THRESH_BINARY)[1]

    @property
    def background(self) -> np.ndarray:
        if self.mean is None:
            raise BackgroundError("the model is not trained yet")
        return cv2.convertScaleAbs(self.mean)


def background_model(params: BackgroundConfig, fps: float = 15.0,
                     progress: ProgressFn | None = None) -> BackgroundModel | OpenCVBackground:
    """The ``background.model`` the camera asks for."""
    if params.model == "w4":
        return BackgroundModel(params, fps, progress)
    return OpenCVBackground(params, fps, progress)

"""Synthetic ground truth and camera measurements for the tracker's tests and benchmark.

Truth is rows (t, id, x, y). Measurements are batches as ``Tracker.push`` takes them: each
camera samples every truth frame at its own time offset, adds N(0, σ² I) noise, misses each
person with probability ``p_miss``, adds Poisson clutter uniform over the area, and gives
marker scores (1 − noise for ``friendly_ids``, noise otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeasuredBatch:
    camera: str
    seq: int
    t: float
    xy: np.ndarray
    marker: np.ndarray


def _integrate(
    pos: np.ndarray, vel: np.ndarray, steps: int, dt: float, q: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Truth rows (steps·n, 4) t, id, x, y of white-noise-acceleration motion (density q)."""
    n = pos.shape[0]
    rows = np.empty((steps, n, 4))
    ids = np.arange(1, n + 1, dtype=np.float64)
    for k in range(steps):
        rows[k, :, 0] = k * dt
        rows[k, :, 1] = ids
        rows[k, :, 2:] = pos
        vel = vel + rng.normal(0.0, np.sqrt(q * dt), vel.shape)
        pos = pos + vel * dt
    return rows.reshape(-1, 4)


def straight_targets(
    n: int, steps: int, dt: float, size_m: float, rng: np.random.Generator, q: float = 0.001,
) -> np.ndarray:
    """``n`` constant-velocity targets that stay inside a ``size_m`` square: each goes from a
    random start to a random end over the run (plus a little white-noise acceleration q).
    Returns truth rows (steps·n, 4)."""
    duration = steps * dt
    start = rng.uniform(0.5, size_m - 0.5, (n, 2))
    end = rng.uniform(0.5, size_m - 0.5, (n, 2))
    pos = start.copy()
    vel = (end - start) / duration
    return _integrate(pos, vel, steps, dt, q, rng)


def crossing_walkers(
    duration_s: float, rate_hz: float, rng: np.random.Generator, size_m: float = 20.0,
    n_extra: int = 3, speed: tuple[float, float] = (0.8, 1.6),
) -> np.ndarray:
    """Walkers on straight legs between random waypoints, plus two pairs whose paths cross
    mid-run (one head-on, one at right angles). Walkers enter and leave at different times.
    Returns truth rows (t, id, x, y) at ``rate_hz``."""
    times = np.arange(0.0, duration_s, 1.0 / rate_hz)
    c = size_m / 2
    tracks: list[tuple[float, float, np.ndarray]] = []  # (t0, t1, waypoints)

    def straight(a: np.ndarray, b: np.ndarray, t_mid: float, v: float) -> None:
        length = float(np.hypot(*(b - a)))
        t0 = t_mid - 0.5 * length / v
        tracks.append((t0, t0 + length / v, np.stack([a, b])))

    mid = duration_s / 2
    straight(np.array([c - 8, c]), np.array([c + 8, c]), mid, 1.2)
    straight(np.array([c + 8, c + 0.3]), np.array([c - 8, c + 0.3]), mid, 1.3)
    straight(np.array([c - 6, c - 6]), np.array([c + 6, c + 6]), mid * 0.6, 1.1)
    straight(np.array([c + 6, c - 6]), np.array([c - 6, c + 6]), mid * 0.6, 1.4)
    for _ in range(n_extra):
        wps = rng.uniform(1.0, size_m - 1.0, (4, 2))
        v = rng.uniform(*speed)
        length = float(np.sum(np.hypot(*np.diff(wps, axis=0).T)))
        t0 = rng.uniform(0.0, max(duration_s - length / v, 1.0))
        tracks.append((t0, t0 + length / v, wps))
    rows = []
    for i, (t0, t1, wps) in enumerate(tracks, start=1):
        seg = np.hypot(*np.diff(wps, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        tt = times[(times >= t0) & (times <= t1)]
        s = (tt - t0) / (t1 - t0) * cum[-1]
        x = np.interp(s, cum, wps[:, 0])
        y = np.interp(s, cum, wps[:, 1])
        rows.append(np.column_stack([tt, np.full(tt.shape, float(i)), x, y]))
    out = np.concatenate(rows)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def measure(
    truth: np.ndarray,
    rng: np.random.Generator,
    cameras: dict[str, float] | None = None,
    sigma: float = 0.15,
    p_miss: float = 0.05,
    clutter_per_frame: float = 0.0,
    area: tuple[float, float, float, float] = (0.0, 0.0, 20.0, 20.0),
    friendly_ids: tuple[int, ...] = (),
    times: np.ndarray | None = None,
) -> list[MeasuredBatch]:
    """Camera batches from truth rows. ``cameras`` maps name -> capture time offset (s).
    ``times``: the frame times (default: the distinct truth times); frames without truth
    rows give batches with clutter only, as a camera that sees nobody still sends frames."""
    cameras = cameras or {"cam0": 0.0}
    if times is None:
        times = np.unique(truth[:, 0])
    times = np.asarray(times, dtype=np.float64)
    order = np.argsort(truth[:, 0], kind="stable")
    tr = truth[order]
    lo = np.searchsorted(tr[:, 0], times - 1e-9)
    hi = np.searchsorted(tr[:, 0], times + 1e-9)
    parts = [tr[a:b] for a, b in zip(lo, hi, strict=True)]
    friendly = np.asarray(friendly_ids, dtype=np.float64)
    out: list[MeasuredBatch] = []
    for k, rows in enumerate(parts):
        for name, offset in cameras.items():
            seen = np.greater_equal(rng.random(rows.shape[0]), p_miss)
            xy = rows[seen, 2:4] + rng.normal(0.0, sigma, (int(seen.sum()), 2))
            is_friend = np.isin(rows[seen, 1], friendly)
            mk = np.where(is_friend, 1.0 - rng.uniform(0, 0.3, xy.shape[0]),
                          rng.uniform(0, 0.2, xy.shape[0]))
            n_c = rng.poisson(clutter_per_frame)
            if n_c:
                cl = rng.uniform(area[:2], area[2:], (n_c, 2))
                xy = np.concatenate([xy, cl])
                mk = np.concatenate([mk, rng.uniform(0, 0.2, n_c)])
            perm = rng.permutation(xy.shape[0])
            out.append(MeasuredBatch(name, k, float(times[k] + offset), xy[perm], mk[perm]))
    return out

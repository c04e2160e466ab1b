"""Numba kernels over the whole particle bank: one compiled loop per step, no temporaries.

Each kernel takes the bank's component-major storage ``s`` (D, capacity, P), its log weights
``lw`` (capacity, P) and the filter slots to work on, and runs the step of every listed
filter in one call, so the per-cycle cost no longer grows with the number of numpy calls
and the particles are read once per step instead of once per numpy temporary. Random numbers
come from the tracker's numpy Generator (numba draws from it inside the loop), so runs stay
reproducible.
Compiled on first use and cached on disk (``cache=True``); ``warm_up`` compiles them all.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_OPTS = {"cache": True, "nogil": True, "boundscheck": False}


@njit(**_OPTS)
def predict_cv(
    s: np.ndarray,
    slots: np.ndarray,
    dt: np.ndarray,
    q: float,
    scale: np.ndarray,
    rng: np.random.Generator,
) -> None:
    """Constant velocity (bank docstring): per axis kick = sqrt(q dt)·scale_i·n,
    x += (v + kick/2)·dt, v += kick, n ~ N(0, 1) drawn from the numpy Generator ``rng``."""
    p = s.shape[2]
    for j in range(slots.shape[0]):
        d = dt[j]
        if d <= 0.0:
            continue
        f = slots[j]
        dv = math.sqrt(q * d)
        for a in range(2):
            x = s[a, f]
            v = s[a + 2, f]
            for i in range(p):
                kick = dv * scale[i] * rng.standard_normal()
                x[i] += (v[i] + 0.5 * kick) * d
                v[i] += kick


@njit(**_OPTS)
def predict_rw(
    s: np.ndarray,
    slots: np.ndarray,
    dt: np.ndarray,
    q: float,
    scale: np.ndarray,
    rng: np.random.Generator,
) -> None:
    """Random walk (eq. 19, A = I): x += q·sqrt(dt)·scale_i·n, n ~ N(0, 1) from ``rng``."""
    p = s.shape[2]
    for j in range(slots.shape[0]):
        d = dt[j]
        if d <= 0.0:
            continue
        f = slots[j]
        sd = q * math.sqrt(d)
        for a in range(2):
            x = s[a, f]
            for i in range(p):
                x[i] += sd * scale[i] * rng.standard_normal()


@njit(**_OPTS)
def moments(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    vel: np.ndarray,
) -> None:
    """Weighted mean (k, 2), covariance (k, 2, 2) and, for D = 4, mean velocity (k, 2) of
    every listed filter (two passes, float64 sums)."""
    p = s.shape[2]
    four = s.shape[0] == 4
    w = np.empty(p)
    for j in range(slots.shape[0]):
        f = slots[j]
        x = s[0, f]
        y = s[1, f]
        if uniform[f]:
            for i in range(p):
                w[i] = 1.0 / p
        else:
            m = -np.inf
            for i in range(p):
                if lw[f, i] > m:
                    m = lw[f, i]
            tot = 0.0
            for i in range(p):
                e = math.exp(lw[f, i] - m)
                w[i] = e
                tot += e
            for i in range(p):
                w[i] /= tot
        mx = 0.0
        my = 0.0
        for i in range(p):
            mx += w[i] * x[i]
            my += w[i] * y[i]
        sxx = 0.0
        sxy = 0.0
        syy = 0.0
        for i in range(p):
            dx = x[i] - mx
            dy = y[i] - my
            sxx += w[i] * dx * dx
            sxy += w[i] * dx * dy
            syy += w[i] * dy * dy
        mean[j, 0] = mx
        mean[j, 1] = my
        cov[j, 0, 0] = sxx
        cov[j, 0, 1] = sxy
        cov[j, 1, 0] = sxy
        cov[j, 1, 1] = syy
        if four:
            vx = 0.0
            vy = 0.0
            for i in range(p):
                vx += w[i] * s[2, f, i]
                vy += w[i] * s[3, f, i]
            vel[j, 0] = vx
            vel[j, 1] = vy
        else:
            vel[j, 0] = 0.0
            vel[j, 1] = 0.0


@njit(**_OPTS)
def _systematic(s: np.ndarray, f: int, c: np.ndarray, tot: float, u: float,
                idx: np.ndarray, buf: np.ndarray) -> None:
    """Replace filter f's particles by the systematic draw from cumulative weights ``c``
    (total ``tot``): the P points (j + u)/P pick particle i with C_{i−1} <= point < C_i."""
    p = s.shape[2]
    step = tot / p
    i = 0
    for j in range(p):
        point = (j + u) * step
        while i < p - 1 and c[i] <= point:
            i += 1
        idx[j] = i
    for a in range(s.shape[0]):
        x = s[a, f]
        for j in range(p):
            buf[j] = x[idx[j]]
        x[:] = buf


@njit(**_OPTS)
def update(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    z: np.ndarray,
    lag: np.ndarray,
    inv2var: float,
    log_norm: float,
    out: np.ndarray,
    last: np.ndarray,
    u: np.ndarray,
    ess_fraction: float,
    done: np.ndarray,
) -> None:
    """Eq. 20 for measurement h on filter slots[h], in order (a filter listed twice takes
    both, one after the other): lw += −Δm²/2σ² − log(2πσ²), Δm from the particles moved by
    velocity × lag[h] (D = 4); renormalise. ``out[h]`` = log marginal likelihood
    log Σ_i w_i N(z_h; x_i, σ² I). Where ``last[h]`` (the filter's last measurement), the
    filter is then resampled (``resample``, with u[h]) from the weights of this pass;
    ``done[h]`` says whether it was."""
    p = s.shape[2]
    four = s.shape[0] == 4
    c = np.empty(p)
    idx = np.empty(p, dtype=np.int64)
    buf = np.empty(p, dtype=s.dtype)
    flat = -math.log(p)
    for h in range(slots.shape[0]):
        f = slots[h]
        zx = z[h, 0]
        zy = z[h, 1]
        lg = lag[h]
        row = lw[f]
        m = -np.inf
        for i in range(p):
            px = s[0, f, i]
            py = s[1, f, i]
            if four and lg != 0.0:
                px += s[2, f, i] * lg
                py += s[3, f, i] * lg
            dx = px - zx
            dy = py - zy
            v = row[i] - inv2var * (dx * dx + dy * dy) - log_norm
            row[i] = v
            if v > m:
                m = v
        tot = 0.0
        sq = 0.0
        for i in range(p):
            e = math.exp(row[i] - m)
            tot += e
            sq += e * e
            c[i] = tot
        lml = m + math.log(tot)
        out[h] = lml
        done[h] = False
        if last[h] and (ess_fraction >= 1.0 or tot * tot / sq < ess_fraction * p):
            _systematic(s, f, c, tot, u[h], idx, buf)
            row[:] = flat
            uniform[f] = True
            done[h] = True
        else:
            for i in range(p):
                row[i] -= lml
            uniform[f] = False


@njit(**_OPTS)
def resample(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    u: np.ndarray,
    ess_fraction: float,
    done: np.ndarray,
) -> None:
    """Systematic resampling of each listed filter whose effective sample size is below
    ess_fraction × P (≥ 1: every filter). Weights become uniform; ``done[k]`` says whether
    filter k was resampled (filters with uniform weights are left as they are)."""
    p = s.shape[2]
    c = np.empty(p)
    idx = np.empty(p, dtype=np.int64)
    buf = np.empty(p, dtype=s.dtype)
    flat = -math.log(p)
    for k in range(slots.shape[0]):
        f = slots[k]
        done[k] = False
        if uniform[f]:
            continue
        row = lw[f]
        m = -np.inf
        for i in range(p):
            if row[i] > m:
                m = row[i]
        tot = 0.0
        sq = 0.0
        for i in range(p):
            e = math.exp(row[i] - m)
            tot += e
            sq += e * e
            c[i] = tot
        if ess_fraction < 1.0 and tot * tot / sq >= ess_fraction * p:
            continue
        _systematic(s, f, c, tot, u[k], idx, buf)
        row[:] = flat
        uniform[f] = True
        done[k] = True


@njit(**_OPTS)
def gated_cost(
    z: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    var: float,
    gate_sigmas: float,
    floor_m: float,
    cost: np.ndarray,
) -> None:
    """association's gate in one pass: cost[m, k] = |z_m − μ_k| where the Mahalanobis
    distance under S_k = Σ_k + σ_m² I is <= gate_sigmas or the distance <= floor_m, else inf."""
    g2 = gate_sigmas * gate_sigmas
    f2 = floor_m * floor_m
    for k in range(mean.shape[0]):
        a = cov[k, 0, 0] + var
        b = 0.5 * (cov[k, 0, 1] + cov[k, 1, 0])
        c = cov[k, 1, 1] + var
        det = a * c - b * b
        for m in range(z.shape[0]):
            dx = z[m, 0] - mean[k, 0]
            dy = z[m, 1] - mean[k, 1]
            d2 = dx * dx + dy * dy
            if d2 <= f2 or (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) <= g2 * det:
                cost[m, k] = math.sqrt(d2)
            else:
                cost[m, k] = np.inf


@njit(**_OPTS)
def duplicates(
    mean: np.ndarray, vel: np.ndarray, ids: np.ndarray, dist: float, speed: float,
    out: np.ndarray,
) -> None:
    """out[j] = some filter with a smaller id is within ``dist`` of filter j and moves at a
    velocity within ``speed`` of it (deletion.duplicate_of_older)."""
    d2 = dist * dist
    s2 = speed * speed
    n = mean.shape[0]
    for j in range(n):
        out[j] = False
    for i in range(n):
        for j in range(i + 1, n):
            dx = mean[i, 0] - mean[j, 0]
            dy = mean[i, 1] - mean[j, 1]
            if dx * dx + dy * dy >= d2:
                continue
            ux = vel[i, 0] - vel[j, 0]
            uy = vel[i, 1] - vel[j, 1]
            if ux * ux + uy * uy >= s2:
                continue
            if ids[i] < ids[j]:
                out[j] = True
            elif ids[j] < ids[i]:
                out[i] = True


_warm = False


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for float32 and float64 banks, once per
    process, so no compilation lands in a timed or real-time loop."""
    global _warm
    if _warm:
        return
    _warm = True
    two = np.zeros((2, 2))
    gated_cost(two, two, np.zeros((2, 2, 2)), 1.0, 1.0, 1.0, np.zeros((2, 2)))
    duplicates(two, two, np.arange(2, dtype=np.int64), 1.0, 1.0, np.zeros(2, dtype=np.bool_))
    for dtype in (np.float32, np.float64):
        s = np.zeros((4, 2, 3), dtype=dtype)
        lw = np.full((2, 3), -math.log(3), dtype=dtype)
        uni = np.zeros(2, dtype=np.bool_)
        sl = np.arange(2, dtype=np.int64)
        dt = np.ones(2)
        sc = np.ones(3, dtype=dtype)
        nz = np.random.default_rng(0)
        predict_cv(s, sl, dt, 0.1, sc, nz)
        predict_rw(s[:2], sl, dt, 0.1, sc, nz)
        out = np.zeros((2, 2))
        for st in (s, s[:2]):
            moments(st, lw, uni, sl, out, np.zeros((2, 2, 2)), np.zeros((2, 2)))
            update(st, lw, uni, sl, np.zeros((2, 2)), np.zeros(2), 1.0, 0.0, np.zeros(2),
                   np.ones(2, dtype=np.bool_), np.full(2, 0.5), 1.0, np.zeros(2, dtype=np.bool_))
            resample(st, lw, uni, sl, np.full(2, 0.5), 1.0, np.zeros(2, dtype=np.bool_))

"""Numba kernels over the whole particle bank: one compiled loop per step, no temporaries.

Each kernel takes the bank's component-major storage ``s`` (D, capacity, P), its log weights
``lw`` (capacity, P) and the filter slots to work on, and runs the step of every listed
filter in one call, so the per-cycle cost no longer grows with the number of numpy calls
and the particles are read once per step instead of once per numpy temporary. Random numbers
come from the bank's stream (fusion/stream.py, state threaded through the loop in registers),
so a seed gives the same run everywhere.
Compiled on first use and cached on disk (``cache=True``); ``warm_up`` compiles them all.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from darkpath.fusion import stream
from darkpath.fusion.stream import FN, KN, WN

_OPTS: dict[str, Any] = {"cache": True, "nogil": True, "boundscheck": False}
# reassociation lets the sums and maxima vectorise; no "nnan"/"ninf": -inf and inf are used
_FAST: dict[str, Any] = {**_OPTS, "fastmath": {"reassoc", "contract", "nsz", "arcp"}}


@njit(inline="always")
def _moments_of(
    s: np.ndarray, lw: np.ndarray, uniform: np.ndarray, f: int, w: np.ndarray
) -> tuple[float, float, float, float, float, float, float]:
    """Weighted mean, covariance (xx, xy, yy) and mean velocity (0 for D = 2) of filter f's
    particles (float64 sums); ``w`` is scratch of length P."""
    p = s.shape[2]
    if uniform[f]:
        return _uniform_moments(s, f)
    m = -np.inf
    for i in range(p):
        if lw[f, i] > m:
            m = lw[f, i]
    tot = 0.0
    for i in range(p):
        e = math.exp(lw[f, i] - m)
        w[i] = e
        tot += e
    return _weighted_moments(s, f, w, tot)


@njit(inline="always")
def _weighted_moments(
    s: np.ndarray, f: int, w: np.ndarray, tot: float
) -> tuple[float, float, float, float, float, float, float]:
    """Moments of filter f's particles under weights w / tot (unnormalised w, length P).
    _uniform_moments is the same for equal weights without the weight loads (the common case:
    after resampling)."""
    p = s.shape[2]
    four = s.shape[0] == 4
    x = s[0, f]
    y = s[1, f]
    mx = 0.0
    my = 0.0
    vx = 0.0
    vy = 0.0
    for i in range(p):
        mx += w[i] * x[i]
        my += w[i] * y[i]
    if four:
        for i in range(p):
            vx += w[i] * s[2, f, i]
            vy += w[i] * s[3, f, i]
    mx /= tot
    my /= tot
    vx /= tot
    vy /= tot
    sxx = 0.0
    sxy = 0.0
    syy = 0.0
    for i in range(p):
        dx = x[i] - mx
        dy = y[i] - my
        sxx += w[i] * dx * dx
        sxy += w[i] * dx * dy
        syy += w[i] * dy * dy
    return mx, my, sxx / tot, sxy / tot, syy / tot, vx, vy


@njit(inline="always")
def _uniform_moments(s: np.ndarray, f: int) -> tuple[float, float, float, float, float, float, float]:
    """Moments of filter f's particles with equal weights (after resampling)."""
    p = s.shape[2]
    x = s[0, f]
    y = s[1, f]
    mx = 0.0
    my = 0.0
    for i in range(p):
        mx += x[i]
        my += y[i]
    mx /= p
    my /= p
    vx = 0.0
    vy = 0.0
    if s.shape[0] == 4:
        for i in range(p):
            vx += s[2, f, i]
            vy += s[3, f, i]
        vx /= p
        vy /= p
    sxx = 0.0
    sxy = 0.0
    syy = 0.0
    for i in range(p):
        dx = x[i] - mx
        dy = y[i] - my
        sxx += dx * dx
        sxy += dx * dy
        syy += dy * dy
    return mx, my, sxx / p, sxy / p, syy / p, vx, vy


@njit(inline="always")
def _put_moments(
    j: int, mo: tuple[float, float, float, float, float, float, float],
    mean: np.ndarray, cov: np.ndarray, vel: np.ndarray,
) -> None:
    mx, my, sxx, sxy, syy, vx, vy = mo
    mean[j, 0] = mx
    mean[j, 1] = my
    cov[j, 0, 0] = sxx
    cov[j, 0, 1] = sxy
    cov[j, 1, 0] = sxy
    cov[j, 1, 1] = syy
    vel[j, 0] = vx
    vel[j, 1] = vy


@njit(**_FAST)
def predict(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    dt: np.ndarray,
    q: float,
    scale: np.ndarray,
    st: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    vel: np.ndarray,
) -> None:
    """Move every listed filter by its own dt[j] >= 0 (bank docstring), then write its
    moments to its slot's row of mean (capacity, 2), cov (capacity, 2, 2), vel (capacity, 2).

    D = 2, random walk (eq. 19, A = I): x += q·sqrt(dt)·scale_i·n.
    D = 4, constant velocity: per axis kick = sqrt(q dt)·scale_i·n, x += (v + kick/2)·dt,
    v += kick. n ~ N(0, 1) from stream ``st``."""
    p = s.shape[2]
    four = s.shape[0] == 4
    w = np.empty(p)
    s0, s1, s2, s3 = stream.load(st)
    for j in range(slots.shape[0]):
        f = slots[j]
        d = dt[j]
        if d > 0.0:
            if four:
                dv = math.sqrt(q * d)
                for a in range(2):
                    x = s[a, f]
                    v = s[a + 2, f]
                    for i in range(p):
                        n, s0, s1, s2, s3 = stream.normal(s0, s1, s2, s3, KN, WN, FN)
                        kick = dv * scale[i] * n
                        x[i] += (v[i] + 0.5 * kick) * d
                        v[i] += kick
            else:
                sd = q * math.sqrt(d)
                for a in range(2):
                    x = s[a, f]
                    for i in range(p):
                        n, s0, s1, s2, s3 = stream.normal(s0, s1, s2, s3, KN, WN, FN)
                        x[i] += sd * scale[i] * n
        _put_moments(f, _moments_of(s, lw, uniform, f, w), mean, cov, vel)
    stream.store(st, s0, s1, s2, s3)


@njit(**_FAST)
def moments(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    vel: np.ndarray,
    by_slot: bool,
) -> None:
    """Weighted mean, covariance and, for D = 4, mean velocity (else 0) of every listed
    filter, into row j of mean (k, 2), cov (k, 2, 2), vel (k, 2) for slots[j], or with
    ``by_slot`` into the slot's own row of capacity-row arrays."""
    w = np.empty(s.shape[2])
    for j in range(slots.shape[0]):
        f = slots[j]
        _put_moments(f if by_slot else j, _moments_of(s, lw, uniform, f, w), mean, cov, vel)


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
def reweight(s: np.ndarray, lw: np.ndarray, uniform: np.ndarray, slots: np.ndarray,
             log_lik: np.ndarray, u: np.ndarray, flat: float, mean: np.ndarray, cov: np.ndarray,
             vel: np.ndarray) -> None:
    """Weight filter ``slots[j]`` by a log likelihood per particle ``log_lik[j]`` and resample
    it systematically with the uniform ``u[j]``; its weights become uniform (``flat``)."""
    p = s.shape[2]
    idx = np.empty(p, np.int64)
    buf = np.empty(p, s.dtype)
    w = np.empty(p)
    c = np.empty(p)
    for j in range(slots.shape[0]):
        f = slots[j]
        m = -math.inf
        for i in range(p):
            w[i] = lw[f, i] + log_lik[j, i]
            if w[i] > m:
                m = w[i]
        tot = 0.0
        for i in range(p):
            tot += math.exp(w[i] - m)
            c[i] = tot
        _systematic(s, f, c, tot, u[j], idx, buf)
        lw[f, :] = flat
        uniform[f] = True
        _put_moments(f, _uniform_moments(s, f), mean, cov, vel)


@njit(inline="always")
def _uniform_for(
    h: int, u: np.ndarray, s0: int, s1: int, s2: int, s3: int
) -> tuple[float, int, int, int, int]:
    """u[h] when the caller gave uniforms (one per row), else a draw from the stream."""
    if u.shape[0] > h:
        return u[h], s0, s1, s2, s3
    return stream.uniform(s0, s1, s2, s3)


@njit(**_FAST)
def update(
    s: np.ndarray,
    lw: np.ndarray,
    uniform: np.ndarray,
    slots: np.ndarray,
    z: np.ndarray,
    lag: np.ndarray,
    prec: np.ndarray,
    log_norm: np.ndarray,
    out: np.ndarray,
    resample: bool,
    u: np.ndarray,
    st: np.ndarray,
    ess_fraction: float,
    last: np.ndarray,
    done: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    vel: np.ndarray,
) -> None:
    """Eq. 20 for measurement h on filter slots[h], in order (a filter listed twice takes
    both, one after the other): lw += −½ Δmᵀ R_h⁻¹ Δm − log(2π sqrt(det R_h)), Δm from the
    particles moved by velocity × lag[h] (D = 4); renormalise. ``prec[h]`` holds ½ R_h⁻¹ as
    (xx, xy, yy) and ``log_norm[h]`` log(2π sqrt(det R_h)) (R = σ² I: ½σ⁻², 0, ½σ⁻² and
    log(2πσ²)). ``out[h]`` = log marginal likelihood log Σ_i w_i N(z_h; x_i, R_h).
    ``last[h]`` is set where h is its filter's last measurement; there, with ``resample``,
    the filter is resampled (systematically, from the weights of this pass, with u[h] if
    given, else a uniform from ``st``; ``done[h]`` says whether it was), and its moments go
    to the filter's slot row of mean, cov, vel (capacity rows each)."""
    p = s.shape[2]
    k = slots.shape[0]
    four = s.shape[0] == 4
    c = np.empty(p)
    w = np.empty(p)
    idx = np.empty(p, dtype=np.int64)
    buf = np.empty(p, dtype=s.dtype)
    flat = -math.log(p)
    for h in range(k):
        last[h] = True
        for g in range(h + 1, k):
            if slots[g] == slots[h]:
                last[h] = False
                break
    s0, s1, s2, s3 = stream.load(st)
    for h in range(k):
        f = slots[h]
        zx = z[h, 0]
        zy = z[h, 1]
        lg = lag[h]
        row = lw[f]
        flat_row = uniform[f]
        sure = resample and last[h] and ess_fraction >= 1.0  # will resample: lw is reset
        qxx = prec[h, 0]
        qxy = 2.0 * prec[h, 1]
        qyy = prec[h, 2]
        ln = log_norm[h]
        round_ = qxy == 0.0 and qxx == qyy
        m = -np.inf
        for i in range(p):
            px = s[0, f, i]
            py = s[1, f, i]
            if four and lg != 0.0:
                px += s[2, f, i] * lg
                py += s[3, f, i] * lg
            dx = px - zx
            dy = py - zy
            q = qxx * (dx * dx + dy * dy) if round_ else qxx * dx * dx + qxy * dx * dy + qyy * dy * dy
            v = (flat if flat_row else row[i]) - q - ln
            if not sure:
                row[i] = v
            w[i] = v
            if v > m:
                m = v
        tot = 0.0
        sq = 0.0
        for i in range(p):
            e = math.exp(w[i] - m)
            w[i] = e
            tot += e
            sq += e * e
            c[i] = tot
        lml = m + math.log(tot)
        out[h] = lml
        done[h] = False
        if resample and last[h] and (ess_fraction >= 1.0 or tot * tot / sq < ess_fraction * p):
            uh, s0, s1, s2, s3 = _uniform_for(h, u, s0, s1, s2, s3)
            _systematic(s, f, c, tot, uh, idx, buf)
            row[:] = flat
            uniform[f] = True
            done[h] = True
            _put_moments(f, _uniform_moments(s, f), mean, cov, vel)
        else:
            for i in range(p):
                row[i] -= lml
            uniform[f] = False
            if last[h]:
                _put_moments(f, _weighted_moments(s, f, w, tot), mean, cov, vel)
    stream.store(st, s0, s1, s2, s3)


@njit(inline="always")
def _gate_cost(dx: float, dy: float, a: float, b: float, c: float, f2: float, g2: float) -> float:
    """|(dx, dy)| when it lies within the floor (f2 its square) or within gate g (g2 = g²)
    under S = [[a, b], [b, c]] (dᵀ S⁻¹ d <= g², multiplied through by det S), else inf."""
    d2 = dx * dx + dy * dy
    if d2 <= f2 or (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) <= g2 * (a * c - b * b):
        return math.sqrt(d2)
    return np.inf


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
        for m in range(z.shape[0]):
            cost[m, k] = _gate_cost(z[m, 0] - mean[k, 0], z[m, 1] - mean[k, 1], a, b, c, f2, g2)


@njit(**_OPTS)
def gated_cost_each(
    z: np.ndarray,
    zcov: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    gate_sigmas: float,
    floor_m: float,
    cost: np.ndarray,
) -> None:
    """gated_cost with each measurement's own covariance: S_mk = Σ_k + R_m (``zcov`` (M, 2, 2))."""
    g2 = gate_sigmas * gate_sigmas
    f2 = floor_m * floor_m
    for k in range(mean.shape[0]):
        for m in range(z.shape[0]):
            a = cov[k, 0, 0] + zcov[m, 0, 0]
            b = 0.5 * (cov[k, 0, 1] + cov[k, 1, 0] + zcov[m, 0, 1] + zcov[m, 1, 0])
            c = cov[k, 1, 1] + zcov[m, 1, 1]
            cost[m, k] = _gate_cost(z[m, 0] - mean[k, 0], z[m, 1] - mean[k, 1], a, b, c, f2, g2)


@njit(**_OPTS)
def _hungarian(a: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of every row of the finite (n, m) matrix ``a``, n <= m, by
    shortest augmenting paths with potentials (Kuhn–Munkres, O(n² m)). Returns the column
    of each row."""
    n, m = a.shape
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=np.int64)  # p[j]: row (1-based) holding column j, 0 = free
    way = np.zeros(m + 1, dtype=np.int64)
    minv = np.empty(m + 1)
    used = np.empty(m + 1, dtype=np.bool_)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv[:] = np.inf
        used[:] = False
        while True:
            used[j0] = True
            i0 = p[j0]
            delta = np.inf
            j1 = 0
            for j in range(1, m + 1):
                if not used[j]:
                    cur = a[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                    if minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            for j in range(m + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0 != 0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    col = np.empty(n, dtype=np.int64)
    for j in range(1, m + 1):
        if p[j] != 0:
            col[p[j] - 1] = j - 1
    return col


@njit(**_OPTS)
def _solve_block(cost: np.ndarray, rows: np.ndarray, cols: np.ndarray, out: np.ndarray) -> None:
    """optimal_assign on the sub-matrix cost[rows][:, cols] (one connected block)."""
    n, m = rows.shape[0], cols.shape[0]
    if n == 1 and m == 1:
        out[rows[0]] = cols[0]
        return
    top = 0.0
    for i in range(n):
        for j in range(m):
            x = cost[rows[i], cols[j]]
            if x < np.inf and x > top:
                top = x
    big = (top + 1.0) * (min(n, m) + 1)
    flip = n > m
    a = np.empty((m, n) if flip else (n, m))
    for i in range(n):
        for j in range(m):
            x = cost[rows[i], cols[j]]
            x = x if x < np.inf else big
            if flip:
                a[j, i] = x
            else:
                a[i, j] = x
    col = _hungarian(a)
    for i in range(col.shape[0]):
        r, c = (col[i], i) if flip else (i, col[i])
        if cost[rows[r], cols[c]] < np.inf:
            out[rows[r]] = cols[c]


@njit(**_OPTS)
def optimal_assign(cost: np.ndarray, out: np.ndarray) -> None:
    """out[r] = column of row r in the one-to-one assignment of ``cost`` (M, K) (inf =
    forbidden) with the most allowed pairs and, among those, the least total cost; -1 where
    none. The allowed pairs split into connected blocks (rows and columns linked through
    allowed pairs), solved one by one: with gating the blocks are small, so the cost grows
    with the size of the largest crowd, not with M·K. Within a block forbidden pairs cost
    more than any set of allowed ones, so the count of allowed pairs is maximised first."""
    mr, kc = cost.shape
    out[:] = -1
    label = np.full(mr + kc, -1, dtype=np.int64)  # rows 0..M-1, then columns M..M+K-1
    stack = np.empty(mr + kc, dtype=np.int64)
    rows = np.empty(mr, dtype=np.int64)
    cols = np.empty(kc, dtype=np.int64)
    n_blocks = 0
    for r0 in range(mr):
        if label[r0] >= 0:
            continue
        label[r0] = n_blocks
        top = 0
        stack[0] = r0
        nr = 0
        nc = 0
        while top >= 0:
            node = stack[top]
            top -= 1
            if node < mr:
                rows[nr] = node
                nr += 1
                for c in range(kc):
                    if cost[node, c] < np.inf and label[mr + c] < 0:
                        label[mr + c] = n_blocks
                        top += 1
                        stack[top] = mr + c
            else:
                c = node - mr
                cols[nc] = c
                nc += 1
                for r in range(mr):
                    if cost[r, c] < np.inf and label[r] < 0:
                        label[r] = n_blocks
                        top += 1
                        stack[top] = r
        n_blocks += 1
        if nc:
            _solve_block(cost, rows[:nr], cols[:nc], out)


@njit(**_OPTS)
def radius_components(xy: np.ndarray, radius: float, labels: np.ndarray) -> int:
    """Connected components of the graph joining points (M, 2) closer than ``radius``:
    labels[i] = component of point i, numbered in order of each component's first point.
    Returns the number of components (O(M²); a frame's leftovers are few)."""
    m = xy.shape[0]
    r2 = radius * radius
    labels[:] = -1
    stack = np.empty(m, dtype=np.int64)
    n = 0
    for i0 in range(m):
        if labels[i0] >= 0:
            continue
        labels[i0] = n
        top = 0
        stack[0] = i0
        while top >= 0:
            i = stack[top]
            top -= 1
            for j in range(m):
                if labels[j] < 0:
                    dx = xy[i, 0] - xy[j, 0]
                    dy = xy[i, 1] - xy[j, 1]
                    if dx * dx + dy * dy < r2:
                        labels[j] = n
                        top += 1
                        stack[top] = j
        n += 1
    return n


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


_warm: set[str] = set()


def warm_up(dtype: type | np.dtype = np.float32) -> None:
    """Compile (or load from the cache) every kernel for a bank of ``dtype``, once per process
    and dtype, so no compilation lands in a timed or real-time loop. A cold compile takes tens
    of seconds of CPU (the particle kernels per dtype about two thirds of it); cached, ~2 s."""
    name = np.dtype(dtype).name
    if name in _warm:
        return
    if not _warm:
        two = np.zeros((2, 2))
        gated_cost(two, two, np.zeros((2, 2, 2)), 1.0, 1.0, 1.0, np.zeros((2, 2)))
        gated_cost_each(two, np.ones((2, 2, 2)), two, np.zeros((2, 2, 2)), 1.0, 1.0, np.zeros((2, 2)))
        optimal_assign(two, np.zeros(2, dtype=np.int64))
        radius_components(two, 1.0, np.zeros(2, dtype=np.int64))
        duplicates(two, two, np.arange(2, dtype=np.int64), 1.0, 1.0, np.zeros(2, dtype=np.bool_))
    _warm.add(name)
    st = stream.new_stream(0)
    s = np.zeros((4, 2, 3), dtype=dtype)
    lw = np.full((2, 3), -math.log(3), dtype=dtype)
    uni = np.zeros(2, dtype=np.bool_)
    sl = np.arange(2, dtype=np.int64)
    flags = np.zeros(2, dtype=np.bool_)
    m, c, v = np.zeros((2, 2)), np.zeros((2, 2, 2)), np.zeros((2, 2))
    predict(s, lw, uni, sl, np.ones(2), 0.1, np.ones(3, dtype=dtype), st, m, c, v)
    moments(s, lw, uni, sl, m, c, v, True)
    reweight(s, lw, uni, sl, np.zeros((2, 3)), np.full(2, 0.5), -math.log(3), m, c, v)
    update(s, lw, uni, sl, np.zeros((2, 2)), np.zeros(2), np.ones((2, 3)), np.zeros(2), np.zeros(2), True,
           np.zeros(0), st, 1.0, flags, flags.copy(), m, c, v)

"""Line of sight, the generalized visibility map and sentry visibility (PAPER.md §4).

The line-of-sight rule, exact and symmetric: free cell *a* sees free cell *b* when the closed
segment between their centres touches no closed obstacle square (outside the map counts as
obstacle). Touching a corner counts as touching, so nobody sees through a diagonal wall, and
diagonal neighbours do not see each other when either shared orthogonal neighbour is blocked.

The generalized map counts, for every free cell, the other free cells it sees. It is computed
by an exact per-source sweep in 8 octants: in the octant frame (u major distance, v minor,
0 <= v <= u) an obstacle square in column u blocks, for every target beyond column u, exactly
the closed slope interval [(2v-1)/(2u+1), (2v+1)/(2u-1)] (one extra square is checked for the
diagonal target of the same column). The open slope intervals ("gaps") are kept as exact
rationals; per column the visible free targets of each gap are counted from prefix sums and the
obstacle runs in it (found through next-obstacle / next-free tables) split it. The work per
source is O(columns x gaps + obstacle runs), not O(cells seen x line length).

Sentry visibility uses the same sweep from the guard's cell centre (the guard is placed at the
centre of its cell; the map's resolution bounds the error), limited to the field of view
(measured from the guard's true position to each target cell centre) and an optional range.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from darkpath.scorer.grid import MapError, OccupancyGrid

__all__ = [
    "general_visibility",
    "general_visibility_bruteforce",
    "line_of_sight",
    "load_or_build_general_visibility",
    "sentry_proximity",
    "sentry_proximity_many",
    "sentry_proximity_pairs",
    "sentry_visibility",
]

_BIG = 1 << 40

# Octant table: (major axis 0 = columns / 1 = rows, su, sv, counts its v=0 and v=u edges).
# Even octants own their axis ray and their diagonal ray, so every target is counted once.
_OCTANTS = np.array(
    [
        [0, 1, 1, 1],
        [1, 1, 1, 0],
        [1, 1, -1, 1],
        [0, -1, 1, 0],
        [0, -1, -1, 1],
        [1, -1, -1, 0],
        [1, -1, 1, 1],
        [0, 1, -1, 0],
    ],
    dtype=np.int64,
)


# ---------------------------------------------------------------------------------------------
# Exact line of sight between cell centres (the reference rule)
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _floor_div(a: int, b: int) -> int:
    return a // b


@njit(cache=True)
def _ceil_div(a: int, b: int) -> int:
    return -((-a) // b)


@njit(cache=True)
def _los_pair(occ: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> bool:
    """Walk every column strip the segment crosses; in each, test the closed rows it touches.

    Doubled coordinates: centres are odd integers, grid lines even integers, so all tests are
    exact integer arithmetic.
    """
    if occ[r0, c0] or occ[r1, c1]:
        return False
    if c0 > c1:
        r0, c0, r1, c1 = r1, c1, r0, c0
    x0 = 2 * c0 + 1
    y0 = 2 * r0 + 1
    x1 = 2 * c1 + 1
    y1 = 2 * r1 + 1
    if x0 == x1:
        lo = min(r0, r1)
        hi = max(r0, r1)
        for i in range(lo, hi + 1):  # noqa: SIM110 (numba: no generators)
            if occ[i, c0]:
                return False
        return True
    den = x1 - x0
    dy = y1 - y0
    for j in range(c0, c1 + 1):
        xs = max(2 * j, x0)
        xe = min(2 * j + 2, x1)
        ns = y0 * den + (xs - x0) * dy
        ne = y0 * den + (xe - x0) * dy
        nlo = min(ns, ne)
        nhi = max(ns, ne)
        # rows i whose closed square [2i, 2i+2] meets [nlo/den, nhi/den]
        i_lo = _ceil_div(nlo, 2 * den) - 1
        i_hi = _floor_div(nhi, 2 * den)
        if i_lo < 0:
            i_lo = 0
        if i_hi > occ.shape[0] - 1:
            i_hi = occ.shape[0] - 1
        for i in range(i_lo, i_hi + 1):
            if occ[i, j]:
                return False
    return True


@njit(cache=True)
def _los_many(occ: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0], dtype=np.bool_)
    for k in range(a.shape[0]):
        out[k] = _los_pair(occ, a[k, 0], a[k, 1], b[k, 0], b[k, 1])
    return out


def _as_cells(grid: OccupancyGrid, rc: np.ndarray, name: str) -> np.ndarray:
    rc = np.asarray(rc)
    if rc.ndim == 1 and rc.shape == (2,):
        rc = rc[None, :]
    if rc.ndim != 2 or rc.shape[1] != 2:
        raise ValueError(f"{name} must be an (N, 2) array of (row, col) cells, got {rc.shape}")
    if rc.dtype.kind not in "iu":
        raise ValueError(f"{name} must hold integer (row, col) cells, got dtype {rc.dtype}")
    inside = grid.in_bounds(rc)
    if not inside.all():
        bad = rc[~inside][0]
        raise MapError(
            f"{name}: {int((~inside).sum())} cell(s) outside the {grid.shape} map, "
            f"first ({int(bad[0])}, {int(bad[1])})"
        )
    return rc.astype(np.int64)


def line_of_sight(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether cell a[k] sees cell b[k] (PAPER.md §4 rule); (N, 2) int (row, col) -> bool (N,).

    A pair involving an obstacle cell is False (the segment touches that closed square).
    Cells outside the map raise MapError.
    """
    a = _as_cells(grid, a, "a")
    b = _as_cells(grid, b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same shape, got {a.shape} and {b.shape}")
    return _los_many(grid.occupied, a, b)


@njit(cache=True)
def _bruteforce_kernel(occ: np.ndarray) -> np.ndarray:
    rows, cols = occ.shape
    out = np.full((rows, cols), -1, dtype=np.int32)
    free_r = np.empty(rows * cols, dtype=np.int64)
    free_c = np.empty(rows * cols, dtype=np.int64)
    n = 0
    for r in range(rows):
        for c in range(cols):
            if not occ[r, c]:
                free_r[n] = r
                free_c[n] = c
                out[r, c] = 0
                n += 1
    for i in range(n):
        for j in range(i + 1, n):
            if _los_pair(occ, free_r[i], free_c[i], free_r[j], free_c[j]):
                out[free_r[i], free_c[i]] += 1
                out[free_r[j], free_c[j]] += 1
    return out


def general_visibility_bruteforce(grid: OccupancyGrid) -> np.ndarray:
    """Reference generalized map: the line-of-sight rule on every pair (O(F² · L)); small maps."""
    return _bruteforce_kernel(grid.occupied)


# ---------------------------------------------------------------------------------------------
# The octant sweep
# ---------------------------------------------------------------------------------------------


_LineTables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@njit(cache=True)
def _line_tables(occ: np.ndarray) -> _LineTables:
    """Per line (row of ``occ``): free-cell prefix sums, next obstacle / next free both ways."""
    nl, n = occ.shape
    pre = np.zeros((nl, n + 1), dtype=np.int32)
    obs_f = np.empty((nl, n), dtype=np.int32)
    obs_b = np.empty((nl, n), dtype=np.int32)
    free_f = np.empty((nl, n), dtype=np.int32)
    free_b = np.empty((nl, n), dtype=np.int32)
    for li in range(nl):
        for p in range(n):
            pre[li, p + 1] = pre[li, p] + (0 if occ[li, p] else 1)
        no = n
        nf = n
        for p in range(n - 1, -1, -1):
            if occ[li, p]:
                no = p
            else:
                nf = p
            obs_f[li, p] = no
            free_f[li, p] = nf
        no = -1
        nf = -1
        for p in range(n):
            if occ[li, p]:
                no = p
            else:
                nf = p
            obs_b[li, p] = no
            free_b[li, p] = nf
    return pre, obs_f, obs_b, free_f, free_b


@njit(cache=True)
def _cmp(n1: int, d1: int, n2: int, d2: int) -> int:
    x = n1 * d2 - n2 * d1
    if x > 0:
        return 1
    if x < 0:
        return -1
    return 0


@njit(cache=True, inline="always")
def _push_gap(gaps, n, ln, ld, lc, hn, hd, hc):
    """Append the visible gap (low slope ln/ld, closed lc; high hn/hd, closed hc); n + 1."""
    gaps[n, 0] = ln
    gaps[n, 1] = ld
    gaps[n, 2] = lc
    gaps[n, 3] = hn
    gaps[n, 4] = hd
    gaps[n, 5] = hc
    return n + 1


@njit(cache=True)
def _sweep_octant(
    locc, pre, obs_f, obs_b, free_f, free_b,
    major, su, sv, edges, line0, pos0,
    ga, gb, mark, out, gx, gy, hx, hy, cos_half, range2, umax,
):  # fmt: skip
    """One octant from the source (line0, pos0). Returns the visible free-target count; in
    mark mode also sets out[r, c] for visible targets passing the field-of-view / range test."""
    nlines, nlen = locc.shape
    count = 0
    # gap: (lo_num, lo_den, lo_closed, hi_num, hi_den, hi_closed)
    ga[0, 0] = 0
    ga[0, 1] = 1
    ga[0, 2] = 1
    ga[0, 3] = 1
    ga[0, 4] = 1
    ga[0, 5] = 1
    p = pos0 + sv
    if p < 0 or p >= nlen or locc[line0, p]:
        ga[0, 5] = 0  # the square beside the source, at (u=0, v=1), touches the diagonal
    ng = 1
    vmin_t = 0 if edges else 1
    cur = ga
    nxt = gb
    for u in range(1, umax + 1):
        line = line0 + su * u
        if line < 0 or line >= nlines or ng == 0:
            break
        vmax_t = u if edges else u - 1
        nb = 0
        for g in range(ng):
            ln = cur[g, 0]
            ld = cur[g, 1]
            lc = cur[g, 2]
            hn = cur[g, 3]
            hd = cur[g, 4]
            hc = cur[g, 5]
            # --- visible targets in this column: slopes v/u inside the gap
            dmin = _ceil_div(ln * u, ld) if lc else _floor_div(ln * u, ld) + 1
            dmax = _floor_div(hn * u, hd) if hc else _ceil_div(hn * u, hd) - 1
            if dmin < vmin_t:
                dmin = vmin_t
            if dmax > vmax_t:
                dmax = vmax_t
            if dmax == u:
                pd = pos0 + sv * (u - 1)
                if locc[line, pd]:
                    dmax = u - 1  # the diagonal target's corner touches square (u, u-1)
            if dmin <= dmax:
                pa = pos0 + sv * dmin
                pb = pos0 + sv * dmax
                plo = min(pa, pb)
                phi = max(pa, pb)
                if plo < 0:
                    plo = 0
                if phi > nlen - 1:
                    phi = nlen - 1
                if plo <= phi:
                    if not mark:
                        count += pre[line, phi + 1] - pre[line, plo]
                    else:
                        for pp in range(plo, phi + 1):
                            if locc[line, pp]:
                                continue
                            if major == 0:
                                rr = pp
                                cc = line
                            else:
                                rr = line
                                cc = pp
                            dx = cc + 0.5 - gx
                            dy = rr + 0.5 - gy
                            d2 = dx * dx + dy * dy
                            if d2 > range2:
                                continue
                            if dx * hx + dy * hy < np.sqrt(d2) * cos_half - 1e-9:
                                continue
                            out[rr, cc] = True
            # --- obstacle runs in this column split the gap
            vlo = _floor_div(ln * (2 * u - 1) - ld, 2 * ld)
            vhi = _ceil_div(hn * (2 * u + 1) + hd, 2 * hd)
            if vlo < 0:
                vlo = 0
            if vhi > u + 1:
                vhi = u + 1
            cln = ln
            cld = ld
            clc = lc
            alive = True
            v = vlo
            while v <= vhi:
                # first obstacle at or after v (outside the map is obstacle)
                pv = pos0 + sv * v
                if pv < 0 or pv >= nlen:
                    v1 = v
                elif sv > 0:
                    v1 = obs_f[line, pv] - pos0
                else:
                    v1 = pos0 - obs_b[line, pv]
                if v1 > vhi:
                    break
                # its run end (last obstacle); _BIG when it runs off the map
                p1 = pos0 + sv * v1
                if p1 < 0 or p1 >= nlen:
                    v2 = _BIG
                elif sv > 0:
                    f = free_f[line, p1]
                    v2 = _BIG if f == nlen else f - pos0 - 1
                else:
                    f = free_b[line, p1]
                    v2 = _BIG if f == -1 else pos0 - f - 1
                an = 2 * v1 - 1
                ad = 2 * u + 1
                if _cmp(an, ad, hn, hd) > 0:
                    break
                if v2 == _BIG:
                    if _cmp(cln, cld, an, ad) < 0:
                        nb = _push_gap(nxt, nb, cln, cld, clc, an, ad, 0)
                    alive = False
                    break
                bn = 2 * v2 + 1
                bd = 2 * u - 1
                if _cmp(bn, bd, cln, cld) >= 0:
                    if _cmp(cln, cld, an, ad) < 0:
                        nb = _push_gap(nxt, nb, cln, cld, clc, an, ad, 0)
                    if _cmp(bn, bd, hn, hd) >= 0:
                        alive = False
                        break
                    cln = bn
                    cld = bd
                    clc = 0
                v = v2 + 2
            if alive:
                nb = _push_gap(nxt, nb, cln, cld, clc, hn, hd, hc)
        tmp = cur
        cur = nxt
        nxt = tmp
        ng = nb
    return count


@njit(cache=True)
def _general_rows(occ, octs, r_start, r_end, out):
    rows, cols = occ.shape
    occ_t = np.ascontiguousarray(occ.T)
    rt = _line_tables(occ)
    ct = _line_tables(occ_t)
    cap = max(rows, cols) + 8
    ga = np.empty((cap, 6), dtype=np.int64)
    gb = np.empty((cap, 6), dtype=np.int64)
    dummy = np.zeros((1, 1), dtype=np.bool_)
    umax = max(rows, cols)
    for r in range(r_start, r_end):
        for c in range(cols):
            if occ[r, c]:
                out[r, c] = -1
                continue
            total = 0
            for k in range(8):
                major = octs[k, 0]
                if major == 0:
                    total += _sweep_octant(
                        occ_t, ct[0], ct[1], ct[2], ct[3], ct[4],
                        0, octs[k, 1], octs[k, 2], octs[k, 3], c, r,
                        ga, gb, False, dummy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, umax,
                    )  # fmt: skip
                else:
                    total += _sweep_octant(
                        occ, rt[0], rt[1], rt[2], rt[3], rt[4],
                        1, octs[k, 1], octs[k, 2], octs[k, 3], r, c,
                        ga, gb, False, dummy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, umax,
                    )  # fmt: skip
            out[r, c] = total


def general_visibility(grid: OccupancyGrid, progress: Callable[[float], None] | None = None) -> np.ndarray:
    """Generalized visibility map (PAPER.md §4): int32 (rows, cols), for each free cell the
    number of *other* free cells it sees; obstacle cells are -1. Exact and symmetric (equal to
    :func:`general_visibility_bruteforce`). ``progress`` gets fractions in [0, 1]."""
    occ = np.ascontiguousarray(grid.occupied)
    rows, _ = occ.shape
    out = np.empty(occ.shape, dtype=np.int32)
    chunk = max(1, rows // 50) if progress is not None else rows
    for r0 in range(0, rows, chunk):
        _general_rows(occ, _OCTANTS, r0, min(rows, r0 + chunk), out)
        if progress is not None:
            progress(min(rows, r0 + chunk) / rows)
    return out


def load_or_build_general_visibility(
    grid: OccupancyGrid, cache_dir: Path, progress: Callable[[float], None] | None = None
) -> np.ndarray:
    """The generalized map from ``cache_dir/genvis_<digest>.npy``, building and saving it when
    absent or unreadable. Keyed by :meth:`OccupancyGrid.digest`, so a changed map rebuilds."""
    cache_dir = Path(cache_dir)
    path = cache_dir / f"genvis_{grid.digest()}.npy"
    if path.is_file():
        try:
            vis = np.load(path, allow_pickle=False)
        except (OSError, ValueError):
            vis = None
        if vis is not None and vis.shape == grid.shape and vis.dtype == np.int32:
            if progress is not None:
                progress(1.0)
            return vis
    vis = general_visibility(grid, progress)
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, vis)
    tmp.replace(path)
    return vis


# ---------------------------------------------------------------------------------------------
# Sentry visibility
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _sentry_kernel(occ, occ_t, rt, ct, r0, c0, gx, gy, hx, hy, cos_half, range2, umax, out):
    rows, cols = occ.shape
    cap = max(rows, cols) + 8
    ga = np.empty((cap, 6), dtype=np.int64)
    gb = np.empty((cap, 6), dtype=np.int64)
    out[r0, c0] = True
    for k in range(8):
        major = _OCTANTS[k, 0]
        if major == 0:
            _sweep_octant(
                occ_t, ct[0], ct[1], ct[2], ct[3], ct[4],
                0, _OCTANTS[k, 1], _OCTANTS[k, 2], _OCTANTS[k, 3], c0, r0,
                ga, gb, True, out, gx, gy, hx, hy, cos_half, range2, umax,
            )  # fmt: skip
        else:
            _sweep_octant(
                occ, rt[0], rt[1], rt[2], rt[3], rt[4],
                1, _OCTANTS[k, 1], _OCTANTS[k, 2], _OCTANTS[k, 3], r0, c0,
                ga, gb, True, out, gx, gy, hx, hy, cos_half, range2, umax,
            )  # fmt: skip


_SweepTables = tuple[np.ndarray, np.ndarray, _LineTables, _LineTables]
_TABLES: dict[str, _SweepTables] = {}


def _sweep_tables(grid: OccupancyGrid) -> _SweepTables:
    """Line tables of a grid (rows and columns), cached by content for repeated guards."""
    key = grid.digest()
    tables = _TABLES.get(key)
    if tables is None:
        occ = np.ascontiguousarray(grid.occupied)
        occ_t = np.ascontiguousarray(occ.T)
        tables = (occ, occ_t, _line_tables(occ), _line_tables(occ_t))
        if len(_TABLES) >= 4:
            _TABLES.clear()
        _TABLES[key] = tables
    return tables


def _guard_cell(grid: OccupancyGrid, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray(position, dtype=float).reshape(-1)
    if pos.shape != (2,) or not np.all(np.isfinite(pos)):
        raise ValueError(f"guard position must be a finite (x, y) in metres, got {position!r}")
    rc = grid.world_to_cell(pos)
    if not grid.in_bounds(rc):
        x0, x1, y0, y1 = grid.extent
        raise MapError(
            f"guard position ({pos[0]:.3f}, {pos[1]:.3f}) m is outside the map "
            f"(x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f})"
        )
    if grid.occupied[rc[0], rc[1]]:
        raise MapError(
            f"guard position ({pos[0]:.3f}, {pos[1]:.3f}) m lies in an obstacle cell "
            f"({int(rc[0])}, {int(rc[1])})"
        )
    return pos, rc


def _fov_params(grid: OccupancyGrid, heading: float, fov: float, max_range: float | None):
    if not np.isfinite(heading):
        raise ValueError(f"guard heading must be finite, got {heading}")
    if not (fov > 0):
        raise ValueError(f"field of view must be > 0 radians, got {fov}")
    cos_half = -2.0 if fov >= 2 * np.pi else float(np.cos(fov / 2))
    if max_range is None:
        range2 = np.inf
    else:
        if not (max_range > 0):
            raise ValueError(f"max_range must be > 0 metres or None, got {max_range}")
        range2 = (max_range / grid.resolution) ** 2
    return cos_half, range2


def sentry_visibility(
    grid: OccupancyGrid,
    position: np.ndarray,
    heading: float,
    fov: float = np.pi,
    max_range: float | None = None,
) -> np.ndarray:
    """Sentry visibility map (PAPER.md §4): bool (rows, cols), the free cells the guard at
    ``position`` (world metres) facing ``heading`` (radians, from +x towards +y) sees.

    A cell is seen when the line-of-sight rule holds from the guard's cell centre, the
    direction from the guard's position to the cell centre is within ±fov/2 of the heading and
    (when ``max_range`` is given) the cell centre is within ``max_range`` metres. The guard's
    own cell is always seen. A guard in an obstacle or outside the map raises MapError.
    """
    pos, rc = _guard_cell(grid, position)
    cos_half, range2 = _fov_params(grid, heading, fov, max_range)
    gx = (pos[0] - grid.origin[0]) / grid.resolution
    gy = (pos[1] - grid.origin[1]) / grid.resolution
    out = np.zeros(grid.shape, dtype=bool)
    umax = max(grid.shape) if not np.isfinite(range2) else int(np.sqrt(range2)) + 2
    _sentry_kernel(
        *_sweep_tables(grid), int(rc[0]), int(rc[1]), gx, gy,
        float(np.cos(heading)), float(np.sin(heading)), cos_half, range2, umax, out,
    )  # fmt: skip
    return out


@njit(cache=True)
def _sentry_pairs(occ, gcells, gpos, heads, cos_half, range2, cells, out):
    """Pair k: does the guard in cell gcells[k] at gpos[k] (cell units) facing heads[k] see
    cells[k]? cos_half[k] < -1 means all round."""
    for k in range(cells.shape[0]):
        r = cells[k, 0]
        c = cells[k, 1]
        r0 = gcells[k, 0]
        c0 = gcells[k, 1]
        if occ[r, c]:
            out[k] = False
            continue
        if r == r0 and c == c0:
            out[k] = True
            continue
        dx = c + 0.5 - gpos[k, 0]
        dy = r + 0.5 - gpos[k, 1]
        d2 = dx * dx + dy * dy
        if d2 > range2:
            out[k] = False
            continue
        hx = np.cos(heads[k])
        hy = np.sin(heads[k])
        if dx * hx + dy * hy < np.sqrt(d2) * cos_half[k] - 1e-9:
            out[k] = False
            continue
        out[k] = _los_pair(occ, r0, c0, r, c)


def _point_cells(grid: OccupancyGrid, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points_xy must be an (N, 2) array of world (x, y), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points_xy contains NaN or infinite coordinates")
    cells = grid.world_to_cell(pts).reshape(-1, 2)
    inside = grid.in_bounds(cells)
    if not inside.all():
        bad = pts[~inside][0]
        raise MapError(
            f"{int((~inside).sum())} point(s) outside the map, first "
            f"({bad[0]:.3f}, {bad[1]:.3f}) m; map extent {tuple(round(e, 3) for e in grid.extent)}"
        )
    return pts, cells


def sentry_proximity(
    grid: OccupancyGrid,
    position: np.ndarray,
    heading: float,
    points_xy: np.ndarray,
    fov: float = np.pi,
    max_range: float | None = None,
    d_max: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Per point: whether the guard sees it, and its proximity to the guard.

    ``visible[k]`` is the sentry-visibility map (same rule as :func:`sentry_visibility`) read
    at the point's cell; a point in an obstacle cell is not visible. The paper leaves proximity
    undefined; here ``proximity = clip(1 - d / d_max, 0, 1)`` with d the distance in metres from
    the guard to the point, and 0 where the point is not visible. Points outside the map raise
    MapError.
    """
    if not (d_max > 0):
        raise ValueError(f"d_max must be > 0 metres, got {d_max}")
    pos, _ = _guard_cell(grid, position)
    pts = np.asarray(points_xy, dtype=float)
    n = len(pts) if pts.ndim == 2 else -1
    if n < 0:
        raise ValueError(f"points_xy must be an (N, 2) array of world (x, y), got {pts.shape}")
    return sentry_proximity_pairs(
        grid, np.repeat(pos[None, :], n, 0), np.full(n, float(heading)), pts,
        fov, max_range, d_max,
    )  # fmt: skip


def sentry_proximity_pairs(
    grid: OccupancyGrid,
    guard_xy: np.ndarray,
    guard_heading: np.ndarray,
    points_xy: np.ndarray,
    fov: float = np.pi,
    max_range: float | None = None,
    d_max: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Point k against guard k (positions (N, 2) metres, headings (N,) radians, NaN heading =
    unknown facing: seen all round): (visible (N,), proximity (N,)) as in
    :func:`sentry_proximity`. Every guard must stand in a free cell inside the map."""
    if not (d_max > 0):
        raise ValueError(f"d_max must be > 0 metres, got {d_max}")
    pts, cells = _point_cells(grid, points_xy)
    gxy = np.asarray(guard_xy, dtype=float).reshape(-1, 2)
    heads = np.asarray(guard_heading, dtype=float).reshape(-1)
    if len(gxy) != len(pts) or len(heads) != len(pts):
        raise ValueError(f"{len(pts)} points but {len(gxy)} guard positions and {len(heads)} headings")
    if not np.all(np.isfinite(gxy)):
        raise ValueError("guard positions contain NaN or infinite coordinates")
    gcells = grid.world_to_cell(gxy).reshape(-1, 2)
    inside = grid.in_bounds(gcells)
    if not inside.all():
        bad = gxy[~inside][0]
        raise MapError(f"guard position ({bad[0]:.3f}, {bad[1]:.3f}) m is outside the map")
    blocked = grid.occupied[gcells[:, 0], gcells[:, 1]]
    if blocked.any():
        bad = gxy[blocked][0]
        raise MapError(f"guard position ({bad[0]:.3f}, {bad[1]:.3f}) m lies in an obstacle cell")
    cos_half0, range2 = _fov_params(grid, 0.0, fov, max_range)
    cos_half = np.where(np.isfinite(heads), cos_half0, -2.0)
    gpos = np.stack(
        [(gxy[:, 0] - grid.origin[0]) / grid.resolution, (gxy[:, 1] - grid.origin[1]) / grid.resolution],
        axis=1,
    )
    visible = np.empty(len(cells), dtype=bool)
    _sentry_pairs(
        np.ascontiguousarray(grid.occupied), gcells.astype(np.int64), gpos,
        np.nan_to_num(heads), cos_half, range2, cells.astype(np.int64), visible,
    )  # fmt: skip
    d = np.hypot(pts[:, 0] - gxy[:, 0], pts[:, 1] - gxy[:, 1])
    proximity = np.where(visible, np.clip(1.0 - d / d_max, 0.0, 1.0), 0.0)
    return visible, proximity


def sentry_proximity_many(
    grid: OccupancyGrid,
    positions: np.ndarray,
    headings: np.ndarray,
    points_xy: np.ndarray,
    fov: float = np.pi,
    max_range: float | None = None,
    d_max: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Several guards: (visible to any guard (N,), the largest proximity over guards (N,)).
    With no guards, nobody is seen: (all False, all 0)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    headings = np.asarray(headings, dtype=float).reshape(-1)
    if len(positions) != len(headings):
        raise ValueError(f"{len(positions)} guard positions but {len(headings)} headings")
    _, cells = _point_cells(grid, points_xy)
    visible = np.zeros(len(cells), dtype=bool)
    proximity = np.zeros(len(cells), dtype=float)
    for pos, head in zip(positions, headings, strict=True):
        vis, prox = sentry_proximity(grid, pos, float(head), points_xy, fov, max_range, d_max)
        visible |= vis
        np.maximum(proximity, prox, out=proximity)
    return visible, proximity

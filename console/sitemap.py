"""Make a ROS map_server map for a site: from a floor-plan image (scale from two marked points,
grey thresholds -> free / occupied / unknown) or from a YAML of polygons, lines and circles.

Unknown cells are written grey (p = 0.5: unknown to map_server) and darkpath's scorer treats
them as obstacles (scorer/grid.py, load_map: p > free_thresh is an obstacle), since nobody can
be seen walking through the unknown; ``unknown_rule`` says so with the counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from darkpath.scorer.grid import MapError, rasterize_obstacles

FREE, OCCUPIED, UNKNOWN = 0, 1, -1
PGM_VALUE = {FREE: 254, OCCUPIED: 0, UNKNOWN: 128}


@dataclass(frozen=True)
class SiteMap:
    """Trinary cells (row 0 at the bottom, as OccupancyGrid), metres per cell, lower-left corner."""

    cells: np.ndarray
    resolution: float
    origin: tuple[float, float]

    def counts(self) -> dict[str, int]:
        return {name: int(np.count_nonzero(self.cells == v))
                for name, v in (("free", FREE), ("occupied", OCCUPIED), ("unknown", UNKNOWN))}


def metres_per_pixel(p1: tuple[float, float], p2: tuple[float, float], distance_m: float) -> float:
    """The plan's scale from two marked pixels ``distance_m`` apart on the ground."""
    d_px = float(np.hypot(p2[0] - p1[0], p2[1] - p1[1]))
    if d_px < 1.0:
        raise MapError(f"the two marked points {p1} and {p2} must be at least a pixel apart")
    if not distance_m > 0:
        raise MapError(f"the distance between the marked points must be > 0 m, got {distance_m}")
    return distance_m / d_px


def classify(gray: np.ndarray, alpha: np.ndarray | None, occupied_below: int, free_above: int) -> np.ndarray:
    """(H, W) int8, row 0 at the top: darker than ``occupied_below`` occupied, lighter than
    ``free_above`` free, in between (or transparent) unknown."""
    if not 0 <= occupied_below <= free_above <= 255:
        raise MapError(f"thresholds must satisfy 0 <= occupied_below ({occupied_below}) <= "
                       f"free_above ({free_above}) <= 255")
    cells = np.full(gray.shape, UNKNOWN, np.int8)
    cells[gray < occupied_below] = OCCUPIED
    cells[gray > free_above] = FREE
    if alpha is not None:
        cells[alpha < 128] = UNKNOWN
    return cells


def read_plan(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey levels and alpha (or None) of a floor-plan image; MapError naming the file when it
    is missing or not an image."""
    if not path.is_file():
        raise MapError(f"{path}: floor-plan image not found")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise MapError(f"{path}: not an image OpenCV can read (PNG, JPEG, PGM, BMP, TIFF...)")
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    if img.ndim == 2:
        return img, None
    alpha = img[..., 3] if img.shape[2] == 4 else None
    return cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY), alpha


def from_plan(gray: np.ndarray, alpha: np.ndarray | None, p1: tuple[float, float], p2: tuple[float, float],
              distance_m: float, occupied_below: int = 100, free_above: int = 200,
              origin_px: tuple[float, float] | None = None, resolution: float | None = None) -> SiteMap:
    """The plan at its own scale (or resampled to ``resolution`` m per cell); world (0, 0) at
    ``origin_px`` (default: the plan's lower-left corner), x to the right, y up."""
    scale = metres_per_pixel(p1, p2, distance_m)
    h, w = gray.shape
    res = scale if resolution is None else float(resolution)
    if not res > 0:
        raise MapError(f"resolution must be > 0, got {res}")
    cells = classify(gray, alpha, occupied_below, free_above)
    if resolution is not None:
        cols, rows = max(round(w * scale / res), 1), max(round(h * scale / res), 1)
        if rows * cols > 25_000_000:
            raise MapError(f"grid of {rows}x{cols} cells is too large; use a coarser resolution")
        # any obstacle pixel makes its cell an obstacle (thin walls stay closed)
        occ = cv2.resize((cells == OCCUPIED).astype(np.float32), (cols, rows),
                         interpolation=cv2.INTER_AREA) > 0
        unk = cv2.resize((cells == UNKNOWN).astype(np.float32), (cols, rows),
                         interpolation=cv2.INTER_AREA) > 0.5
        cells = np.where(occ, OCCUPIED, np.where(unk, UNKNOWN, FREE)).astype(np.int8)
    u0, v0 = origin_px if origin_px is not None else (0.0, float(h))
    origin = (-u0 * scale, -(h - v0) * scale)
    return SiteMap(np.flipud(cells).copy(), res, (float(origin[0]), float(origin[1])))


def from_shapes(doc: Any, source: Path) -> SiteMap:
    """A map from ``resolution``, ``extent: [x_min, x_max, y_min, y_max]`` and any of
    ``polygons`` ([[x, y], ...] each), ``lines`` ([x1, y1, x2, y2, thickness]), ``circles``
    ([x, y, r]) and ``walls`` (thickness of walls around the extent); everything known."""
    if not isinstance(doc, dict):
        raise MapError(f"{source}: expected a mapping with resolution, extent and polygons")
    unknown = set(doc) - {"resolution", "extent", "polygons", "lines", "circles", "walls"}
    if unknown:
        raise MapError(f"{source}: unknown field(s) {', '.join(sorted(unknown))}")
    for key in ("resolution", "extent"):
        if key not in doc:
            raise MapError(f"{source}: {key}: required field is missing")
    try:
        res = float(doc["resolution"])
        extent = tuple(float(v) for v in doc["extent"])
        if len(extent) != 4:
            raise ValueError
    except (TypeError, ValueError):
        raise MapError(f"{source}: resolution must be a number and extent "
                       "[x_min, x_max, y_min, y_max]") from None
    lines = [list(map(float, ln)) for ln in doc.get("lines") or []]
    walls = doc.get("walls")
    if walls:
        x0, x1, y0, y1 = extent
        t = float(walls)
        lines += [[x0, y0, x1, y0, t], [x1, y0, x1, y1, t], [x1, y1, x0, y1, t], [x0, y1, x0, y0, t]]
    try:
        polygons = [np.asarray(p, float) for p in doc.get("polygons") or []]
        circles = [list(map(float, c)) for c in doc.get("circles") or []]
        grid = rasterize_obstacles(extent, res, polygons, lines, circles)
    except (TypeError, ValueError) as exc:
        raise MapError(f"{source}: {exc}") from None
    return SiteMap(np.where(grid.occupied, OCCUPIED, FREE).astype(np.int8), grid.resolution, grid.origin)


def write_map(m: SiteMap, yaml_path: Path) -> Path:
    """The YAML and a PGM beside it, as map_server reads them (trinary)."""
    yaml_path = Path(yaml_path)
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    pgm = yaml_path.with_suffix(".pgm")
    img = np.full(m.cells.shape, PGM_VALUE[UNKNOWN], np.uint8)
    img[m.cells == FREE] = PGM_VALUE[FREE]
    img[m.cells == OCCUPIED] = PGM_VALUE[OCCUPIED]
    if not cv2.imwrite(str(pgm), np.flipud(img)):
        raise MapError(f"cannot write {pgm}")
    meta = {"image": pgm.name, "resolution": float(m.resolution),
            "origin": [float(m.origin[0]), float(m.origin[1]), 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yaml_path


def unknown_rule(m: SiteMap) -> str:
    c = m.counts()
    total = max(sum(c.values()), 1)
    return (f"{c['unknown']} unknown cells ({100 * c['unknown'] / total:.1f}%) are written grey (unknown to "
            "map_server); darkpath's scorer treats unknown cells as obstacles (nobody can be seen walking "
            "through the unknown): mark every walkable place light in the plan")

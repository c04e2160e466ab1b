"""Occupancy grid in the ROS map_server convention (PGM + YAML), shared by scorer/ and sim/.

Array convention: ``occupied[row, col]`` with row 0 at the *bottom* of the map (lowest y),
so that cell (row, col) has its centre at
``(origin_x + (col + 0.5) * resolution, origin_y + (row + 0.5) * resolution)``.
The PGM on disk has row 0 at the top, as map_server expects; load/save flip it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "MapError",
    "OccupancyGrid",
    "free_components",
    "load_map",
    "load_opentraj_map",
    "rasterize_obstacles",
    "save_map",
    "snap_to_free",
]


class MapError(ValueError):
    """A map file or grid is malformed or a query falls outside it."""


@dataclass(frozen=True)
class OccupancyGrid:
    """A planar occupancy map.

    occupied: bool array (rows, cols), True where an obstacle is.
    resolution: metres per cell.
    origin: world (x, y) of the lower-left corner of cell (0, 0).
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise MapError(f"occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
        if not (self.resolution > 0):
            raise MapError(f"map resolution must be > 0, got {self.resolution}")
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def free(self) -> np.ndarray:
        return ~self.occupied

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres."""
        rows, cols = self.shape
        x0, y0 = self.origin
        return x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world metres -> (..., 2) int (row, col); may fall outside the grid."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """(..., 2) (row, col) -> (..., 2) world metres of the cell centres."""
        rc = np.asarray(rc, dtype=float)
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        rows, cols = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)

    def is_free_world(self, xy: np.ndarray) -> np.ndarray:
        """True where the world point lies in a free cell inside the map."""
        rc = self.world_to_cell(xy).reshape(-1, 2)
        inside = self.in_bounds(rc)
        out = np.zeros(len(rc), dtype=bool)
        out[inside] = self.free[rc[inside, 0], rc[inside, 1]]
        return out.reshape(np.shape(xy)[:-1])

    def digest(self) -> str:
        """Content hash: identical maps share caches (e.g. the generalized visibility map)."""
        h = hashlib.sha256()
        h.update(np.packbits(self.occupied).tobytes())
        h.update(np.asarray([*self.shape, self.resolution, *self.origin], dtype=np.float64).tobytes())
        return h.hexdigest()[:16]


def _parse_yaml(path: Path) -> dict:
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise MapError(f"{path}: map file not found") from exc
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise MapError(f"{path}: expected a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in data:
            raise MapError(f"{path}: missing field '{key}'")
    return data


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a ROS map_server map (YAML naming a PGM/PNG image).

    A pixel is occupied when its occupancy probability p = (255 - v) / 255 (or v / 255 with
    ``negate: 1``) exceeds ``occupied_thresh``; unknown cells (between the thresholds) are
    treated as obstacles, since nobody can be seen walking through the unknown.
    """
    import cv2

    path = Path(yaml_path)
    meta = _parse_yaml(path)
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    img = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise MapError(f"{path}: cannot read map image '{image_path}'")
    p = img.astype(np.float64) / 255.0
    if not int(meta.get("negate", 0)):
        p = 1.0 - p
    free_thresh = float(meta.get("free_thresh", 0.196))
    occupied = p > free_thresh
    origin = meta["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) < 2:
        raise MapError(f"{path}: origin must be [x, y, yaw], got {origin!r}")
    return OccupancyGrid(np.flipud(occupied), float(meta["resolution"]), (origin[0], origin[1]))


def save_map(grid: OccupancyGrid, yaml_path: str | Path) -> Path:
    """Write ``yaml_path`` and a PGM beside it (occupied 0, free 254), as map_server expects."""
    import cv2
    import yaml

    path = Path(yaml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pgm = path.with_suffix(".pgm")
    img = np.where(np.flipud(grid.occupied), 0, 254).astype(np.uint8)
    if not cv2.imwrite(str(pgm), img):
        raise MapError(f"cannot write {pgm}")
    meta = {
        "image": pgm.name,
        "resolution": float(grid.resolution),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return path


# ---------------------------------------------------------------------------------------------
# Grids from geometric obstacles (polygons, thick lines, circles)
# ---------------------------------------------------------------------------------------------


def _segment_distance(px: np.ndarray, py: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance from points (px, py) to the segment seg = (x1, y1, x2, y2)."""
    x1, y1, x2, y2 = (float(v) for v in seg)
    dx, dy = x2 - x1, y2 - y1
    n2 = dx * dx + dy * dy
    if n2 == 0.0:
        return np.hypot(px - x1, py - y1)
    t = np.clip(((px - x1) * dx + (py - y1) * dy) / n2, 0.0, 1.0)
    return np.hypot(px - (x1 + t * dx), py - (y1 + t * dy))


def _inside_polygon(px: np.ndarray, py: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over the points."""
    inside = np.zeros(px.shape, dtype=bool)
    xs, ys = poly[:, 0], poly[:, 1]
    for i in range(len(poly)):
        xa, ya, xb, yb = xs[i - 1], ys[i - 1], xs[i], ys[i]
        if ya == yb:
            continue
        crosses = (ya > py) != (yb > py)
        x_at = xa + (py - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (px < x_at)
    return inside


def rasterize_obstacles(
    extent: tuple[float, float, float, float],
    resolution: float,
    polygons: list[np.ndarray] | tuple = (),
    lines: Sequence[Sequence[float]] | np.ndarray = (),
    circles: Sequence[Sequence[float]] | np.ndarray = (),
) -> OccupancyGrid:
    """An occupancy grid covering ``extent`` = (x_min, x_max, y_min, y_max) metres.

    polygons: (K, 2) world vertex arrays (closed implicitly); lines: (x1, y1, x2, y2, thickness)
    in metres; circles: (x, y, radius). A cell is an obstacle when the disk inscribed in it
    (radius resolution/2 about its centre) meets the obstacle, so a line of any thickness
    leaves an unbroken (8-connected) wall of cells.
    """
    x_min, x_max, y_min, y_max = (float(v) for v in extent)
    if not (resolution > 0):
        raise MapError(f"resolution must be > 0, got {resolution}")
    if not (x_max > x_min and y_max > y_min):
        raise MapError(f"extent must have x_max > x_min and y_max > y_min, got {extent}")
    cols = int(np.ceil((x_max - x_min) / resolution - 1e-9))
    rows = int(np.ceil((y_max - y_min) / resolution - 1e-9))
    if rows * cols > 25_000_000:
        raise MapError(f"grid of {rows}x{cols} cells is too large; use a coarser resolution")
    px = x_min + (np.arange(cols) + 0.5) * resolution
    py = y_min + (np.arange(rows) + 0.5) * resolution
    px, py = np.meshgrid(px, py)  # (rows, cols), row 0 at the bottom
    half = resolution / 2
    occ = np.zeros((rows, cols), dtype=bool)
    for poly in polygons:
        poly = np.asarray(poly, dtype=float)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise MapError(f"a polygon needs (K >= 3, 2) vertices, got shape {poly.shape}")
        occ |= _inside_polygon(px, py, poly)
        for i in range(len(poly)):
            seg = np.concatenate([poly[i - 1], poly[i]])
            occ |= _segment_distance(px, py, seg) <= half
    for line in np.asarray(lines, dtype=float).reshape(-1, 5):
        if line[4] < 0:
            raise MapError(f"line thickness must be >= 0, got {line[4]}")
        occ |= _segment_distance(px, py, line[:4]) <= line[4] / 2 + half
    for x, y, radius in np.asarray(circles, dtype=float).reshape(-1, 3):
        if radius < 0:
            raise MapError(f"circle radius must be >= 0, got {radius}")
        occ |= np.hypot(px - x, py - y) <= radius + half
    return OccupancyGrid(occ, resolution, (x_min, y_min))


def load_opentraj_map(
    xml_path: str | Path,
    resolution: float = 0.1,
    line_thickness: float = 0.2,
    margin: float = 1.0,
    extent: tuple[float, float, float, float] | None = None,
) -> OccupancyGrid:
    """An OpenTraj ``map.xml`` (obstacle Lines, Circles, Points in world metres) as a grid.

    OpenTraj's ``thickness`` attribute is a drawing width without a unit, so lines get
    ``line_thickness`` metres instead; Points become obstacles of one cell. The grid covers
    ``extent`` (x_min, x_max, y_min, y_max) when given (e.g. the trajectories' bounding box),
    else the obstacles' bounding box grown by ``margin`` metres.
    """
    import xml.etree.ElementTree as ET

    path = Path(xml_path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError as exc:
        raise MapError(f"{path}: map file not found") from exc
    except ET.ParseError as exc:
        raise MapError(f"{path}: not valid XML: {exc}") from exc

    def attrs(el: ET.Element, names: tuple[str, ...]) -> list[float]:
        try:
            return [float(el.attrib[n]) for n in names]
        except (KeyError, ValueError) as exc:
            raise MapError(f"{path}: <{tag(el)}> needs numeric {', '.join(names)}") from exc

    def tag(el: ET.Element) -> str:
        return el.tag.rsplit("}", 1)[-1]

    lines, circles = [], []
    for el in root.iter():
        t = tag(el)
        if t == "Line":
            lines.append([*attrs(el, ("x1", "y1", "x2", "y2")), line_thickness])
        elif t == "Circle":
            circles.append(attrs(el, ("x", "y", "radius")))
        elif t == "Point":
            circles.append([*attrs(el, ("x", "y")), 0.0])
    if not lines and not circles:
        raise MapError(f"{path}: no <Line>, <Circle> or <Point> obstacles found")
    if extent is None:
        xs = [v for ln in lines for v in (ln[0], ln[2])] + [c[0] for c in circles]
        ys = [v for ln in lines for v in (ln[1], ln[3])] + [c[1] for c in circles]
        reach = max([line_thickness / 2] + [c[2] for c in circles])
        extent = (
            min(xs) - reach - margin,
            max(xs) + reach + margin,
            min(ys) - reach - margin,
            max(ys) + reach + margin,
        )
    return rasterize_obstacles(extent, resolution, lines=lines, circles=circles)


def snap_to_free(grid: OccupancyGrid, rc: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(N, 2) cells -> the nearest cell (Euclidean, in cells) where ``mask`` is True (default:
    the free cells); cells already there are kept. Raises MapError when the mask is empty or a
    cell is outside the map."""
    from scipy.ndimage import distance_transform_edt

    rc = np.asarray(rc, dtype=np.int64).reshape(-1, 2)
    target = grid.free if mask is None else np.asarray(mask, dtype=bool)
    if not target.any():
        raise MapError("the map has no free cells to snap to")
    inside = grid.in_bounds(rc)
    if not inside.all():
        bad = rc[~inside][0]
        raise MapError(f"cell ({int(bad[0])}, {int(bad[1])}) is outside the {grid.shape} map")
    _, idx = distance_transform_edt(~target, return_indices=True)
    return np.stack([idx[0][rc[:, 0], rc[:, 1]], idx[1][rc[:, 0], rc[:, 1]]], axis=1)


def free_components(grid: OccupancyGrid) -> np.ndarray:
    """int32 (rows, cols) label of each free cell's reachable region (0 for obstacles).

    Movement is 8-neighbour without cutting a blocked corner, which connects exactly the
    4-connected free regions."""
    from scipy.ndimage import label

    labels, _ = label(grid.free)
    return labels.astype(np.int32)

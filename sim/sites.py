"""Built-in sites: the paper's arena and a seeded office-floor generator.

A Site is the static world: boxes (obstacles, walls, scenery), the occupancy grid rasterised
from them, the cameras, and painted floor markers with known ground positions (used for
calibration by marking points, as a user would).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np

from darkpath.scorer.grid import OccupancyGrid
from darkpath.sim.camera import Camera, look_at
from darkpath.sim.geometry import Box, boxes_to_grid, ray_boxes

__all__ = [
    "GUARD_HSV_LOWER",
    "GUARD_HSV_UPPER",
    "Site",
    "arena",
    "camera_coverage",
    "clearance",
    "office",
    "site_by_name",
]

# The guard's vest: saturated orange, OpenCV HSV (H 0-179). Nothing else in the scene is
# both this hue and this saturated (box, skin and clothing palettes are chosen to stay out).
GUARD_HSV_LOWER = (5, 180, 90)
GUARD_HSV_UPPER = (24, 255, 255)

ARENA_SIZE = (10.0, 8.0)
WALL_RGB = (178, 186, 190)  # BGR, painted wall
BOX_PALETTE = [  # BGR, low saturation or non-orange hues
    (92, 96, 98), (120, 84, 52), (70, 110, 80), (150, 150, 146), (60, 60, 64),
    (140, 120, 100), (100, 130, 120), (112, 112, 150),
]


@dataclass
class Site:
    name: str
    extent: tuple[float, float, float, float]
    boxes: list[Box]
    grid: OccupancyGrid
    cameras: list[Camera]
    markers: np.ndarray  # (M, 2) painted floor-marker centres, world metres
    ceiling: float = 4.0
    sides: dict[str, tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=dict)
    rooms: list[tuple[float, float, float, float]] = field(default_factory=list)

    def clearance(self) -> np.ndarray:
        return clearance(self.grid)


def clearance(grid: OccupancyGrid) -> np.ndarray:
    """Distance in metres from each cell centre to the nearest obstacle cell or map edge."""
    free = np.pad(grid.free.astype(np.uint8), 1)
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    return d.astype(float) * grid.resolution - grid.resolution / 2


def _walls_around(extent: tuple[float, float, float, float], height: float, t: float = 0.2
                  ) -> list[Box]:
    x0, x1, y0, y1 = extent
    w, h = x1 - x0, y1 - y0
    col = WALL_RGB
    return [
        Box(((x0 + x1) / 2, y0 - t / 2), (w + 2 * t, t), height, color=col, kind="scenery"),
        Box(((x0 + x1) / 2, y1 + t / 2), (w + 2 * t, t), height, color=col, kind="scenery"),
        Box((x0 - t / 2, (y0 + y1) / 2), (t, h), height, color=col, kind="scenery"),
        Box((x1 + t / 2, (y0 + y1) / 2), (t, h), height, color=col, kind="scenery"),
    ]


def arena(resolution: float = 0.05) -> Site:
    """The paper's arena: 10 m x 8 m, seven boxes a person can hide behind, two overhead
    cameras with overlapping views, cam1 wide-angle with strong barrel distortion."""
    ext = (0.0, ARENA_SIZE[0], 0.0, ARENA_SIZE[1])
    spec = [  # centre, size, height, yaw
        ((2.6, 2.0), (1.6, 0.8), 1.2, 0.0),
        ((2.7, 5.9), (0.8, 1.4), 1.5, 0.0),
        ((5.0, 4.0), (1.2, 1.2), 1.3, 0.3),
        ((7.2, 1.9), (1.0, 0.7), 1.1, 0.0),
        ((7.2, 6.0), (1.8, 0.7), 1.4, -0.2),
        ((8.3, 3.0), (0.7, 1.2), 1.5, 0.0),
        ((1.2, 4.0), (0.6, 1.0), 1.0, 0.0),
    ]
    boxes = [
        Box(c, s, h, yaw=y, color=BOX_PALETTE[i % len(BOX_PALETTE)])
        for i, (c, s, h, y) in enumerate(spec)
    ]
    boxes += _walls_around(ext, 4.0)
    grid = boxes_to_grid(boxes, ext, resolution)
    cams = [
        look_at("cam0", (0.25, 3.06, 3.96), (2.41, 3.49, 0.0), f=298.0,
                dist=(-0.06, 0.015, 0.0, 0.0, 0.0)),
        look_at("cam1", (9.75, 6.32, 4.06), (5.65, 4.32, 0.0), f=255.0,
                dist=(-0.30, 0.09, 0.0005, -0.0004, -0.008)),
    ]
    markers = np.array([
        [0.8, 0.8], [4.4, 0.7], [9.2, 0.8], [0.7, 7.2], [4.6, 7.3], [9.2, 7.2],
        [4.0, 2.6], [6.4, 5.2], [3.8, 4.6], [6.0, 2.9], [1.2, 2.6], [8.6, 5.7],
    ])
    sides = {
        "left": ((0.45, 1.0), (0.45, 7.0)), "right": ((9.55, 1.0), (9.55, 7.0)),
        "bottom": ((1.0, 0.45), (9.0, 0.45)), "top": ((1.0, 7.55), (9.0, 7.55)),
    }
    return Site("arena", ext, boxes, grid, cams, markers, 4.0, sides, [ext])


def camera_coverage(site: Site, step: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Which free floor points (sampled every ``step`` m) each camera sees unoccluded.

    Returns points (P, 2) and seen (n_cameras, P) bool. A point is seen when it projects
    inside the image (5 px margin) and the ray from the camera reaches it before any box."""
    x0, x1, y0, y1 = site.extent
    xs = np.arange(x0 + step / 2, x1, step)
    ys = np.arange(y0 + step / 2, y1, step)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    pts = pts[site.grid.is_free_world(pts)]
    seen = np.zeros((len(site.cameras), len(pts)), bool)
    for i, cam in enumerate(site.cameras):
        seen[i] = camera_sees(cam, pts, site.boxes)
    return pts, seen


def camera_sees(cam: Camera, xy: np.ndarray, boxes: list[Box], margin: float = 5.0
                ) -> np.ndarray:
    """(N,) bool: ground points ``xy`` in the camera's image and not hidden by a box."""
    p3 = np.concatenate([xy, np.zeros((len(xy), 1))], 1)
    uv, valid = cam.project(p3)
    valid &= cam.in_image(uv, margin)
    d = p3 - cam.position
    dist = np.linalg.norm(d, axis=1)
    t, _, _ = ray_boxes(cam.position, d / dist[:, None], boxes)
    return valid & (t >= dist - 1e-3)


# ----------------------------------------------------------------------------- office


MIN_ROOM_W = 3.6  # metres along the corridor


def office(seed: int = 0, resolution: float = 0.1, size: tuple[float, float] = (40.0, 25.0),
           max_cameras: int = 8) -> Site:
    """A seeded office floor: a corridor along x, rooms above and below it with doors,
    furniture (desks, cabinets, partitions), and 4-8 cameras placed greedily for coverage."""
    rng = np.random.default_rng(seed)
    W, H = size
    ext = (0.0, W, 0.0, H)
    wall_h, wt = 3.0, 0.15
    wall = (196, 200, 202)
    boxes: list[Box] = []
    yc0 = float(rng.uniform(0.42, 0.5) * H)
    yc1 = yc0 + float(rng.uniform(2.2, 2.8))
    rooms: list[tuple[float, float, float, float]] = [(0.0, W, yc0, yc1)]
    for lo, hi, door_y in ((0.0, yc0, yc0), (yc1, H, yc1)):
        n = int(rng.integers(2, 4))
        cuts = np.sort(rng.uniform(0.2, 0.8, n - 1)) * W if n > 1 else np.array([])
        cuts = np.round(cuts, 1)
        # a room needs MIN_ROOM_W for its 1.2 m door 1.2 m from one wall and 1.2 m from the
        # other (a narrower one broke the door's draw: seed 41); such a cut is left out
        xs = [0.0]
        for cx in cuts.tolist():
            if cx - xs[-1] >= MIN_ROOM_W and W - cx >= MIN_ROOM_W:
                xs.append(cx)
        cuts = np.array(xs[1:])
        xs.append(W)
        for a, b in itertools.pairwise(xs):
            rooms.append((a, b, lo, hi))
            dx = float(rng.uniform(a + 1.2, b - 2.4))
            # corridor wall with a 1.2 m door
            boxes.append(Box(((a + dx) / 2, door_y), (dx - a, wt), wall_h, color=wall,
                             kind="wall"))
            boxes.append(Box(((dx + 1.2 + b) / 2, door_y), (b - dx - 1.2, wt), wall_h,
                             color=wall, kind="wall"))
        for cx in cuts:
            boxes.append(Box((float(cx), (lo + hi) / 2), (wt, hi - lo), wall_h, color=wall,
                             kind="wall"))
    boxes += _walls_around(ext, wall_h)
    furniture = _furnish(rng, rooms[1:], boxes, resolution, ext)
    boxes += furniture
    grid = boxes_to_grid(boxes, ext, resolution)
    site = Site(f"office{seed}", ext, boxes, grid, [], np.zeros((0, 2)), wall_h, {}, rooms)
    site.cameras = _place_cameras(site, rng, max_cameras)
    site.markers = _office_markers(site, rng)
    return site


def _furnish(rng: np.random.Generator, rooms: list, walls: list[Box], res: float,
             ext: tuple) -> list[Box]:
    kinds = [  # size, height, colour
        ((1.4, 0.7), 0.75, (120, 130, 140)),
        ((0.5, 1.2), 1.5, (92, 96, 98)),
        ((1.6, 0.08), 1.4, (110, 90, 70)),
        ((1.2, 1.2), 0.75, (140, 140, 136)),
    ]
    placed: list[Box] = []
    for x0, x1, y0, y1 in rooms:
        area = (x1 - x0) * (y1 - y0)
        for _ in range(int(area / 14)):
            size, h, col = kinds[int(rng.integers(len(kinds)))]
            yaw = float(rng.choice([0.0, np.pi / 2]))
            for _attempt in range(20):
                c = (float(rng.uniform(x0 + 1.3, x1 - 1.3)), float(rng.uniform(y0 + 1.3, y1 - 1.3)))
                b = Box(c, size, h, yaw=yaw, color=col)
                if all(_gap(b, o) > 1.0 for o in placed):
                    placed.append(b)
                    break
    # drop furniture until every free cell is reachable (one connected floor)
    while placed:
        grid = boxes_to_grid(walls + placed, ext, res)
        free = (clearance(grid) > 0.3).astype(np.uint8)
        n, lab = cv2.connectedComponents(free, connectivity=8)
        sizes = np.bincount(lab[free > 0])
        if n <= 2 or sizes[1:].max() > 0.995 * sizes[1:].sum():
            break
        placed.pop(int(rng.integers(len(placed))))
    return placed


def _gap(a: Box, b: Box) -> float:
    ra = np.hypot(*a.size) / 2
    rb = np.hypot(*b.size) / 2
    return float(np.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1]) - ra - rb)


def _place_cameras(site: Site, rng: np.random.Generator, max_cameras: int) -> list[Camera]:
    """Greedy set cover of the free floor from candidate ceiling-corner poses."""
    h = site.ceiling - 0.1
    cands: list[Camera] = []
    for k, (x0, x1, y0, y1) in enumerate(site.rooms):
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        m = 0.25
        spots = [(x0 + m, y0 + m), (x1 - m, y0 + m), (x0 + m, y1 - m), (x1 - m, y1 - m),
                 (cx, y0 + m), (cx, y1 - m), (x0 + m, cy), (x1 - m, cy)]
        for j, (sx, sy) in enumerate(spots):
            # aim a little past the room centre, away from the mount
            tx = cx + 0.15 * (cx - sx)
            ty = cy + 0.15 * (cy - sy)
            cands.append(look_at(f"c{k}_{j}", (sx, sy, h), (tx, ty, 0.0), f=240.0,
                                 dist=(-0.30, 0.09, 0.0, 0.0, -0.008)))
    pts, _ = camera_coverage(Site("tmp", site.extent, site.boxes, site.grid, [], site.markers),
                             step=0.5)
    seen = np.stack([camera_sees(c, pts, site.boxes) for c in cands])
    covered = np.zeros(len(pts), bool)
    chosen: list[int] = []
    while len(chosen) < max_cameras:
        gain = (seen & ~covered).sum(1)
        best = int(np.argmax(gain))
        if gain[best] == 0 or (len(chosen) >= 4 and covered.mean() > 0.985):
            break
        chosen.append(best)
        covered |= seen[best]
    cams = []
    for i, idx in enumerate(chosen):
        c = cands[idx]
        cams.append(Camera(f"cam{i}", c.K, c.dist, c.R, c.position, c.image_size))
    return cams


def _office_markers(site: Site, rng: np.random.Generator) -> np.ndarray:
    """Floor markers: for each camera, up to 6 well-spread points it sees (>= 0.4 m from any
    obstacle)."""
    clear = site.clearance()
    pts, _ = camera_coverage(site, step=0.5)
    rc = site.grid.world_to_cell(pts)
    pts = pts[clear[rc[:, 0], rc[:, 1]] > 0.4]
    out: list[np.ndarray] = []
    for cam in site.cameras:
        vis = pts[camera_sees(cam, pts, site.boxes, margin=20.0)]
        if len(vis) == 0:
            continue
        chosen = [vis[int(rng.integers(len(vis)))]]
        for _ in range(5):  # farthest-point sampling
            d = np.min(np.linalg.norm(vis[:, None] - np.array(chosen)[None], axis=2), axis=1)
            chosen.append(vis[int(np.argmax(d))])
        out.extend(chosen)
    return np.unique(np.round(np.array(out), 2), axis=0) if out else np.zeros((0, 2))


def site_by_name(name: str, seed: int = 0) -> Site:
    if name == "arena":
        return arena()
    if name == "office":
        return office(seed)
    raise ValueError(f"unknown site {name!r}: expected 'arena' or 'office'")

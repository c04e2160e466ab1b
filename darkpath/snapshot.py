"""The paper's figure 3: each camera's latest frame with its blobs boxed and labelled by role,
beside the ground map with every track (particle cloud, mean, 2-sigma ellipse, id, role,
covert score), each guard's sentry field of view and the obstacles.

A pure drawing function: arrays in, a PNG out; no Zenoh (``darkpath snapshot`` gathers the
pieces from a running site).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from darkpath.scorer.grid import MapError, OccupancyGrid, snap_to_free

__all__ = [
    "ROLE_COLOURS",
    "CameraView",
    "SnapshotError",
    "TrackView",
    "guard_fov",
    "label_blobs",
    "render_snapshot",
]

ROLE_COLOURS: dict[str, tuple[float, float, float]] = {
    "guard": (0.10, 0.35, 0.95),
    "intruder": (0.90, 0.10, 0.10),
    "robot": (0.10, 0.70, 0.20),
    "unknown": (1.00, 0.60, 0.00),
}
OBSTACLE_GREY = 0.18
FOV_ALPHA = 0.28
MAX_PARTICLES_DRAWN = 200
STILL_SPEED = 0.05  # m/s: below it a guard's heading is unknown and its FOV is not drawn
SNAP_MAX_M = 1.0  # a guard estimated inside an obstacle is moved at most this far to free space


class SnapshotError(ValueError):
    """Inputs to the snapshot that do not fit together (shapes, lengths)."""


@dataclass
class CameraView:
    """One camera's latest frame and its blobs (pixels of that frame, metres on the ground)."""

    image_bgr: np.ndarray
    bbox: np.ndarray  # (B, 4) x0, y0, x1, y1
    ground_xy: np.ndarray  # (B, 2)
    labels: list[str] | None = None  # role per blob; None: nearest track's role (label_blobs)
    t: float | None = None

    def __post_init__(self) -> None:
        img = np.asarray(self.image_bgr)
        if img.ndim not in (2, 3) or img.size == 0 or (img.ndim == 3 and img.shape[2] not in (1, 3)):
            raise SnapshotError(f"camera image must be (H, W) or (H, W, 3), got shape {img.shape}")
        self.image_bgr = img
        self.bbox = np.asarray(self.bbox, dtype=float).reshape(-1, 4)
        self.ground_xy = np.asarray(self.ground_xy, dtype=float).reshape(-1, 2)
        if len(self.bbox) != len(self.ground_xy):
            raise SnapshotError(
                f"camera view has {len(self.bbox)} boxes but {len(self.ground_xy)} ground points"
            )
        if self.labels is not None and len(self.labels) != len(self.bbox):
            raise SnapshotError(f"camera view has {len(self.bbox)} boxes but {len(self.labels)} labels")


@dataclass
class TrackView:
    """The tracks to draw: one row per track, particles by id (any subset of the ids)."""

    ids: np.ndarray  # (K,)
    mean: np.ndarray  # (K, 2)
    cov: np.ndarray  # (K, 2, 2)
    velocity: np.ndarray  # (K, 2)
    roles: list[str]
    scores: list[float | None]
    particles: dict[int, np.ndarray] = field(default_factory=dict)  # id -> (P, 2)

    def __post_init__(self) -> None:
        self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        k = len(self.ids)
        for name, tail in (("mean", (2,)), ("cov", (2, 2)), ("velocity", (2,))):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (k, *tail):
                raise SnapshotError(f"track {name} must have shape {(k, *tail)}, got {arr.shape}")
            setattr(self, name, arr)
        if len(self.roles) != k or len(self.scores) != k:
            raise SnapshotError(
                f"{k} tracks but {len(self.roles)} roles and {len(self.scores)} scores"
            )
        self.roles = [r if r in ROLE_COLOURS else "unknown" for r in self.roles]

    @classmethod
    def empty(cls) -> TrackView:
        return cls(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros((0, 2)),
                   [], [])

    def __len__(self) -> int:
        return len(self.ids)


def label_blobs(
    ground_xy: np.ndarray, track_mean: np.ndarray, roles: list[str], max_d: float = 1.0
) -> list[str]:
    """Each blob's role: the role of the track whose mean is nearest the blob's ground point,
    when within ``max_d`` metres; otherwise (or for a non-finite point) 'unknown'."""
    g = np.asarray(ground_xy, dtype=float).reshape(-1, 2)
    m = np.asarray(track_mean, dtype=float).reshape(-1, 2)
    if len(roles) != len(m):
        raise SnapshotError(f"{len(m)} track means but {len(roles)} roles")
    if not len(m) or not len(g):
        return ["unknown"] * len(g)
    d = np.linalg.norm(g[:, None, :] - m[None, :, :], axis=2)
    d = np.where(np.isfinite(d), d, np.inf)
    nearest = np.argmin(d, axis=1)
    near = d[np.arange(len(g)), nearest] <= max_d
    return [roles[j] if ok else "unknown" for j, ok in zip(nearest.tolist(), near.tolist(), strict=True)]


def guard_fov(
    grid: OccupancyGrid,
    position: np.ndarray,
    velocity: np.ndarray,
    fov_deg: float = 180.0,
    max_range: float | None = None,
) -> np.ndarray | None:
    """The guard's sentry visibility (PAPER.md §4) with its heading taken from its velocity,
    or None when it cannot be known: the guard is still (< STILL_SPEED) or off the map. A
    position in an obstacle cell is snapped to the nearest free cell within SNAP_MAX_M."""
    from darkpath.scorer.visibility import sentry_visibility

    pos = np.asarray(position, dtype=float).reshape(2)
    vel = np.asarray(velocity, dtype=float).reshape(2)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        return None
    if float(np.hypot(*vel)) < STILL_SPEED:
        return None
    rc = grid.world_to_cell(pos)
    if not bool(grid.in_bounds(rc)):
        return None
    if grid.occupied[rc[0], rc[1]]:
        try:
            snapped = snap_to_free(grid, rc[None])[0]
        except MapError:
            return None
        if np.hypot(*(snapped - rc)) * grid.resolution > SNAP_MAX_M:
            return None
        pos = grid.cell_to_world(snapped)
    heading = math.atan2(vel[1], vel[0])
    return sentry_visibility(grid, pos, heading, math.radians(fov_deg), max_range)


def _map_image(grid: OccupancyGrid, fovs: list[tuple[np.ndarray, str]]) -> np.ndarray:
    """RGB (rows, cols, 3) of the map, row 0 at the bottom: free white, obstacles dark, each
    field of view tinted with its guard's colour."""
    img = np.ones((*grid.shape, 3), dtype=np.float32)
    for seen, role in fovs:
        tint = np.asarray(ROLE_COLOURS[role], dtype=np.float32)
        img[seen] = (1 - FOV_ALPHA) * img[seen] + FOV_ALPHA * tint
    img[grid.occupied] = OBSTACLE_GREY
    return img


def _ellipse_axes(cov: np.ndarray, k: float = 2.0) -> tuple[float, float, float] | None:
    """(width, height, angle_deg) of the k-sigma ellipse of a 2x2 covariance, or None."""
    if not np.all(np.isfinite(cov)):
        return None
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    if vals[0] < 0 and vals[0] < -1e-9 * max(1.0, abs(vals[1])):
        return None
    vals = np.clip(vals, 0.0, None)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    return 2 * k * math.sqrt(vals[1]), 2 * k * math.sqrt(vals[0]), angle


def _fit_image(img: np.ndarray, max_px: tuple[int, int]) -> np.ndarray:
    """RGB or gray image shrunk (area averaging) to fit max_px = (width, height) pixels."""
    import cv2

    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    h, w = img.shape[:2]
    scale = min(1.0, max_px[0] / w, max_px[1] / h)
    if scale < 1.0:
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    return img[..., ::-1] if img.ndim == 3 else img


def _draw_camera(ax, name: str, view: CameraView, labels: list[str],
                 max_px: tuple[int, int]) -> None:
    from matplotlib.patches import Rectangle

    h, w = view.image_bgr.shape[:2]
    shown = _fit_image(view.image_bgr, max_px)
    extent = (-0.5, w - 0.5, h - 0.5, -0.5)  # boxes stay in the frame's own pixels
    if shown.ndim == 3:
        ax.imshow(shown, extent=extent, interpolation="nearest")
    else:
        ax.imshow(shown, cmap="gray", vmin=0, vmax=255, extent=extent, interpolation="nearest")
    for (x0, y0, x1, y1), role in zip(view.bbox, labels, strict=True):
        if not np.all(np.isfinite([x0, y0, x1, y1])):
            continue
        colour = ROLE_COLOURS[role]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor=colour, linewidth=2))
        ax.text(x0, y0 - 3, role, color="white", fontsize=7, va="bottom",
                bbox={"facecolor": colour, "edgecolor": "none", "pad": 1.0})
    when = f"  t={view.t:.2f}s" if view.t is not None else ""
    ax.set_title(f"{name}: {len(view.bbox)} blobs{when}", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_map(ax, grid: OccupancyGrid, tracks: TrackView, fov_deg: float,
              max_range: float | None) -> None:
    from matplotlib.patches import Ellipse

    fovs = []
    for i, role in enumerate(tracks.roles):
        if role == "guard":
            seen = guard_fov(grid, tracks.mean[i], tracks.velocity[i], fov_deg, max_range)
            if seen is not None:
                fovs.append((seen, role))
    x0, x1, y0, y1 = grid.extent
    ax.imshow(_map_image(grid, fovs), origin="lower", extent=(x0, x1, y0, y1),
              interpolation="nearest")
    for i, tid in enumerate(tracks.ids.tolist()):
        colour = ROLE_COLOURS[tracks.roles[i]]
        cloud = tracks.particles.get(tid)
        if cloud is not None:
            cloud = np.asarray(cloud, dtype=float).reshape(-1, 2)
            step = max(1, math.ceil(len(cloud) / MAX_PARTICLES_DRAWN))
            cloud = cloud[::step]
            ax.scatter(cloud[:, 0], cloud[:, 1], s=1.5, color=colour, alpha=0.45, linewidths=0)
        mx, my = tracks.mean[i]
        if not (np.isfinite(mx) and np.isfinite(my)):
            continue
        axes = _ellipse_axes(tracks.cov[i])
        if axes is not None:
            w, h, ang = axes
            ax.add_patch(Ellipse((mx, my), w, h, angle=ang, fill=False, edgecolor=colour, linewidth=1.5))
        ax.plot([mx], [my], marker="o", markersize=5, color=colour, markeredgecolor="black",
                markeredgewidth=0.5)
        vx, vy = tracks.velocity[i]
        if np.isfinite(vx) and np.isfinite(vy) and math.hypot(vx, vy) >= STILL_SPEED:
            ax.annotate("", xy=(mx + vx, my + vy), xytext=(mx, my),
                        arrowprops={"arrowstyle": "->", "color": colour, "linewidth": 1.2})
        score = tracks.scores[i]
        text = f"{tid} {tracks.roles[i]}" + (f" {score:.2f}" if score is not None else "")
        ax.text(mx + 0.15, my + 0.15, text, fontsize=7, color="black",
                bbox={"facecolor": "white", "edgecolor": colour, "alpha": 0.8, "pad": 1.0})
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"ground map: {len(tracks)} tracks, {len(fovs)} guard FOV", fontsize=9)


def render_snapshot(
    out_png: Path,
    frames: dict[str, CameraView],
    grid: OccupancyGrid,
    tracks: TrackView,
    fov_deg: float = 180.0,
    max_range: float | None = None,
    title: str = "",
    figsize: tuple[float, float] = (13.0, 6.5),
    dpi: int = 100,
) -> Path:
    """Draw figure 3 to ``out_png`` (exactly figsize x dpi pixels): the cameras in a left
    column (two columns beyond three cameras), the ground map on the right. Blobs without
    labels take the role of the nearest track within 1 m (label_blobs)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    if not (0 < fov_deg <= 360):
        raise SnapshotError(f"fov_deg must be in (0, 360], got {fov_deg}")
    out_png = Path(out_png)
    fig = Figure(figsize=figsize, dpi=dpi)
    n = len(frames)
    if n:
        cam_cols = 1 if n <= 3 else 2
        cam_rows = math.ceil(n / cam_cols)
        gs = fig.add_gridspec(cam_rows, cam_cols + 1,
                              width_ratios=[1.0] * cam_cols + [1.6 * cam_cols],
                              left=0.02, right=0.98, top=0.9, bottom=0.11, wspace=0.08, hspace=0.15)
        for k, (name, view) in enumerate(frames.items()):
            ax = fig.add_subplot(gs[k // cam_cols, k % cam_cols])
            labels = view.labels
            if labels is None:
                labels = label_blobs(view.ground_xy, tracks.mean, tracks.roles)
            labels = [r if r in ROLE_COLOURS else "unknown" for r in labels]
            bbox = ax.get_position()
            max_px = (int(bbox.width * figsize[0] * dpi) + 1, int(bbox.height * figsize[1] * dpi) + 1)
            _draw_camera(ax, name, view, labels, max_px)
        map_ax = fig.add_subplot(gs[:, cam_cols])
    else:
        map_ax = fig.add_axes((0.08, 0.11, 0.84, 0.79))
    _draw_map(map_ax, grid, tracks, fov_deg, max_range)
    handles = [Patch(facecolor=c, label=r) for r, c in ROLE_COLOURS.items()]
    tr, tg, tb = (1 - FOV_ALPHA + FOV_ALPHA * c for c in ROLE_COLOURS["guard"])
    fov_tint = (tr, tg, tb)
    handles.append(Patch(facecolor=fov_tint, label=f"guard FOV ({fov_deg:g}°)"))
    handles.append(Patch(facecolor=(OBSTACLE_GREY,) * 3, label="obstacle"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=dpi, format="png", pil_kwargs={"compress_level": 1})
    return out_png

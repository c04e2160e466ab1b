"""Diagnostics of a replay a user can look at: an overlay video and every detection as CSV.

``ReplayDiagnostics`` is handed each processed frame (``on_frame``) and each scored tracker
cycle (``on_cycle``) by ``darkpath replay``. The overlay shows every camera, tiled: the frame,
the foreground mask (red), the pixels the background model learned as fluttering (cyan,
edge/background.py), the ignored polygons (yellow outline, darkened), the blobs (boxes
coloured by their flags), their foot points (circles) and the confirmed tracks' ids at their
ground points projected into the camera. The CSV has one row per detection:
t, camera, u, v, x, y, area_px, area_m2, flags (edge/pipeline.py's FLAG_NAMES, "|"-joined).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from darkpath.edge.calibration import distort_points, image_to_ground
from darkpath.edge.pipeline import FLAG_NAMES, BlobArrays, EdgePipeline
from darkpath.fusion.tracker import TrackTable
from darkpath.schemas.tracks import TRACK_CONFIRMED

TILE_W = 480
FLAG_COLOURS = {0: (0, 220, 0), 1: (160, 160, 160), 2: (255, 255, 0), 4: (255, 0, 255),
                8: (0, 160, 255)}  # BGR: plain, hidden, joined, split, stacked


def flag_text(flags: int) -> str:
    return "|".join(name for bit, name in FLAG_NAMES.items() if flags & bit)


def _colour(flags: int) -> tuple[int, int, int]:
    for bit in (8, 4, 2, 1):
        if flags & bit:
            return FLAG_COLOURS[bit]
    return FLAG_COLOURS[0]


def ground_to_pixels(pipe: EdgePipeline, xy: np.ndarray) -> np.ndarray:
    """Ground points (N, 2) → raw pixels (N, 2) of ``pipe``'s camera; NaN where unseen."""
    H = pipe.params.homography
    if H is None or xy.shape[0] == 0:
        return np.full((xy.shape[0], 2), np.nan)
    Hi = np.linalg.inv(H)
    w = xy @ Hi[2, :2] + Hi[2, 2]
    px = image_to_ground(Hi, xy)
    if pipe.params.intrinsics is not None:
        px = distort_points(px, pipe.params.intrinsics)
    # a ground point seen by the camera has the sign of w that its own pixels have
    return np.where((w * pipe.horizon_sign > 0)[:, None], px, np.nan)


def draw_tile(name: str, t: float, img: np.ndarray, pipe: EdgePipeline, blobs: BlobArrays,
              tracks: TrackTable | None) -> np.ndarray:
    """One camera's diagnostic picture, BGR at the frame's own size."""
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    fg = pipe.foreground
    if fg is not None and fg.shape == out.shape[:2]:
        red = out.copy()
        red[fg > 0] = (0, 0, 255)
        cv2.addWeighted(red, 0.45, out, 0.55, 0, dst=out)
    flutter = pipe.model.flutter_mask()
    if flutter is not None and flutter.shape == out.shape[:2]:
        out[flutter > 0] = (out[flutter > 0] // 2 + np.array([128, 128, 0], np.uint8))
    for poly in pipe.params.ignore:
        pts = np.round(np.asarray(poly)).astype(np.int32)
        shade = out.copy()
        cv2.fillPoly(shade, [pts], (0, 0, 0))
        cv2.addWeighted(shade, 0.5, out, 0.5, 0, dst=out)
        cv2.polylines(out, [pts], True, (0, 255, 255), 1)
    flags = pipe.last_flags if len(pipe.last_flags) == len(blobs) else np.zeros(len(blobs), int)
    for (x0, y0, x1, y1), (u, v), f in zip(blobs.bbox, blobs.foot_px, flags, strict=True):
        c = _colour(int(f))
        cv2.rectangle(out, (int(x0), int(y0)), (int(x1) - 1, int(y1) - 1), c, 1)
        if np.isfinite(u) and np.isfinite(v):
            cv2.circle(out, (round(u), round(v)), 3, c, -1)
    if tracks is not None and len(tracks.ids):
        conf = tracks.status == TRACK_CONFIRMED
        px = ground_to_pixels(pipe, tracks.mean[conf])
        hgt, wid = out.shape[:2]
        for tid, (u, v) in zip(tracks.ids[conf], px, strict=True):
            if np.isfinite(u) and 0 <= u < wid and 0 <= v < hgt:
                cv2.drawMarker(out, (round(u), round(v)), (255, 255, 255), cv2.MARKER_CROSS, 9)
                cv2.putText(out, str(int(tid)), (round(u) + 4, round(v) - 4),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    label = f"{name}  t={t:.2f}s  {pipe.state}  {len(blobs)} blobs"
    cv2.putText(out, label, (6, out.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                (255, 255, 255), 1)
    return out


class ReplayDiagnostics:
    """Writes the overlay video and/or the blobs CSV while a replay runs."""

    def __init__(self, cameras: list[str], fps: float, overlay: Path | None = None,
                 blobs_csv: Path | None = None) -> None:
        self.cameras = cameras
        self.fps = fps
        self.overlay = overlay
        self._writer: cv2.VideoWriter | None = None
        self._tiles: dict[str, np.ndarray] = {}
        self._tracks: TrackTable | None = None
        self._csv_fh: TextIO | None = None
        self._csv = None
        if blobs_csv is not None:
            blobs_csv.parent.mkdir(parents=True, exist_ok=True)
            self._csv_fh = blobs_csv.open("w", newline="")
            self._csv = csv.writer(self._csv_fh)
            self._csv.writerow(["t", "camera", "u", "v", "x", "y", "area_px", "area_m2",
                                "flags"])
        self.rows = 0
        self.video_frames = 0

    def on_cycle(self, now: float, table: TrackTable) -> None:
        self._tracks = table

    def on_frame(self, t: float, name: str, img: np.ndarray, pipe: EdgePipeline,
                 blobs: BlobArrays) -> None:
        if self._csv is not None:
            flags = (pipe.last_flags if len(pipe.last_flags) == len(blobs)
                     else np.zeros(len(blobs), int))
            for i in range(len(blobs)):
                u, v = blobs.foot_px[i]
                x, y = blobs.ground_xy[i]
                self._csv.writerow([f"{t:.3f}", name, f"{u:.1f}", f"{v:.1f}", f"{x:.3f}",
                                    f"{y:.3f}", int(blobs.area_px[i]), f"{blobs.area_m2[i]:.4f}",
                                    flag_text(int(flags[i]))])
                self.rows += 1
        if self.overlay is None:
            return
        tile = draw_tile(name, t, img, pipe, blobs, self._tracks)
        scale = TILE_W / tile.shape[1]
        self._tiles[name] = cv2.resize(tile, (TILE_W, round(tile.shape[0] * scale)),
                                       interpolation=cv2.INTER_AREA)
        if name == self.cameras[0]:
            self._write()

    def _write(self) -> None:
        assert self.overlay is not None
        h = max(t.shape[0] for t in self._tiles.values())
        cols = min(len(self.cameras), 3)
        rows = math.ceil(len(self.cameras) / cols)
        sheet = np.zeros((rows * h, cols * TILE_W, 3), np.uint8)
        for k, name in enumerate(self.cameras):
            tile = self._tiles.get(name)
            if tile is not None:
                r, c = divmod(k, cols)
                sheet[r * h:r * h + tile.shape[0], c * TILE_W:(c + 1) * TILE_W] = tile
        if self._writer is None:
            self.overlay.parent.mkdir(parents=True, exist_ok=True)
            self._writer = cv2.VideoWriter(str(self.overlay), cv2.VideoWriter.fourcc(*"mp4v"),
                                           self.fps, (sheet.shape[1], sheet.shape[0]))
            if not self._writer.isOpened():
                raise OSError(f"{self.overlay}: cannot write an mp4 video here")
        self._writer.write(sheet)
        self.video_frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
        if self._csv_fh is not None:
            self._csv_fh.close()

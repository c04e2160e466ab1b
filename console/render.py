"""Images the page shows: the occupancy map, the generalized-visibility heat map and a
camera's latest frame with its blobs and foreground mask (numpy/OpenCV in, encoded bytes out)."""

from __future__ import annotations

import cv2
import numpy as np

from darkpath.schemas.models import EdgeFrame
from darkpath.scorer.grid import OccupancyGrid


def map_png(grid: OccupancyGrid) -> bytes:
    """Occupied dark, free light; row 0 at the top (north up), as the page draws it."""
    img = np.where(np.flipud(grid.occupied), 40, 235).astype(np.uint8)
    return _png(img)


def visibility_png(visibility: np.ndarray, max_value: int) -> bytes:
    """The generalized visibility (visible-cell counts, -1 obstacle) as a heat map: dark where
    few cells see a place (the dark paths of the paper), bright where many do; obstacles clear."""
    vis = np.flipud(np.asarray(visibility))
    norm = np.clip(vis / max(int(max_value), 1), 0, 1)
    color = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    alpha = np.where(vis < 0, 0, 170).astype(np.uint8)
    return _png(np.dstack([color, alpha]))


def frame_jpeg(frame: EdgeFrame, labels: list[str] | None = None) -> bytes:
    """The camera's JPEG with the foreground mask tinted and each blob's box drawn."""
    img = cv2.imdecode(np.frombuffer(frame.jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"camera {frame.camera}: the edge sent a frame that is not a JPEG")
    if frame.mask_png:
        mask = cv2.imdecode(np.frombuffer(frame.mask_png, np.uint8), cv2.IMREAD_GRAYSCALE)
        if mask is not None:
            if mask.shape != img.shape[:2]:
                mask = cv2.resize(mask, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_NEAREST)
            fg = mask > 0
            img[fg] = (0.6 * img[fg] + 0.4 * np.array([0, 200, 255])).astype(np.uint8)
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(frame.bbox, dtype=int).tolist()):
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 255, 0), 2)
        if labels and i < len(labels):
            cv2.putText(img, labels[i], (x0, max(y0 - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 0), 1)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    if not ok:
        raise ValueError(f"camera {frame.camera}: cannot encode the frame")
    return buf.tobytes()


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise ValueError("cannot encode a PNG")
    return buf.tobytes()

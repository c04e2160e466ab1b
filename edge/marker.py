"""Friendly-marker score: the fraction of a blob's pixels whose colour is the guards' marker.

Colours are OpenCV HSV (H 0–179, S and V 0–255). The range is set per camera, since the
paper found the cameras' colour responses differ. A range whose lower H exceeds its upper H
wraps around red: H ≥ lower_H or H ≤ upper_H. Only the pixels inside each blob's box are
converted to HSV, and only those in the blob's own mask are counted.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from darkpath.schemas.config import MarkerConfig


class MarkerError(ValueError):
    """A frame the marker score cannot use."""


def hsv_in_range(hsv: np.ndarray, lower: Sequence[int], upper: Sequence[int]) -> np.ndarray:
    """uint8 0/255 mask of HSV pixels in [lower, upper], with hue wrap-around."""
    lo = np.array(lower, np.uint8)
    hi = np.array(upper, np.uint8)
    if lo[0] <= hi[0]:
        return cv2.inRange(hsv, lo, hi)
    a = cv2.inRange(hsv, lo, np.array([179, hi[1], hi[2]], np.uint8))
    b = cv2.inRange(hsv, np.array([0, lo[1], lo[2]], np.uint8), hi)
    return cv2.bitwise_or(a, b)


def marker_evidence(fraction: np.ndarray, min_score: float) -> np.ndarray:
    """The per-blob friendly-marker score on the wire: a blob carries the marker when at least
    ``min_score`` of its pixels are in range (a vest is about a third of a silhouette, stray
    pixels of other clothing a few per cent). The score ramps from 0 at min_score / 2 to 1 at
    min_score, so the tracker's evidence (fusion/friendly.py) counts observations of the
    marker rather than averaging raw fractions, which would leave a guard near 0.3."""
    f = np.asarray(fraction, dtype=np.float32)
    if min_score <= 0:
        return (f > 0).astype(np.float32)
    return np.clip(2.0 * f / np.float32(min_score) - 1.0, 0.0, 1.0).astype(np.float32)


def marker_scores(frame_bgr: np.ndarray, bbox: np.ndarray, masks: Sequence[np.ndarray],
                  params: MarkerConfig) -> np.ndarray:
    """(B,) float32: for each blob, marker pixels / blob pixels (0 for an empty mask)."""
    if frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        raise MarkerError(f"marker scores need a BGR frame, got shape {frame_bgr.shape}")
    out = np.zeros(len(masks), np.float32)
    for i, (box, m) in enumerate(zip(bbox, masks, strict=True)):
        x0, y0, x1, y1 = (int(v) for v in box)
        n = cv2.countNonZero(m)
        if n == 0:
            continue
        hsv = cv2.cvtColor(frame_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        hit = hsv_in_range(hsv, params.hsv_lower, params.hsv_upper)
        out[i] = cv2.countNonZero(cv2.bitwise_and(hit, m)) / n
    return out

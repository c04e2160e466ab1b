"""Ghosts: foreground left where the background model holds an object that has gone.

A person who stood while the background trained, or a parked object that left, is in I_b; once
gone, the empty floor differs from I_b and the band rule reports the person's shape where he
no longer is. A real object's outline is an edge *in the frame* (object against floor); a
ghost's outline is an edge of the *background image* only (the frame there is the even floor).
So a blob is a ghost when the frame's gradient along its outline is less than ``ratio`` × the
background's gradient there, and the background has a clear edge there at all. Where a blob
touches the image border its outline there is the border's, not an edge of either image: that
part is left out, and the rest of the outline decides (someone entering the view is cut at the
border but has the frame's edges everywhere else; a person who stood at the far side of the
view, cut by the top row, leaves a ghost there all the same). A blob whose outline is
mostly border (``MIN_OWN_OUTLINE``) is not judged. The pipeline absorbs a ghost only when it
was one at the previous upkeep too, in the same place (``same_place``).
"""

from __future__ import annotations

import cv2
import numpy as np

MIN_EDGE = 8.0  # mean gradient (grey levels per pixel) of a clear outline in the background
MIN_OWN_OUTLINE = 0.5  # the share of a blob's outline that must lie inside the image
_K3 = np.ones((3, 3), np.uint8)


def _gradient(img: np.ndarray) -> np.ndarray:
    g = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    return cv2.magnitude(gx, gy) * np.float32(0.25)


def ghost_blobs(frame: np.ndarray, background: np.ndarray, bbox: np.ndarray,
                masks: list[np.ndarray], ratio: float) -> np.ndarray:
    """(B,) bool: blobs whose outline is an edge of the background, not of the frame.

    ``frame`` and ``background`` are the images as segmented (uint8, same shape); ``bbox`` and
    ``masks`` the blobs (edge/blobs.py). The outline is the blob's one-pixel inner border.
    """
    B = len(masks)
    out = np.zeros(B, bool)
    if ratio <= 0:
        return out
    Hh, Ww = frame.shape[:2]
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(bbox, np.int64)):
        m = masks[i]
        if m.shape[0] < 3 or m.shape[1] < 3:
            continue
        # one pixel of context around the box for the Sobel kernel
        ax0, ay0, ax1, ay1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, Ww), min(y1 + 1, Hh)
        gf = _gradient(frame[ay0:ay1, ax0:ax1])[y0 - ay0:y0 - ay0 + m.shape[0],
                                                 x0 - ax0:x0 - ax0 + m.shape[1]]
        gb = _gradient(background[ay0:ay1, ax0:ax1])[y0 - ay0:y0 - ay0 + m.shape[0],
                                                      x0 - ax0:x0 - ax0 + m.shape[1]]
        border = cv2.subtract(m, cv2.erode(m, _K3, borderValue=0)) > 0
        n_all = int(np.count_nonzero(border))
        if x0 <= 0:
            border[:, 0] = False
        if y0 <= 0:
            border[0, :] = False
        if x1 >= Ww:
            border[:, -1] = False
        if y1 >= Hh:
            border[-1, :] = False
        if not border.any() or np.count_nonzero(border) < MIN_OWN_OUTLINE * n_all:
            continue
        eb = float(gb[border].mean())
        out[i] = eb >= MIN_EDGE and float(gf[border].mean()) < ratio * eb
    return out


def same_place(bbox: np.ndarray, before: np.ndarray, min_iou: float = 0.5) -> np.ndarray:
    """(B,) bool: boxes that overlap one of the ``before`` boxes by at least ``min_iou``."""
    a = np.asarray(bbox, np.float64).reshape(-1, 4)
    b = np.asarray(before, np.float64).reshape(-1, 4)
    if a.shape[0] == 0 or b.shape[0] == 0:
        return np.zeros(a.shape[0], bool)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]),
                 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]),
                 0, None)
    inter = ix * iy
    area = lambda r: (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return (inter / np.maximum(union, 1e-9) >= min_iou).any(axis=1)

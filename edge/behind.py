"""A person beside and behind another in one blob: cut off the side where the feet are higher.

Two people a little apart sideways and along the camera's ray overlap in the image and make
one blob, whose foot point is the near person's; the far one, whose feet image higher, has no
measurement. The blob's lower envelope (its lowest pixel per column) shows him: at one side of
the blob a run of columns whose lowest pixels lie well above the blob's foot row, where the
near person's legs are not. A run at least ``MIN_RUN`` × a person's pixel width wide (an arm, a
bag or a stride's gap is narrower or in the middle), raised by more than ``lift_px`` (a person
``behind_lift_m`` of his height above the floor there), is cut off as a blob of its own; it is
located like any other blob (edge/foot.py), and kept only if it lands at least
``STACK_MIN_GAP_M`` (edge/pipeline.py) from the rest.
"""

from __future__ import annotations

import cv2
import numpy as np

MIN_RUN = 0.6  # of a person's pixel width at the blob: the raised side's least width
AXIS_SLACK = 0.25  # of a person's pixel width: a side off the near one's vertical by more


def lowest_rows(mask: np.ndarray) -> np.ndarray:
    """(W,) int64: each column's lowest foreground row of a mask (-1: empty column)."""
    on = mask[::-1] > 0
    low = mask.shape[0] - 1 - np.argmax(on, axis=0)
    return np.where(on.any(axis=0), low, -1).astype(np.int64)


def raised_sides(bbox: np.ndarray, masks: list[np.ndarray], lift_px: np.ndarray,
                 width_px: np.ndarray) -> list[tuple[int, int, int]]:
    """Each blob side to cut off: (blob index, first column, end column), columns relative to
    the blob's box. ``lift_px`` and ``width_px`` (B,): how far above the blob's foot row a
    side's lowest pixels must lie, and a person's pixel width there (NaN: no test)."""
    out: list[tuple[int, int, int]] = []
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        maybe = np.isfinite(lift_px) & np.isfinite(width_px) & (
            bb[:, 2] - bb[:, 0] >= 2 * MIN_RUN * width_px)
    for i in np.flatnonzero(maybe).tolist():
        low = lowest_rows(masks[i])
        raised = low < masks[i].shape[0] - 1 - lift_px[i]  # empty columns count as raised
        if raised.all() or not raised.any():
            continue
        w = low.size
        need = MIN_RUN * width_px[i]
        left = int(np.argmin(raised))  # the leading raised run ends here
        right = w - int(np.argmin(raised[::-1]))
        if left >= need:
            out.append((i, 0, left))
        if w - right >= need and right > left:
            out.append((i, right, w))
    return out


def side_bottoms(bbox: np.ndarray, masks: list[np.ndarray], sides: list[tuple[int, int, int]]
                 ) -> np.ndarray:
    """(S, 2) raw pixels: each side's bottom centre (its centre column, its lowest row)."""
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    out = np.empty((len(sides), 2))
    for k, (i, c0, c1) in enumerate(sides):
        low = lowest_rows(masks[i][:, c0:c1])
        out[k] = bb[i, 0] + 0.5 * (c0 + c1 - 1), bb[i, 1] + low.max() + 0.5
    return out


def off_axis(foot_u: np.ndarray, vertical_vp: np.ndarray, bottom_u: np.ndarray,
             half_width: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(S,) bool: a side whose bottom centre ``bottom_u`` (S, 2, undistorted pixels) lies off
    the near person's vertical — the line from his foot ``foot_u`` (S, 2) to the vertical
    vanishing point — by more than the side's ``half_width`` plus ``AXIS_SLACK`` × a person's
    ``width`` (S,): a body beside his, not his own body leaning (off the image's centre a
    person's verticals lean, and his upper body rises over one side of his feet)."""
    v = vertical_vp[:2] - foot_u * vertical_vp[2]  # direction from the foot towards the vp
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (bottom_u[:, 1] - foot_u[:, 1]) / v[:, 1]
        x_axis = foot_u[:, 0] + t * v[:, 0]
        return np.abs(bottom_u[:, 0] - x_axis) > half_width + AXIS_SLACK * width


def cut_sides(bbox: np.ndarray, masks: list[np.ndarray], sides: list[tuple[int, int, int]]
              ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, np.ndarray]:
    """The blobs with ``sides`` cut off, then the cut sides: boxes (B + S, 4), masks, each
    output blob's source index, and whether it is a cut side. A blob's rest keeps its place."""
    boxes = [tuple(int(v) for v in b) for b in np.asarray(bbox, np.int64).reshape(-1, 4)]
    out_masks = list(masks)
    B = len(boxes)
    keep_cols = {i: np.ones(out_masks[i].shape[1], bool) for i, _, _ in sides}
    extra_box, extra_mask, extra_src = [], [], []
    for i, c0, c1 in sides:
        keep_cols[i][c0:c1] = False
        x0, y0 = boxes[i][:2]
        t = _tight(masks[i][:, c0:c1], x0 + c0, y0)
        if t is not None:
            extra_box.append(t[0])
            extra_mask.append(t[1])
            extra_src.append(i)
    for i, cols in keep_cols.items():
        x0, y0 = boxes[i][:2]
        m = masks[i].copy()
        m[:, ~cols] = 0
        t = _tight(m, x0, y0)
        if t is not None:
            boxes[i], out_masks[i] = t
    src = np.concatenate([np.arange(B), np.asarray(extra_src, np.int64)])
    return (np.asarray(boxes + extra_box, np.int32).reshape(-1, 4), out_masks + extra_mask,
            src, np.arange(src.size) >= B)


def _tight(sub: np.ndarray, x0: int, y0: int) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    c0, r0, w, h = cv2.boundingRect(sub)
    if w == 0:
        return None
    return (x0 + c0, y0 + r0, x0 + c0 + w, y0 + r0 + h), np.ascontiguousarray(
        sub[r0:r0 + h, c0:c0 + w])

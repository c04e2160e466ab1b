"""Two people in one blob, one behind the other: split the blob at the near person's head.

A camera above and in front sees a person farther along its ray higher in the image; closer
than the camera can part them, the two silhouettes touch and are one blob, whose foot point
is the near person's (its lower envelope's nearest point, edge/foot.py): the far person has no
measurement and his track starves. On the rendered arena runs this is how two people walking
within ~2 m are merged (bench/merged_blobs.py): the merged box is hardly wider than one
person's (median 1.1–1.2×) but up to twice as tall.

The test is the camera geometry: a person standing at the blob's ground point is
``person_height_m`` tall, which at that point is ``e`` pixels (``person_pixel_height``). A blob
taller than ``stack_ratio`` × e holds a second person above the first in the image; it is cut
at the near person's expected head row (with a margin of ``HEAD_MARGIN`` × e above it). The part
above the cut is a blob of its own, located like any other (no legs-lost-as-shadow search: the
near person is below it): its lower envelope is the far person's feet where they show above the
near person's head. Where the near person hides them (the part reaches down to the cut), the
cut would map beyond him: the far person is placed instead where a ``person_height_m`` person
whose head top is the part's top stands (``head_ground``; flagged foot-hidden: his height is
not known). An upper part that lands within
``STACK_MIN_GAP_M`` of the lower one is the near person's own head or raised arm and is dropped
(edge/pipeline.py). The part below is the near person.
"""

from __future__ import annotations

import math

import numpy as np

from darkpath.edge.blobs import tight_part
from darkpath.edge.calibration import CameraIntrinsics, distort_points, undistort_points
from darkpath.edge.foot import CameraGeometry

HEAD_MARGIN = 0.08  # of a person's pixel height: hair, a raised head, box slack
MIN_PART = 0.25  # the lower part at least this fraction of a person's pixel height tall
MIN_HEAD = 0.1  # the upper part at least this fraction (a head)


def person_pixel_height(geometry: CameraGeometry, H: np.ndarray,
                        intrinsics: CameraIntrinsics | None, foot_px: np.ndarray,
                        ground: np.ndarray, height_m: float,
                        H_inv: np.ndarray | None = None) -> np.ndarray:
    """(B,) raw-pixel height of a ``height_m`` person standing at ``ground`` (B, 2), his foot
    at ``foot_px`` (B, 2) raw pixels: the foot row minus the row of the point ``height_m``
    above the ground point (x ~ λ H⁻¹ g + h · v, v the vertical vanishing point). ``H_inv``:
    H's inverse, when the caller keeps it."""
    g = np.ones((ground.shape[0], 3))
    g[:, :2] = ground
    Hi = np.linalg.inv(H) if H_inv is None else H_inv
    head = geometry.scale * (g @ Hi.T) + height_m * geometry.vertical_vp[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        head = head[:, :2] / head[:, 2:3]
    if intrinsics is not None:
        head = distort_points(head, intrinsics)
    return foot_px[:, 1] - head[:, 1]


def head_ground(geometry: CameraGeometry, H: np.ndarray, intrinsics: CameraIntrinsics | None,
                head_px: np.ndarray, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a ``height_m`` person whose head top images at ``head_px`` (B, 2) raw pixels
    stands: his foot pixel (B, 2, raw) and ground point (B, 2). ``person_pixel_height``
    inverted: k x̃ = λ H⁻¹ g̃ + h v, so g̃ = H (k x̃ − h v) / λ with k such that g̃'s w is 1."""
    x = np.ones((head_px.shape[0], 3))
    x[:, :2] = undistort_points(np.asarray(head_px, np.float64), intrinsics)
    v = geometry.vertical_vp
    Hx = x @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (geometry.scale + height_m * (H[2] @ v)) / Hx[:, 2]
        foot = k[:, None] * x - height_m * v[None, :]
        g = foot @ H.T
        ground = g[:, :2] / g[:, 2:3]
        foot_px = foot[:, :2] / foot[:, 2:3]
    if intrinsics is not None:
        foot_px = distort_points(foot_px, intrinsics)
    return foot_px, ground


def person_pixel_width(geometry: CameraGeometry, H_inv: np.ndarray,
                       intrinsics: CameraIntrinsics | None, ground: np.ndarray, width_m: float,
                       height_m: float) -> np.ndarray:
    """(B,) raw-pixel width of a ``width_m`` wide person standing at ``ground`` (B, 2): the
    image length of a ``width_m`` segment across the line of sight, at the feet and at the
    shoulders (3/4 of ``height_m``), whichever is longer (a camera above sees the shoulders
    nearer than the feet)."""
    nx, ny = geometry.nadir.tolist()
    hw = 0.5 * width_m
    lo, hi = [], []
    # a few blobs a frame: the segment's ends in plain floats
    for gx, gy in np.asarray(ground, np.float64).reshape(-1, 2).tolist():
        ax, ay = gx - nx, gy - ny
        n = math.sqrt(ax * ax + ay * ay)
        nn = n if n > 0 else 1.0
        hx, hy = hw * (-ay / nn), hw * (ax / nn)  # half the width, across the line of sight
        lo.append((gx - hx, gy - hy, 1.0))
        hi.append((gx + hx, gy + hy, 1.0))
    base = geometry.scale * (np.array(lo + hi, np.float64).reshape(-1, 3) @ H_inv.T)
    B = ground.shape[0]
    # the ends at the feet and at the shoulders, distorted in one call
    x = np.concatenate([base + h * geometry.vertical_vp[None, :] for h in (0.0, 0.75 * height_m)])
    with np.errstate(divide="ignore", invalid="ignore"):
        x = x[:, :2] / x[:, 2:3]
    if intrinsics is not None:
        x = distort_points(x, intrinsics)
    # the segment's length at the feet (first B) and at the shoulders (last B)
    d = x.reshape(2, 2, B, 2)
    d = d[:, 0] - d[:, 1]
    length = np.sqrt(np.add.reduce(d * d, axis=2))  # np.linalg.norm's sum
    return np.maximum(length[0], length[1])


def split_stacked(bbox: np.ndarray, masks: list[np.ndarray], expected_px: np.ndarray,
                  ratio: float) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Cut each blob taller than ``ratio`` × its person's pixel height ``expected_px`` (B,) at
    the near person's head row. Returns the boxes (B', 4), masks and each new blob's source
    index (B',): the lower part keeps its blob's place, upper parts are appended."""
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    h = bb[:, 3] - bb[:, 1]
    e = np.asarray(expected_px, np.float64)
    tall = np.flatnonzero(np.isfinite(e) & (e > 0) & (h > ratio * e))
    if tall.size == 0:
        return bbox, list(masks), np.arange(bb.shape[0])
    out_box = [tuple(int(v) for v in b) for b in bb]
    out_mask = list(masks)
    source = list(range(bb.shape[0]))
    for i in tall.tolist():
        x0, y0, _, y1 = out_box[i]
        cut = round(y1 - (1.0 + HEAD_MARGIN) * e[i])  # absolute row: first row of the lower part
        if cut - y0 < MIN_HEAD * e[i] or y1 - cut < MIN_PART * e[i]:
            continue
        m = masks[i]
        upper, lower = m[:cut - y0], m[cut - y0:]
        low, up = tight_part(lower, x0, cut), tight_part(upper, x0, y0)
        if low is None or up is None:
            continue
        (out_box[i], out_mask[i]), (ub, um) = low, up
        out_box.append(ub)
        out_mask.append(um)
        source.append(i)
    return np.asarray(out_box, np.int32).reshape(-1, 4), out_mask, np.asarray(source, np.int64)

"""The person model: how big a person standing at a blob's foot point looks to this camera.

With the calibration (H and K, edge/foot.py's ``CameraGeometry``) a person ``person_height_m``
tall standing at ground point g is ``e`` pixels tall in the image (edge/stacked.py's
``person_pixel_height``) and about e · width/height wide. Blobs are then judged against it:

- **split clothing, joined**: trousers matching the floor split a person into a torso blob and
  a feet blob. The torso's foot point is its waist, which maps 1-2 m too far; there a person
  would be taller than the torso is (``h < JOIN_SHORT · e``). Such a part, above another blob
  in the same columns, at most ``join_gap_m`` (at the lower blob's distance) above it and
  together no taller than a person there (``JOIN_TALL``), is joined to it.
- **side by side, split**: a blob wider than ``split_width_ratio`` person widths (the median
  of its rows' pixel counts) and at least ``SPLIT_MIN_HEIGHT`` of a person tall is that many
  people next to each other; it is cut at the valleys of its column profile (the foreground
  count per column, where two bodies meet it is lowest), each searched near the even cut.
- **not a person, dropped**: a blob shorter than a person ``min_height_m`` tall at its foot
  point (tape, a leaf, noise), unless another blob lies just above it in the same columns
  (the feet of someone whose upper body merged into another blob). Blobs whose foot is
  hidden or cut by the image border are kept: their foot point is a guess. (No "too flat"
  test: a camera above sees a crouching person near it wider than tall.)
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from darkpath.edge.blobs import tight_part

JOIN_SHORT = 0.8  # a part shorter than this × a person at its own foot point is not a person
JOIN_TALL = 1.25  # joined parts are at most this × a person at the lower part's foot point
JOIN_OVERLAP = 0.5  # of the narrower part's width, shared columns
SPLIT_MIN_HEIGHT = 0.6  # of a person's height: only full-height blobs are split sideways
SPLIT_SEARCH = 0.3  # of a person's width: a cut's valley is searched this far from the even cut
MAX_SIDE_BY_SIDE = 4
# two heads (edge/person.py's docstring), in a person's pixel height e or width w at the blob
HEAD_BAND = 0.3  # of e: a head's top lies this near the blob's top
HEAD_HALF = 0.25  # of w: a head is the highest point this far either side of it
NECK = 0.08  # of e: the outline between two heads drops this far below the lower of them
PART_MIN_WIDTH = 0.3  # of w: each part cut at a neck is at least this wide
UPRIGHT = 2.0  # e / w at least: seen from above (near a high camera) the head is mid-blob


_BOX3 = np.ones(3) / 3  # the column profile's smoothing


def _counts(mask: np.ndarray, axis: int) -> np.ndarray:
    """Foreground pixels per column (``axis`` 0) or per row (1) of a mask, int32."""
    c = cv2.reduce((mask > 0).view(np.uint8), axis, cv2.REDUCE_SUM, dtype=cv2.CV_32S)
    return c[0] if axis == 0 else c[:, 0]


def _median(v: np.ndarray) -> float:
    """``np.median`` of a non-empty integer array (the same value, without its overhead)."""
    s = np.sort(v)
    k = s.size // 2
    return float(s[k]) if s.size % 2 else (float(s[k - 1]) + float(s[k])) / 2.0


def join_split_parts(bbox: np.ndarray, masks: list[np.ndarray], e: np.ndarray,
                     gap_px: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Join each too-short blob to the blob below it in the same columns.

    ``e`` (B,): a person's pixel height at each blob's foot point (NaN: unknown); ``gap_px``
    (B,): the largest vertical gap, in pixels at each blob's distance. Returns boxes, masks and
    whether each output blob is a join (B',).
    """
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    B = bb.shape[0]
    h = bb[:, 3] - bb[:, 1]
    short = np.isfinite(e) & (h < JOIN_SHORT * e)
    if B < 2 or not short.any():
        return bbox, list(masks), np.zeros(B, bool)
    boxes = [tuple(int(v) for v in b) for b in bb]
    out_masks = list(masks)
    alive = np.ones(B, bool)
    joined = np.zeros(B, bool)
    # upper parts from the top: each joins the nearest blob below it that fits
    for a in sorted(np.flatnonzero(short).tolist(), key=lambda i: boxes[i][1]):
        if not alive[a]:
            continue
        ax0, ay0, ax1, ay1 = boxes[a]
        best, best_gap = -1, np.inf
        for b in range(B):
            if b == a or not alive[b] or not np.isfinite(e[b]):
                continue
            bx0, by0, bx1, by1 = boxes[b]
            gap = by0 - ay1
            overlap = min(ax1, bx1) - max(ax0, bx0)
            if (by1 <= ay1 or gap > gap_px[b] or gap < -0.25 * (ay1 - ay0)
                    or overlap < JOIN_OVERLAP * min(ax1 - ax0, bx1 - bx0)
                    or by1 - ay0 > JOIN_TALL * e[b]):
                continue
            if gap < best_gap:
                best, best_gap = b, gap
        if best < 0:
            continue
        bx0, by0, bx1, by1 = boxes[best]
        nx0, ny0, nx1, ny1 = min(ax0, bx0), min(ay0, by0), max(ax1, bx1), max(ay1, by1)
        m = np.zeros((ny1 - ny0, nx1 - nx0), np.uint8)
        for i in (a, best):
            x0, y0, x1, y1 = boxes[i]
            np.maximum(m[y0 - ny0:y1 - ny0, x0 - nx0:x1 - nx0], out_masks[i],
                       out=m[y0 - ny0:y1 - ny0, x0 - nx0:x1 - nx0])
        boxes[best] = (nx0, ny0, nx1, ny1)
        out_masks[best] = m
        alive[a] = False
        joined[best] = True
        short[best] = False
    keep = np.flatnonzero(alive)
    return (np.asarray([boxes[i] for i in keep], np.int32).reshape(-1, 4),
            [out_masks[i] for i in keep], joined[keep])


def _neck_parts(mask: np.ndarray, e: float, w: float, lean: float) -> list[np.ndarray]:
    """``mask`` cut between heads, or [] when it has no two heads.

    The mask is first sheared upright (``lean``: the image of a vertical at the blob, columns
    per row downward; people off the image's centre lean) and opened by half a head's width
    (no arm, hand or speck makes a head). Heads: the highest points of its upper outline
    within ``HEAD_HALF`` of a person's width either side, in its top ``HEAD_BAND`` of a person,
    the outline dropping ``NECK`` of a person on both sides within a person's width. Between
    two heads the outline must drop at least ``NECK`` below the lower head; the cut runs down
    from that lowest point, upright. Each part must be a full-height body
    (``SPLIT_MIN_HEIGHT``, not an arm held out) at least ``PART_MIN_WIDTH`` wide.
    """
    h, wd = mask.shape
    off = max(lean, 0.0) * (h - 1)
    sheared_w = wd + int(np.ceil(abs(lean) * (h - 1))) + 1
    shear = np.array([[1.0, -lean, off], [0.0, 1.0, 0.0]], np.float32)
    up = cv2.warpAffine(mask, shear, (sheared_w, h), flags=cv2.INTER_NEAREST)
    half = max(1, round(HEAD_HALF * w))
    k = max(3, half)
    on = cv2.morphologyEx(up, cv2.MORPH_OPEN, np.ones((k, k), np.uint8)) > 0
    filled = on.any(axis=0)
    top = np.where(filled, on.argmax(axis=0), h).astype(np.float32)
    low = cv2.erode(top[None, :], np.ones((1, 2 * half + 1), np.uint8),
                    borderType=cv2.BORDER_REPLICATE)[0]
    cols = np.flatnonzero(filled & (top == low) & (top <= top.min() + HEAD_BAND * e))
    if cols.size < 2:
        return []
    heads = [int(g.mean()) for g in np.split(cols, np.flatnonzero(np.diff(cols) > half) + 1)]
    # a head stands out: the outline drops on both sides of it within a person's width
    # (beyond the blob it has dropped); an arm's top is level with the shoulder beside it
    reach = 2 * half
    padded = np.pad(top, reach, constant_values=float(h))
    drop = NECK * e
    heads = [a for a in heads
             if padded[a:a + reach].max() - top[a] >= drop
             and padded[a + reach + 1:a + 2 * reach + 1].max() - top[a] >= drop]
    cuts = [0]
    for a, b in itertools.pairwise(heads):
        between = top[a:b + 1]
        if between.max() - max(top[a], top[b]) >= drop:
            cuts.append(a + int(np.flatnonzero(between == between.max()).mean()))
    if len(cuts) == 1:
        return []
    cuts.append(sheared_w)
    for c0, c1 in itertools.pairwise(cuts):
        part = on[:, c0:c1]
        used = np.flatnonzero(part.any(axis=1))
        wide = np.flatnonzero(part.any(axis=0))
        if (used.size == 0 or used[-1] + 1 - used[0] < SPLIT_MIN_HEIGHT * e
                or wide[-1] + 1 - wide[0] < PART_MIN_WIDTH * w):
            return []
    # each pixel's column once sheared upright says which part it is in
    rows, cols_ = np.mgrid[0:h, 0:wd]
    side = np.searchsorted(np.asarray(cuts[1:-1]), cols_ - lean * rows + off, side="right")
    return [np.where(side == n, mask, 0).astype(mask.dtype) for n in range(len(cuts) - 1)]


def split_side_by_side(bbox: np.ndarray, masks: list[np.ndarray], e: np.ndarray,
                       width_px: np.ndarray, ratio: float, lean: np.ndarray | None = None
                       ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Cut each blob wider than ``ratio`` × ``width_px`` (a person's pixel width at its foot
    point, (B,)) into round(width / width_px) parts at its column profile's valleys, and a
    narrower one with two heads at the necks between them (``lean`` (B,): the image of a
    vertical at each blob, columns per row; None: upright).

    Returns boxes, masks and each output blob's source index (B',); ``ratio`` 0: unchanged.
    """
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    B = bb.shape[0]
    if ratio <= 0:
        return bbox, list(masks), np.arange(B)
    h = bb[:, 3] - bb[:, 1]
    w = bb[:, 2] - bb[:, 0]
    # a blob's width is the median of its rows' pixel counts: a person seen off the image's
    # centre leans (verticals meet at the vertical vanishing point), which widens his box
    # but not his rows
    maybe = np.isfinite(width_px) & (w > ratio * width_px)  # a box narrower has no wide rows
    body = np.zeros(B)
    for j in maybe.nonzero()[0].tolist():
        rc = _counts(masks[j], 1)
        rc = rc[rc > 0]
        body[j] = _median(rc) if rc.size else 0.0
    tall = np.isfinite(width_px) & (width_px > 0) & (h >= SPLIT_MIN_HEIGHT * e)
    wide = tall & (body > ratio * width_px)
    # not wide enough for two bodies' rows, yet two heads: cut at the necks between them
    two = np.flatnonzero(tall & ~wide & (e >= UPRIGHT * width_px) & (
        w > (2 * HEAD_HALF + PART_MIN_WIDTH) * width_px)).tolist()
    slope = (np.zeros(B) if lean is None or not two
             else np.nan_to_num(np.asarray(lean, np.float64)))
    necks = {j: parts for j in two
             if (parts := _neck_parts(masks[j], float(e[j]), float(width_px[j]),
                                      float(slope[j])))}
    if not (wide.any() or necks):
        return bbox, list(masks), np.arange(B)
    out_box: list[tuple[int, int, int, int]] = []
    out_mask: list[np.ndarray] = []
    source: list[int] = []
    for i in range(B):
        x0, y0, x1, y1 = (int(v) for v in bb[i])
        m = masks[i]
        if i in necks:
            for part in necks[i]:
                t = tight_part(part, x0, y0)
                if t is not None:
                    out_box.append(t[0])
                    out_mask.append(t[1])
                    source.append(i)
            continue
        if not wide[i]:
            out_box.append((x0, y0, x1, y1))
            out_mask.append(m)
            source.append(i)
            continue
        n = min(max(round(float(body[i] / width_px[i])), 2), MAX_SIDE_BY_SIDE)
        profile = np.convolve(_counts(m, 0).astype(np.float64), _BOX3, "same")
        reach = max(1, int(SPLIT_SEARCH * width_px[i]))
        cuts = [0]
        for k in range(1, n):
            c = round(k * float(w[i]) / n)
            lo, hi = max(cuts[-1] + 1, c - reach), min(int(w[i]) - 1, c + reach)
            if hi <= lo:
                continue
            cuts.append(lo + int(np.argmin(profile[lo:hi + 1])))
        cuts.append(int(w[i]))
        for c0, c1 in itertools.pairwise(cuts):
            t = tight_part(m[:, c0:c1], x0 + c0, y0)
            if t is not None:
                out_box.append(t[0])
                out_mask.append(t[1])
                source.append(i)
    return (np.asarray(out_box, np.int32).reshape(-1, 4), out_mask,
            np.asarray(source, np.int64))


def plausible(bbox: np.ndarray, e: np.ndarray, min_fraction: float,
              exempt: np.ndarray) -> np.ndarray:
    """(B,) bool: blobs that can be people: at least ``min_fraction`` × a person's pixel height
    ``e`` tall; ``exempt`` blobs (hidden or cut foot, e unknown) are kept."""
    bb = np.asarray(bbox, np.int64).reshape(-1, 4)
    h = (bb[:, 3] - bb[:, 1]).astype(np.float64)
    ok = h >= min_fraction * e
    ok |= exempt | ~np.isfinite(e)
    # a short part with another blob just above it in the same columns is what is left of a
    # person whose upper body merged with someone else's blob: its foot point is his
    for i in np.flatnonzero(~ok):
        x0, y0, x1, _ = bb[i]
        over = (np.minimum(bb[:, 2], x1) - np.maximum(bb[:, 0], x0) > 0) & (bb[:, 1] < y0) \
            & (bb[:, 3] >= y0 - 0.25 * e[i])
        over[i] = False
        ok[i] = bool(over.any())
    return ok

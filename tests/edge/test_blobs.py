"""edge/blobs.py: the blobs of a mask are those of labelling the whole reduced mask, with each
component's support grown by one reduced pixel and brought back to full resolution.

The extractor labels only the box of the foreground (its corner on even coordinates) and
builds the supports with OpenCV; the reference here labels the whole mask and builds them
with numpy, as the definition says."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.edge.blobs import BlobExtractor
from darkpath.schemas.config import BlobConfig


def reference_blobs(mask: np.ndarray, p: BlobConfig) -> tuple[list[tuple[int, int, int, int]], list[int]]:
    s = p.scale
    ex = BlobExtractor(p)
    small = ex.reduce(mask)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=p.connectivity,
                                                           ltype=cv2.CV_32S)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (p.morph_kernel, p.morph_kernel))
    H, W = mask.shape
    boxes, areas = [], []
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] * s * s < 0.5 * p.min_area_px:
            continue
        x, y, w, h = (int(v) for v in stats[i, :4])
        sub = (labels[y:y + h, x:x + w] == i).astype(np.uint8)
        if s > 1:
            sub = cv2.dilate(sub, kernel)
        full = np.zeros((H, W), bool)
        up = np.repeat(np.repeat(sub, s, axis=0), s, axis=1) > 0
        full[y * s:y * s + up.shape[0], x * s:x * s + up.shape[1]] = up[:H - y * s, :W - x * s]
        on = full & (mask > 0)
        if not on.any():
            continue
        rows, cols = np.flatnonzero(on.any(axis=1)), np.flatnonzero(on.any(axis=0))
        area = int(on.sum())
        if area < p.min_area_px:
            continue
        boxes.append((int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1))
        areas.append(area)
    return boxes, areas


def random_mask(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 10))):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        bw, bh = (int(v) for v in rng.integers(2, 60, 2))
        patch = rng.random((min(bh, h - y), min(bw, w - x))) > 0.25
        m[y:y + bh, x:x + bw][patch] = 255
    return m


@pytest.mark.parametrize(("scale", "connectivity"), [(2, 8), (2, 4), (1, 8), (3, 8)])
def test_blobs_match_whole_mask_labelling(scale: int, connectivity: int) -> None:
    rng = np.random.default_rng(scale * 10 + connectivity)
    p = BlobConfig(scale=scale, connectivity=connectivity)
    ex = BlobExtractor(p)
    seen = 0
    for _ in range(60):
        h, w = int(rng.integers(50, 241)), int(rng.integers(50, 321))  # odd sizes included
        mask = random_mask(rng, h, w)
        b = ex.extract(mask)
        boxes, areas = reference_blobs(mask, p)
        assert [tuple(int(v) for v in r) for r in b.bbox] == boxes
        assert b.area_px.tolist() == areas
        for (x0, y0, x1, y1), m in zip(b.bbox, b.masks, strict=True):
            assert m.shape == (y1 - y0, x1 - x0)
            assert set(np.unique(m).tolist()) <= {0, 255}
        seen += len(boxes)
    assert seen > 50  # the masks did produce blobs

"""A person beside and behind another in one blob (edge/behind.py)."""

from __future__ import annotations

import numpy as np

from darkpath.edge.behind import cut_sides, lowest_rows, raised_sides


def _pair(far_cols: slice, far_rows: slice, near_cols: slice, near_rows: slice) -> np.ndarray:
    m = np.zeros((60, 40), np.uint8)
    m[far_rows, far_cols] = 255
    m[near_rows, near_cols] = 255
    return m


def test_lowest_rows_per_column() -> None:
    m = np.zeros((5, 3), np.uint8)
    m[1, 0] = m[3, 0] = m[0, 2] = 255
    assert lowest_rows(m).tolist() == [3, -1, 0]


def test_the_far_side_is_cut_off() -> None:
    # far person: columns 0-13, feet at row 39; near person: columns 10-39, feet at row 59
    m = _pair(slice(0, 14), slice(0, 40), slice(10, 40), slice(5, 60))
    bbox = np.array([[100, 50, 140, 110]], np.int32)
    sides = raised_sides(bbox, [m], np.array([15.0]), np.array([12.0]))
    assert sides == [(0, 0, 10)]
    boxes, masks, src, is_side = cut_sides(bbox, [m], sides)
    assert src.tolist() == [0, 0] and is_side.tolist() == [False, True]
    assert boxes[0].tolist() == [110, 50, 140, 110]  # the near person (and the overlap)
    assert boxes[1].tolist() == [100, 50, 110, 90]  # the far one, his feet at row 89
    assert masks[1].shape == (40, 10)


def test_one_person_with_a_stride_or_an_arm_is_not_cut() -> None:
    # legs apart (a gap in the middle columns) and an arm hanging at the side, 4 columns wide
    m = np.zeros((60, 30), np.uint8)
    m[0:45, 4:26] = 255  # body
    m[45:60, 4:12] = m[45:60, 18:26] = 255  # legs
    m[10:35, 0:4] = 255  # arm
    bbox = np.array([[0, 0, 30, 60]], np.int32)
    assert raised_sides(bbox, [m], np.array([15.0]), np.array([20.0])) == []
    # a narrow blob or an unknown size: no test
    assert raised_sides(bbox, [m], np.array([np.nan]), np.array([20.0])) == []

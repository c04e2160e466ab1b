"""People hidden by people (fusion/occlusion.py): a far person behind a near one keeps his
track; a person who left is still deleted.

One ceiling camera 2.8 m high at the origin looks along +y (a pinhole, then a wide-angle lens
distortion). A near person A stands at (0, 4); a far person B walks along x at y = 7. The
camera's "edge" gives A's blob (his foot point, the box of a 0.8 m wide, 1.7 m tall person) and
B's blob only while B's foot falls outside A's box: behind A, B is merged into A's blob.
"""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics, distort_points
from darkpath.fusion.configure import camera_views
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.occlusion import CameraView, OcclusionHold
from darkpath.fusion.params import FilterParams, OcclusionParams, TrackerParams
from darkpath.fusion.tracker import Tracker
from darkpath.schemas.config import load_site
from darkpath.schemas.tracks import TRACK_CONFIRMED as CONFIRMED

FPS = 15.0
HEIGHT_M = 2.8
SIZE = (640, 480)
LENS = CameraIntrinsics(np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]]),
                        np.array([-0.2, 0.05, 0.0, 0.0, 0.0]))


def _camera() -> tuple[np.ndarray, np.ndarray]:
    """(world (x, y, z) -> undistorted pixel 3×4 projection, image -> ground homography)."""
    tilt = np.deg2rad(30.0)  # below the horizontal
    fwd = np.array([0.0, np.cos(tilt), -np.sin(tilt)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    C = np.array([0.0, 0.0, HEIGHT_M])
    P = LENS.camera_matrix @ np.column_stack([R, -R @ C])
    ground_to_image = P[:, [0, 1, 3]]
    return P, np.linalg.inv(ground_to_image)


P, H = _camera()
VIEW = CameraView.from_homography(H, LENS, SIZE)
ON = OcclusionParams(hold_s=2.0)  # off by default


def _pixel(x: float, y: float, z: float) -> np.ndarray:
    q = P @ np.array([x, y, z, 1.0])
    return distort_points(q[None, :2] / q[2], LENS)[0]


def _box(x: float, y: float) -> np.ndarray:
    """Raw-image box of a person 0.8 m wide and 1.7 m tall standing at (x, y)."""
    pts = np.array([_pixel(x + dx, y, z) for dx in (-0.4, 0.4) for z in (0.0, 1.7)])
    return np.array([pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max()])


def _far_x(t: float, stop_at: float | None) -> float:
    x = -3.0 + 0.7 * t
    return x if stop_at is None else min(x, stop_at)


def _run(params: OcclusionParams, views: dict[str, CameraView] | None = None,
         seconds: float = 9.0, stop_at: float | None = None, b_leaves_at: float | None = None
         ) -> tuple[list[int], Tracker, float]:
    """B's matched track id per frame (-1: none within 1 m) and how long B was hidden."""
    rng = np.random.default_rng(5)
    p = TrackerParams(filter=FilterParams(seed=2), occlusion=params)
    tr = Tracker(p, occlusion=OcclusionHold({"cam0": VIEW} if views is None else views,
                                            params))
    a = np.array([0.0, 4.0])
    box_a = _box(*a)
    ids, hidden_s = [], 0.0
    for k in range(int(seconds * FPS)):
        t = k / FPS
        b = np.array([_far_x(t, stop_at), 7.0])
        foot_b = _pixel(b[0], b[1], 0.0)
        behind = box_a[0] <= foot_b[0] <= box_a[2] and box_a[1] <= foot_b[1] <= box_a[3]
        gone = b_leaves_at is not None and t >= b_leaves_at
        xy, boxes = [a], [box_a]
        if not behind and not gone:
            xy.append(b)
            boxes.append(_box(*b))
        hidden_s += behind / FPS
        z = np.array(xy) + rng.normal(0, 0.05, (len(xy), 2))
        tr.push("cam0", k, t, z, bbox=np.array(boxes))
        tab = tr.cycle(t)
        ok = (tab.status == CONFIRMED) & ~tab.coasting
        d = np.hypot(*(tab.mean - b).T)
        near = np.flatnonzero(ok & (d < 1.0))
        ids.append(int(tab.ids[near[np.argmin(d[near])]]) if near.size else -1)
    return ids, tr, hidden_s


def test_the_far_person_is_hidden_for_about_two_seconds() -> None:
    _, _, hidden_s = _run(ON)
    assert 1.5 <= hidden_s <= 3.0


def test_a_far_person_hidden_behind_a_near_one_keeps_his_track_and_id() -> None:
    ids, tr, _ = _run(ON)
    before, after = ids[int(4.0 * FPS) - 25], ids[-1]  # walking at 0.7 m/s, hidden about x = 0
    assert before > 0 and after == before
    assert tr.counters["tracks_held"] > 0
    assert tr.counters["tracks_started"] == 2
    # while held he coasts: not reported (about 2 s hidden)
    assert ids[int(2.5 * FPS):].count(-1) >= FPS


def test_without_the_hold_the_far_person_gets_a_new_id() -> None:
    assert OcclusionParams().hold_s == 0.0
    ids, tr, _ = _run(OcclusionParams())
    before, after = ids[int(4.0 * FPS) - 25], ids[-1]
    assert before > 0 and after > 0 and after != before
    assert tr.counters["tracks_held"] == 0


def test_a_camera_without_geometry_holds_nobody() -> None:
    ids, tr, _ = _run(ON, views={})
    assert tr.counters["tracks_held"] == 0
    assert ids[-1] != ids[int(4.0 * FPS) - 25]


def test_a_person_who_left_in_the_open_is_deleted() -> None:
    # at x = -1.25, his track 2.5 s old; he would reach A's box 1 s later
    ids, tr, _ = _run(ON, seconds=5.0, b_leaves_at=2.5)
    assert ids[int(2.4 * FPS)] > 0
    assert tr.counters["tracks_held"] == 0
    assert len(tr.table()) == 1  # A's track only


def test_a_track_held_behind_a_standing_person_is_deleted_after_hold_s() -> None:
    # B walks behind A and stays there (he left through a door behind A): held, then deleted
    hold = OcclusionParams(hold_s=1.0)
    _, tr, hidden_s = _run(hold, seconds=8.0, stop_at=0.0)
    assert hidden_s > 3.0 and tr.counters["tracks_held"] > 0
    assert len(tr.table()) == 1


def test_projection_matches_the_camera() -> None:
    px, ok = VIEW.project(np.array([[0.5, 6.0], [0.0, -3.0], [40.0, 5.0]]))
    assert ok.tolist() == [True, False, False]  # behind the camera; far outside the image
    assert np.allclose(px[0], _pixel(0.5, 6.0, 0.0), atol=0.5)


@pytest.mark.parametrize("field,value", [("hold_s", -1.0), ("box_margin", -0.1),
                                         ("outside_likelihood", 0.0), ("min_apart_m", -1.0),
                                         ("min_age_s", float("nan"))])
def test_bad_settings_name_the_field(field: str, value: float) -> None:
    with pytest.raises(FusionInputError, match=rf"OcclusionParams\.{field}"):
        OcclusionParams(**{field: value})


def test_malformed_boxes_drop_the_batch() -> None:
    tr = Tracker(TrackerParams())
    assert not tr.push("cam0", 0, 0.0, np.zeros((2, 2)), bbox=np.zeros((1, 4)))
    assert not tr.push("cam0", 1, 0.0, np.zeros((1, 2)), bbox=np.array([[10.0, 0, 5.0, 9.0]]))
    assert tr.counters["batches_malformed"] == 2


def test_the_site_file_gives_every_camera_its_view(tmp_path) -> None:
    site_yaml = tmp_path / "site.yaml"
    pts = [((100.0, 400.0), (0.0, 0.0)), ((540.0, 400.0), (4.0, 0.0)),
           ((500.0, 200.0), (4.0, 6.0)), ((140.0, 200.0), (0.0, 6.0))]
    gp = "\n".join(f"      - {{pixel: [{u}, {v}], ground: [{x}, {y}]}}" for (u, v), (x, y) in pts)
    site_yaml.write_text(f"site: t\ncameras:\n  cam0:\n    source: v.avi\n    ground_points:\n{gp}\n"
                         "fusion:\n  occlusion:\n    hold_s: 1.5\n")
    site = load_site(site_yaml, check_files=False)
    views = camera_views(site)
    assert set(views) == {"cam0"} and site.fusion.occlusion.hold_s == 1.5
    px, ok = views["cam0"].project(np.array([[4.0, 6.0]]))
    assert ok[0] and np.allclose(px[0], (500.0, 200.0), atol=0.5)
    bad = site_yaml.read_text().replace("hold_s: 1.5", "hold_s: -1")
    site_yaml.write_text(bad)
    with pytest.raises(Exception, match="hold_s"):
        load_site(site_yaml, check_files=False)

"""The tools a new site needs: `darkpath map`, `darkpath calibrate ground` (any-case headers,
comments kept), `check-config`'s non-default settings, tracks.csv rows per camera frame time,
replay's summary without guards."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from darkpath.cli import main
from darkpath.commands.replay import score_lines
from darkpath.console.sitemap import from_plan
from darkpath.scorer.grid import load_map
from darkpath.trackscsv import FrameRows
from tests.conftest import write_minimal_site
from tests.console.conftest import ReplayedRun


def _plan(path: Path) -> Path:
    img = np.full((100, 200), 255, np.uint8)  # free floor
    img[:, 0:4] = 0  # a wall on the left
    img[40:60, 100:120] = 0  # a pillar
    img[0:20, 150:200] = 150  # a hatched, unknown area
    cv2.imwrite(str(path), img)
    return path


def test_map_from_a_floor_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = _plan(tmp_path / "plan.png")
    out = tmp_path / "maps" / "site.yaml"
    code = main(["map", "image", str(plan), "--point1", "10,90", "--point2", "110,90", "--distance", "5",
                 "--origin-pixel", "4,100", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "unknown -> obstacle" in text and "1000 unknown cells" in text
    grid = load_map(out)
    assert grid.resolution == pytest.approx(0.05) and grid.shape == (100, 200)
    assert grid.origin == pytest.approx((-0.2, 0.0))
    assert not grid.is_free_world(np.array([[5.3, 2.5]]))[0]  # the pillar (pixel 110, 50)
    assert grid.is_free_world(np.array([[2.0, 2.5]]))[0]  # open floor
    assert not grid.is_free_world(np.array([[8.0, 4.8]]))[0]  # unknown counts as an obstacle
    assert yaml.safe_load(out.read_text())["mode"] == "trinary"


def test_map_resampled_keeps_thin_walls() -> None:
    img = np.full((100, 200), 255, np.uint8)
    img[:, 50] = 0  # a one-pixel wall
    m = from_plan(img, None, (0, 0), (100, 0), 5.0, resolution=0.2)
    assert m.cells.shape == (25, 50) and np.all(m.cells[:, 12] == 1)


def test_map_refuses_what_is_not_an_image(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "plan.png"
    bad.write_text("this is not a picture")
    out = tmp_path / "m.yaml"
    assert main(["map", "image", str(bad), "--point1", "0,0", "--point2", "10,0", "--distance", "1",
                 "--out", str(out)]) == 2
    assert "not an image" in capsys.readouterr().err and not out.exists()
    assert main(["map", "image", str(_plan(tmp_path / "ok.png")), "--point1", "5,5", "--point2", "5,5",
                 "--distance", "1", "--out", str(out)]) == 2
    assert "at least a pixel apart" in capsys.readouterr().err


def test_map_from_shapes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shapes = tmp_path / "shapes.yaml"
    shapes.write_text("resolution: 0.1\nextent: [0, 10, 0, 6]\nwalls: 0.2\n"
                      "polygons: [[[4, 2], [6, 2], [6, 4], [4, 4]]]\ncircles: [[8, 1, 0.3]]\n")
    out = tmp_path / "m.yaml"
    assert main(["map", "shapes", str(shapes), "--out", str(out)]) == 0
    grid = load_map(out)
    free = grid.is_free_world(np.array([[5, 3], [2, 3], [8, 1], [0.05, 3]]))
    assert free.tolist() == [False, True, False, False]
    shapes.write_text("resolution: 0.1\nextent: [0, 10]\n")
    assert main(["map", "shapes", str(shapes), "--out", str(out)]) == 2
    assert "extent" in capsys.readouterr().err


SITE_WITH_COMMENTS = """\
# the lobby site: kept by hand
site: t
zenoh:   # our router
  connect: [tcp/127.0.0.1:7447]
map:
  path: map.yaml   # made with darkpath map
cameras:
  cam0:
    source: video.avi   # the lobby camera
    homography: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    background: {k: 3.0}
    foot: {axis: box}
robot:
  enabled: false  # no robot yet
"""


def test_calibrate_ground_keeps_the_file_and_takes_any_case_headers(tmp_path: Path) -> None:
    write_minimal_site(tmp_path, 7447)  # the map
    (tmp_path / "video.avi").write_bytes(b"")
    site = tmp_path / "site.yaml"
    site.write_text(SITE_WITH_COMMENTS)
    pts = tmp_path / "points.csv"
    pixels = [(100, 400), (540, 410), (520, 100), (130, 110), (320, 250)]
    H = np.array([[0.02, 0.001, -1.0], [0.0005, -0.02, 9.0], [0.0, 0.0001, 1.0]])
    rows = []
    for u, v in pixels:
        g = H @ [u, v, 1]
        rows.append(f"{u},{v},{g[0] / g[2]:.5f},{g[1] / g[2]:.5f}")
    pts.write_text("U, V ,X,Y\n" + "\n".join(rows) + "\n")
    assert main(["calibrate", "ground", str(pts), "--site", str(site), "--camera", "cam0"]) == 0
    text = site.read_text()
    for comment in ("# the lobby site: kept by hand", "zenoh:   # our router", "# made with darkpath map",
                    "# the lobby camera", "enabled: false  # no robot yet", "background: {k: 3.0}"):
        assert comment in text, text
    data = yaml.safe_load(text)
    got = np.array(data["cameras"]["cam0"]["homography"])
    assert np.allclose(got / got[2, 2], H / H[2, 2], atol=1e-4)
    assert len(data["cameras"]["cam0"]["ground_points"]) == 5


def test_check_config_lists_the_settings_in_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_minimal_site(tmp_path, 7447)
    (tmp_path / "video.avi").write_bytes(b"")
    site = tmp_path / "site.yaml"
    site.write_text(SITE_WITH_COMMENTS)
    assert main(["check-config", str(site)]) == 0
    out = capsys.readouterr().out
    assert "cameras.cam0.background.k = 3.0  (default 4.0)" in out
    assert "cameras.cam0.foot.axis = box  (default centroid)" in out
    assert "robot.enabled = False  (default True)" in out
    assert "fusion." not in out.split("settings not at their default")[1]  # nothing set there


def test_frame_rows_one_per_track_per_frame() -> None:
    fr = FrameRows()
    ids, mean = np.array([1, 2]), np.array([[0.0, 0.0], [1.0, 1.0]])
    both = np.ones(2, bool)
    assert [r[:2] for r in fr.rows(ids, mean, np.array([0.1, 0.1]), both)] == [(0.1, 1), (0.1, 2)]
    assert fr.rows(ids, mean, np.array([0.1, 0.1]), both) == []  # a cycle with no new frame
    assert [r[:2] for r in fr.rows(ids, mean, np.array([0.1667, 0.1]), both)] == [(0.1667, 1)]
    past = np.array([[0.2, 3, 5.0, 5.0], [0.3, 3, 5.1, 5.0]])
    assert [r[:2] for r in fr.past(past)] == [(0.2, 3), (0.3, 3)]
    ids3 = np.array([3])
    assert fr.rows(ids3, mean[:1], np.array([0.3]), np.ones(1, bool)) == []  # its past ends there
    assert len(fr.rows(ids3, mean[:1], np.array([0.4]), np.ones(1, bool))) == 1


def test_replay_writes_rows_at_frame_times(replayed_run: ReplayedRun) -> None:
    import csv

    with (replayed_run.run_dir / "tracks.csv").open() as fh:
        rows = [(float(r["t"]), int(r["track_id"])) for r in csv.DictReader(fh)]
    fps = 15.0  # the simulator's cameras
    by_track: dict[int, list[float]] = {}
    for t, tid in rows:
        by_track.setdefault(tid, []).append(t)
    for ts in by_track.values():
        times = np.array(ts)
        assert np.all(np.diff(times) > 0)
        frames = times * fps
        assert np.allclose(frames, np.round(frames), atol=0.02)  # capture times, not 50 Hz cycles
        assert len(times) <= (times[-1] - times[0]) * 2 * fps + 2  # at most a row per frame of both cameras


def test_replay_summary_skips_scores_without_guards() -> None:
    rows = [{"track_id": 1, "role": "unknown", "score": 0.7, "verdict": "covert", "alerted": True},
            {"track_id": 2, "role": "unknown", "score": None, "verdict": "unknown", "alerted": False}]
    lines = score_lines(rows)
    assert len(lines) == 1 and "no guard ever seen" in lines[0] and "0.70" not in lines[0]
    assert "0.70" in score_lines(rows, all_scores=True)[0]
    rows[1]["role"] = "guard"
    assert len(score_lines(rows)) == 2

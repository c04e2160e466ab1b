"""`darkpath calibrate intrinsics|ground` writing the camera's section of a site YAML."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import yaml

from darkpath.commands import calibrate
from darkpath.edge.calibration import CameraIntrinsics, distort_points, image_to_ground

H = np.array([[0.02, 0.003, -4.0], [0.001, 0.05, -6.0], [0.0002, 0.004, 1.0]])


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="darkpath")
    calibrate.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def _site(tmp_path: Path, cam: dict | None = None) -> Path:
    site = {"site": "arena", "map": {"path": "map.yaml"},
            "cameras": {"cam0": cam or {"source": "cam0.avi"}, "cam1": {"source": "c1.avi"}},
            "fusion": {"filter": {"particles": 300}}}
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(site))
    return path


def _points_csv(path: Path, px: np.ndarray, gr: np.ndarray) -> Path:
    rows = ["u,v,x,y"] + [f"{u},{v},{x},{y}" for (u, v), (x, y) in zip(px, gr, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_ground_writes_homography_through_intrinsics(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    intr = CameraIntrinsics(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]),
                            np.array([-0.25, 0.07, 0, 0, 0]))
    site = _site(tmp_path, {"source": "cam0.avi", "intrinsics": intr.to_mapping()})
    rng = np.random.default_rng(0)
    und = rng.uniform([30, 250], [610, 470], (8, 2))
    gr = image_to_ground(H, und)
    csv_path = _points_csv(tmp_path / "pts.csv", distort_points(und, intr), gr)
    assert _run(["calibrate", "ground", "--site", str(site), "--camera", "cam0",
                 str(csv_path)]) == 0
    out = capsys.readouterr().out
    assert "RMS reprojection error" in out and " m " in out
    data = yaml.safe_load(site.read_text())
    Hw = np.array(data["cameras"]["cam0"]["homography"])
    probe = rng.uniform([30, 250], [610, 470], (50, 2))
    assert np.abs(image_to_ground(Hw, probe) - image_to_ground(H, probe)).max() < 0.01
    assert len(data["cameras"]["cam0"]["ground_points"]) == 8
    assert data["fusion"] == {"filter": {"particles": 300}}
    assert data["cameras"]["cam1"] == {"source": "c1.avi"}


def test_ground_degenerate_points_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    site = _site(tmp_path)
    before = site.read_text()
    px = np.array([[0, 0], [10, 10], [20, 20], [30, 30], [40, 40.0]])
    csv_path = _points_csv(tmp_path / "pts.csv", px, px * 0.1)
    assert _run(["calibrate", "ground", "--site", str(site), "--camera", "cam0",
                 str(csv_path)]) == 2
    assert "collinear" in capsys.readouterr().err
    assert site.read_text() == before
    tri = np.array([[0, 0], [15, 10], [20, 29.0]])
    few = _points_csv(tmp_path / "few.csv", tri, tri * 0.1)
    assert _run(["calibrate", "ground", "--site", str(site), "--camera", "cam0",
                 str(few)]) == 2
    assert _run(["calibrate", "ground", "--site", str(site), "--camera", "nope",
                 str(few)]) == 2
    assert "no camera 'nope'" in capsys.readouterr().err


def test_intrinsics_writes_camera_section(shared_data: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture) -> None:
    site = _site(tmp_path)
    images = [str(p) for p in sorted((shared_data / "opencv_calib").glob("left0*.jpg"))]
    assert _run(["calibrate", "intrinsics", *images, "--board", "9x6", "--square", "0.025",
                 "--site", str(site), "--camera", "cam0"]) == 0
    out = capsys.readouterr().out
    assert "RMS reprojection error" in out
    intr = yaml.safe_load(site.read_text())["cameras"]["cam0"]["intrinsics"]
    assert intr["model"] == "standard" and len(intr["distortion"]) == 5
    assert abs(intr["camera_matrix"][0][0] - 536.0) < 15.0


def test_intrinsics_board_not_found_exit_2(shared_data: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture) -> None:
    images = [str(p) for p in sorted((shared_data / "opencv_calib").glob("left0*.jpg"))[:3]]
    assert _run(["calibrate", "intrinsics", *images, "--board", "7x7"]) == 2
    err = capsys.readouterr().err
    assert "not found in" in err and "left01.jpg" in err

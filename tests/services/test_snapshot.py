"""The paper's figure 3: the pure drawing (render_snapshot, label_blobs, guard_fov) and
`darkpath snapshot` against real edge and fusion processes on loopback."""

from __future__ import annotations

import argparse
import math
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh

from darkpath.bus.session import open_session
from darkpath.commands import snapshot as snapshot_cmd
from darkpath.schemas import keys
from darkpath.schemas.codec import decode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import BlobBatch
from darkpath.scorer.grid import OccupancyGrid
from darkpath.snapshot import (
    FOV_ALPHA,
    OBSTACLE_GREY,
    ROLE_COLOURS,
    CameraView,
    SnapshotError,
    TrackView,
    _ellipse_axes,
    guard_fov,
    label_blobs,
    render_snapshot,
)
from tests.conftest import free_port, write_minimal_site
from tests.services.procs import services, wait_for

# ---------------------------------------------------------------------------------------------
# The drawing
# ---------------------------------------------------------------------------------------------


def _grid(obstacle: bool = True) -> OccupancyGrid:
    occ = np.zeros((60, 80), bool)  # 8 m x 6 m at 0.1 m, origin (-1, 0)
    if obstacle:
        occ[20:40, 40:55] = True  # x 3.0..4.5, y 2.0..4.0
    return OccupancyGrid(occ, 0.1, (-1.0, 0.0))


def _tracks(guard_velocity: tuple[float, float] = (1.0, 0.0), k: int = 3, particles: int = 500,
            seed: int = 0) -> TrackView:
    rng = np.random.default_rng(seed)
    mean = np.array([[0.5, 3.0], [5.5, 1.0], [6.0, 5.0]] + [[1.0 + 0.6 * i, 0.8] for i in range(k - 3)])
    vel = np.array([guard_velocity, (0.0, 0.5), (-0.3, 0.0)] + [(0.2, 0.1)] * (k - 3))
    cov = np.tile(np.diag([0.04, 0.01]), (k, 1, 1))
    roles = ["guard", "intruder", "robot"] + ["unknown"] * (k - 3)
    scores: list[float | None] = [None, 0.81, None] + [0.2] * (k - 3)
    clouds = {i: mean[i] + rng.normal(0, 0.2, (particles, 2)) for i in range(k)}
    return TrackView(np.arange(k), mean, cov, vel, roles, scores, clouds)


def _frame(value: int = 128) -> np.ndarray:
    return np.full((480, 640, 3), value, np.uint8)


def _count_near(img_bgr: np.ndarray, rgb: Sequence[float], tol: int = 12) -> int:
    target = np.array([rgb[2], rgb[1], rgb[0]]) * 255
    return int(np.all(np.abs(img_bgr.astype(int) - target) <= tol, axis=2).sum())


def test_label_blobs_takes_the_nearest_track_within_max_d() -> None:
    means = np.array([[0.0, 0.0], [3.0, 0.0]])
    roles = ["guard", "intruder"]
    blobs = np.array([[0.5, 0.0], [2.2, 0.1], [1.5, 0.0], [10.0, 10.0], [np.nan, 1.0]])
    assert label_blobs(blobs, means, roles) == ["guard", "intruder", "unknown", "unknown", "unknown"]
    assert label_blobs(blobs, means, roles, max_d=1.6)[2] == "guard"
    assert label_blobs(blobs, np.zeros((0, 2)), []) == ["unknown"] * 5
    assert label_blobs(np.zeros((0, 2)), means, roles) == []
    with pytest.raises(SnapshotError, match="roles"):
        label_blobs(blobs, means, ["guard"])


def test_guard_fov_faces_the_velocity_and_handles_still_off_map_and_obstacle_guards() -> None:
    grid = _grid()
    seen = guard_fov(grid, np.array([0.5, 3.0]), np.array([1.0, 0.0]), fov_deg=180.0)
    assert seen is not None
    ahead = grid.world_to_cell(np.array([2.0, 3.0]))
    behind = grid.world_to_cell(np.array([-0.5, 3.0]))
    shadowed = grid.world_to_cell(np.array([6.5, 3.0]))  # behind the obstacle
    assert seen[ahead[0], ahead[1]] and not seen[behind[0], behind[1]]
    assert not seen[shadowed[0], shadowed[1]]
    facing_back = guard_fov(grid, np.array([0.5, 3.0]), np.array([-1.0, 0.0]))
    assert facing_back is not None and facing_back[behind[0], behind[1]]
    assert not facing_back[ahead[0], ahead[1]]
    assert guard_fov(grid, np.array([0.5, 3.0]), np.array([0.0, 0.01])) is None  # still
    assert guard_fov(grid, np.array([50.0, 3.0]), np.array([1.0, 0.0])) is None  # off the map
    inside = guard_fov(grid, np.array([3.05, 3.0]), np.array([-1.0, 0.0]))  # just in the wall
    assert inside is not None and inside.sum() > 100
    deep = guard_fov(grid, np.array([3.75, 3.0]), np.array([1.0, 0.0]))  # 0.75 m inside: snapped
    assert deep is not None and not deep[grid.occupied].any()


def test_ellipse_is_two_sigma_along_the_principal_axes() -> None:
    axes = _ellipse_axes(np.diag([0.04, 0.01]))
    assert axes is not None
    w, h, ang = axes
    assert w == pytest.approx(0.8) and h == pytest.approx(0.4) and ang % 180 == pytest.approx(0.0)
    c = np.array([[0.05, 0.04], [0.04, 0.05]])  # major axis along the diagonal, variances 0.09, 0.01
    axes = _ellipse_axes(c)
    assert axes is not None
    w, h, ang = axes
    assert w == pytest.approx(4 * 0.3) and h == pytest.approx(4 * 0.1) and ang % 180 == pytest.approx(45)
    assert _ellipse_axes(np.full((2, 2), np.nan)) is None


def test_render_snapshot_draws_roles_obstacles_and_the_guard_fov(tmp_path: Path) -> None:
    tracks = _tracks()
    bbox = np.array([[100, 100, 180, 300], [400, 120, 470, 320], [250, 50, 300, 100]], float)
    ground = np.array([[0.6, 3.1], [5.4, 1.2], [0.0, 0.0]])  # guard, intruder, nobody
    frames = {"cam0": CameraView(_frame(), bbox, ground), "cam1": CameraView(_frame(), bbox[:0], ground[:0])}
    out = render_snapshot(tmp_path / "a" / "snap.png", frames, _grid(), tracks, title="test")
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (650, 1300, 3)
    for role in ("guard", "intruder", "robot", "unknown"):
        assert _count_near(img, ROLE_COLOURS[role]) > 50, role
    dark = _count_near(img, (OBSTACLE_GREY,) * 3, tol=6)
    fov_tint = tuple(1 - FOV_ALPHA + FOV_ALPHA * c for c in ROLE_COLOURS["guard"])
    fov = _count_near(img, fov_tint, tol=6)

    still = render_snapshot(tmp_path / "still.png", frames, _grid(obstacle=False),
                            _tracks(guard_velocity=(0.0, 0.0)))
    img2 = cv2.imread(str(still))
    assert img2 is not None
    # the 1.5 m x 2 m obstacle covers thousands of pixels; the empty map only the legend's swatch
    assert dark > 4000 and _count_near(img2, (OBSTACLE_GREY,) * 3, tol=6) < dark / 5
    # a moving guard's FOV tints a large part of the map; a still guard has none drawn
    assert fov > 20000 and _count_near(img2, fov_tint, tol=6) < fov / 20


def test_render_snapshot_handles_no_cameras_no_tracks_and_bad_input(tmp_path: Path) -> None:
    out = render_snapshot(tmp_path / "empty.png", {}, _grid(), TrackView.empty(), dpi=50)
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (325, 650, 3)
    gray = CameraView(np.full((48, 64), 90, np.uint8), np.zeros((0, 4)), np.zeros((0, 2)))
    off_map = _tracks(k=4)
    off_map.mean[0] = (40.0, 40.0)  # a guard estimated off the map: no FOV, no failure
    render_snapshot(tmp_path / "gray.png", {"g": gray}, _grid(), off_map)
    with pytest.raises(SnapshotError, match="boxes"):
        CameraView(_frame(), np.zeros((2, 4)), np.zeros((1, 2)))
    with pytest.raises(SnapshotError, match="roles"):
        TrackView(np.arange(2), np.zeros((2, 2)), np.zeros((2, 2, 2)), np.zeros((2, 2)), ["guard"],
                  [None, None])
    with pytest.raises(SnapshotError, match="fov_deg"):
        render_snapshot(tmp_path / "x.png", {}, _grid(), TrackView.empty(), fov_deg=0)


def test_render_snapshot_is_quick(tmp_path: Path) -> None:
    tracks = _tracks(k=10, particles=500)
    rng = np.random.default_rng(3)
    texture = cv2.resize(rng.integers(60, 200, (60, 80, 3), dtype=np.uint8), (640, 480),
                         interpolation=cv2.INTER_CUBIC)
    bbox = np.array([[100, 100, 180, 300], [400, 120, 470, 320]], float)
    frames = {c: CameraView(texture, bbox, tracks.mean[:2]) for c in ("cam0", "cam1")}
    render_snapshot(tmp_path / "warm.png", frames, _grid(), tracks)  # imports, compiled kernels
    cpu = []
    for _ in range(3):
        t0 = time.process_time()
        render_snapshot(tmp_path / "q.png", frames, _grid(), tracks)
        cpu.append(time.process_time() - t0)
    assert min(cpu) < 1.0, cpu


# ---------------------------------------------------------------------------------------------
# The command against real processes
# ---------------------------------------------------------------------------------------------

W, H, FPS, STATIC, MOVING = 640, 480, 15.0, 40, 30


def _write_video(path: Path) -> None:
    rng = np.random.default_rng(7)
    coarse = rng.normal(0, 1, (H // 16, W // 16)).astype(np.float32)
    fine = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_CUBIC)
    base = 125 + 30 * fine / (np.abs(fine).max() + 1e-6)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), FPS, (W, H))
    assert writer.isOpened()
    for k in range(STATIC + MOVING):
        f = base + rng.normal(0, 2.0, base.shape).astype(np.float32)
        if k >= STATIC:
            x0 = 300 + 6 * (k - STATIC)
            f[100:220, x0:x0 + 60] = 30.0  # a dark person; feet at v=220 -> y ~ 2.2 m
        g = np.clip(np.rint(f), 0, 255).astype(np.uint8)
        writer.write(cv2.cvtColor(g, cv2.COLOR_GRAY2BGR))
    writer.release()


def _camera() -> dict:
    corners = [((0, 0), (0.0, 4.0)), ((W, 0), (5.0, 4.0)), ((W, H), (5.0, 0.0)), ((0, H), (0.0, 0.0))]
    return {
        "source": "cam0.avi", "fps": FPS, "pace": True, "loop": True, "image_size": [W, H],
        "ground_points": [{"pixel": list(p), "ground": list(g)} for p, g in corners],
        "background": {"train_frames": 20},
    }


def test_snapshot_command_draws_a_running_site(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "site"
    folder.mkdir()
    _write_video(folder / "cam0.avi")
    site_file = write_minimal_site(folder, free_port(), cameras={"cam0": _camera()})
    site = load_site(site_file)
    out = tmp_path / "out" / "snap.png"
    args = argparse.Namespace(site=site_file, out=out, timeout=3.0, scores_wait=1.0)
    specs = [("edge/cam0", ["edge", "--site", str(site_file), "--camera", "cam0"]),
             ("fusion/main", ["fusion", "--site", str(site_file), "--id", "main"])]
    seen_blob = threading.Event()

    def on_blobs(sample: zenoh.Sample) -> None:
        if len(decode(sample.payload.to_bytes(), BlobBatch)):
            seen_blob.set()

    with services(site_file, *specs, timeout=30.0) as procs, open_session(site.zenoh) as session:
        sub = session.declare_subscriber(keys.blobs(site.site, "cam0"), on_blobs)
        # the person walks in after STATIC frames; snapshot while it is in view
        assert wait_for(seen_blob.is_set, 15.0), procs["edge/cam0"].output[-2000:]
        sub.undeclare()
        capsys.readouterr()
        t0 = time.monotonic()
        code = snapshot_cmd.run(args)
        took = time.monotonic() - t0
        err = capsys.readouterr().err
        assert procs["edge/cam0"].p.poll() is None and procs["fusion/main"].p.poll() is None
    assert code == 0, err
    assert took < 3.0 + 1.0 + 2.0, took
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (650, 1300, 3)
    assert "camera cam0: frame seq" in err and f"{W}x{H}" in err, err
    assert "tracks:" in err and "confirmed" in err, err
    assert "missing scores" in err, err  # no scorer running: reported, drawn without
    # the camera panel shows the frame (textured grey), not an empty axes
    panel = img[180:480, 40:300].astype(int)
    assert panel.std() > 5 and math.isclose(panel.mean(), 125, abs_tol=40)

    # with the site down nothing answers: exit 1, no picture
    gone = tmp_path / "gone.png"
    code = snapshot_cmd.run(argparse.Namespace(site=site_file, out=gone, timeout=1.0, scores_wait=0.5))
    err = capsys.readouterr().err
    assert code == 1 and not gone.exists(), err

"""`darkpath replay --overlay FILE.mp4 --frames N --blobs-csv FILE` on a small recorded site."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from tests.conftest import ROOT, write_minimal_site

W, H, FPS = 320, 240, 10.0


def _video(path: Path, n: int = 80) -> None:
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.normal(0, 1, (30, 40)).astype(np.float32), (W, H)) * 15 + 130
    out = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), FPS, (W, H))
    for k in range(n):
        f = base + rng.normal(0, 1.5, base.shape)
        if k >= 45:
            x0 = 60 + 3 * (k - 45)
            f[90:200, x0:x0 + 30] = 30.0  # a dark person walking, feet on row 200
        out.write(cv2.cvtColor(np.clip(np.rint(f), 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    out.release()


def test_overlay_video_and_blobs_csv(tmp_path: Path) -> None:
    folder = tmp_path / "site"
    folder.mkdir()
    _video(folder / "cam0.avi")
    corners = [((0, 0), (0.0, 4.0)), ((W, 0), (5.0, 4.0)), ((W, H), (5.0, 0.0)),
               ((0, H), (0.0, 0.0))]
    cam = {"source": "cam0.avi", "fps": FPS, "image_size": [W, H],
           "ground_points": [{"pixel": list(p), "ground": list(g)} for p, g in corners],
           "background": {"train_frames": 20},
           "mask": {"ignore": [[[0, 0], [120, 0], [120, 16], [0, 16]]]}}
    site = write_minimal_site(folder, 7999, cameras={"cam0": cam})
    overlay, blobs = tmp_path / "o" / "overlay.mp4", tmp_path / "o" / "blobs.csv"
    r = subprocess.run([sys.executable, "-m", "darkpath", "replay", "--site", str(site),
                        "--out", str(tmp_path / "out"), "--overlay", str(overlay),
                        "--frames", "70", "--blobs-csv", str(blobs)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "70 frames" in r.stdout
    cap = cv2.VideoCapture(str(overlay))
    n = 0
    last = None
    while True:
        ok, f = cap.read()
        if not ok:
            break
        n, last = n + 1, f
    cap.release()
    assert n == 70
    assert last is not None and last.shape[1] == 480
    # the foreground is drawn red on the walking person (tile scaled 480/320)
    s = 480 / W
    person = last[int(150 * s):int(190 * s), int((60 + 3 * 24) * s):int((90 + 3 * 24) * s)]
    assert np.mean(person[..., 2].astype(int) - person[..., 1]) > 40
    with blobs.open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows and set(rows[0]) == {"t", "camera", "u", "v", "x", "y", "area_px", "area_m2",
                                     "flags"}
    # every detection is the person: after he appears, feet near row 200, below the mask
    assert all(float(row["t"]) >= 4.4 and abs(float(row["v"]) - 199.5) < 3 for row in rows)
    assert len(rows) >= 20


def test_frames_must_be_positive(tmp_path: Path) -> None:
    folder = tmp_path / "site"
    folder.mkdir()
    _video(folder / "cam0.avi", 5)
    corners = [((0, 0), (0.0, 4.0)), ((W, 0), (5.0, 4.0)), ((W, H), (5.0, 0.0)),
               ((0, H), (0.0, 0.0))]
    cam = {"source": "cam0.avi", "fps": FPS, "image_size": [W, H],
           "ground_points": [{"pixel": list(p), "ground": list(g)} for p, g in corners]}
    site = write_minimal_site(folder, 7998, cameras={"cam0": cam})
    r = subprocess.run([sys.executable, "-m", "darkpath", "replay", "--site", str(site),
                        "--out", str(tmp_path / "out"), "--frames", "0"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode != 0 and "--frames" in (r.stdout + r.stderr)

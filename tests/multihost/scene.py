"""A recorded scene for the several-host tests: a person walking to and fro under one camera,
written as a real MJPG video, and the site files each host gets."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from darkpath.scorer.grid import OccupancyGrid, save_map

W, H, FPS = 320, 240, 15.0
EMPTY = 12  # frames of empty floor the background trains on
WALK = 60  # frames of one walk across; the video walks there and back


def write_video(path: Path, seed: int = 0) -> Path:
    """EMPTY empty frames, then a dark person walking across and back, at FPS."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    base: np.ndarray = rng.normal(0, 1, (H // 8, W // 8)).astype(np.float32)
    base = cv2.resize(base, (W, H), interpolation=cv2.INTER_CUBIC)
    base = 125 + 30 * base / (np.abs(base).max() + 1e-6)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), FPS, (W, H))
    assert writer.isOpened(), "OpenCV cannot write MJPG here"
    for k in range(EMPTY + 2 * WALK):
        f = base + rng.normal(0, 2.0, base.shape).astype(np.float32)
        if k >= EMPTY:
            step = (k - EMPTY) if k < EMPTY + WALK else 2 * WALK - (k - EMPTY)
            x0 = 20 + 4 * step
            f[60:180, x0:x0 + 30] = 30.0
        g = np.clip(np.rint(f), 0, 255).astype(np.uint8)
        writer.write(cv2.cvtColor(g, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def camera(source: str, x0: float = 0.0) -> dict[str, Any]:
    """The camera section: a looping paced file over a 6.4 m x 4.8 m floor from x = ``x0``."""
    corners = [((0, 0), (x0, 4.8)), ((W, 0), (x0 + 6.4, 4.8)), ((W, H), (x0 + 6.4, 0.0)),
               ((0, H), (x0, 0.0))]
    return {
        "source": source, "fps": FPS, "pace": True, "loop": True, "image_size": [W, H],
        "ground_points": [{"pixel": list(p), "ground": list(g)} for p, g in corners],
        "background": {"train_frames": EMPTY - 2}, "blobs": {"min_area_px": 40},
        "foot": {"occluder_height_m": 0.0},
    }


def write_site(path: Path, site: str, connect: list[str], *, cameras: dict[str, Any] | None = None,
               with_map: bool = False, **zenoh: Any) -> Path:
    """A host's site file: the site, the router endpoint, and what this host runs."""
    data: dict[str, Any] = {"site": site, "zenoh": {"connect": connect, **zenoh},
                            "robot": {"enabled": False}}
    if with_map:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_map(OccupancyGrid(np.zeros((48, 170), bool), 0.1, (0.0, 0.0)), path.parent / "map.yaml")
        data["map"] = {"path": "map.yaml"}
    if cameras:
        data["cameras"] = cameras
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path

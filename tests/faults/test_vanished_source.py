"""A camera's looped video file vanishes under a running edge agent and comes back."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from darkpath.schemas import keys
from darkpath.schemas.config import load_site
from darkpath.schemas.models import ServiceStatus
from tests.faults.harness import Watch, client, secure_site
from tests.services.procs import services, wait_for

SITE = "t"


def write_video(path: Path, n: int = 45, fps: float = 15.0) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (160, 120))
    assert w.isOpened()
    rng = np.random.default_rng(0)
    for _ in range(n):
        w.write((100 + rng.integers(0, 5, (120, 160, 3))).astype(np.uint8))
    w.release()


def test_vanished_video_is_no_frames_then_plays_again(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "site", cameras=("c0",))
    video = tmp_path / "site" / "c0.avi"
    write_video(video)
    data = yaml.safe_load(site_file.read_text())
    data["cameras"]["c0"].update(source="c0.avi", loop=True, pace=True, speed=3.0)
    site_file.write_text(yaml.safe_dump(data))
    site = load_site(site_file)
    watch = Watch()
    argv = ["edge", "--site", str(site_file), "--camera", "c0", "--id", "c0"]
    with services(site_file, ("edge/c0", argv), timeout=90) as procs, client(site, "operator") as op:
        sub = op.declare_subscriber(keys.status(SITE, "edge", "c0"), watch.on("edge", ServiceStatus))

        def status() -> ServiceStatus | None:
            with watch.lock:
                return watch.last.get("edge")

        def frames() -> int:
            st = status()
            return int(st.info.get("frames") or 0) if st else 0

        assert wait_for(lambda: frames() > 10, 30), procs["edge/c0"].output[-2000:]
        backup = video.read_bytes()
        video.unlink()
        stalled = lambda: (st := status()) is not None and st.state.startswith("no frames")  # noqa: E731
        assert wait_for(stalled, 30), status()
        stalled_at = frames()
        time.sleep(2.0)
        assert frames() == stalled_at
        st = status()
        assert st is not None and st.state.startswith("no frames")
        video.write_bytes(backup)
        assert wait_for(lambda: frames() > stalled_at + 5, 30), status()
        st = status()
        assert st is not None and not st.state.startswith(("no frames", "ended")), st
        assert procs["edge/c0"].p.poll() is None
        sub.undeclare()

"""Frame sources on real files (a written video, a folder of PNGs) and a stalling stream."""

from __future__ import annotations

import logging
import re
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from darkpath.edge.sources import (
    ImageFolderSource,
    LiveSource,
    SourceError,
    VideoFileSource,
    open_source,
)


def _write_video(path: Path, n: int = 12, fps: float = 10.0) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (64, 48))
    assert w.isOpened()
    for i in range(n):
        w.write(np.full((48, 64, 3), 10 + 20 * i, np.uint8))
    w.release()


def _levels(frames: list) -> list[int]:
    return [round((float(f.image.mean()) - 10) / 20) for f in frames]


def test_video_file_times_from_header_and_override(tmp_path: Path) -> None:
    path = tmp_path / "cam.avi"
    _write_video(path)
    frames = list(open_source(path, "cam", start_time=100.0))
    assert [f.index for f in frames] == list(range(12))
    assert _levels(frames) == list(range(12))
    np.testing.assert_allclose([f.capture_time for f in frames], 100.0 + np.arange(12) / 10.0)
    src = open_source(path, "cam", fps=4.0)
    frames = list(src)
    np.testing.assert_allclose([f.capture_time for f in frames], np.arange(12) / 4.0)
    assert src.stats.frames == 12 and src.stats.state == "ended"


def test_video_file_loops_and_paces(tmp_path: Path) -> None:
    path = tmp_path / "cam.avi"
    _write_video(path, n=5)
    src = VideoFileSource(path, "cam", loop=True, fps=50.0, pace=True)
    t0 = time.monotonic()
    got = []
    for f in src:
        got.append(f)
        if len(got) == 12:
            src.close()
    elapsed = time.monotonic() - t0
    assert [f.index for f in got] == list(range(12))
    assert _levels(got) == [0, 1, 2, 3, 4] * 2 + [0, 1]
    assert src.stats.reopen_count == 2
    assert elapsed >= 11 / 50.0 * 0.9  # paced at 50 fps


def test_corrupt_video_frame_is_skipped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "cam.avi"
    _write_video(path, n=10)
    data = bytearray(path.read_bytes())
    starts = [m.start() for m in re.finditer(b"\xff\xd8\xff", bytes(data))]
    assert len(starts) == 10
    data[starts[4]:starts[5] - 8] = bytes(starts[5] - 8 - starts[4])  # wipe frame 4's JPEG
    path.write_bytes(bytes(data))
    src = open_source(path, "cam")
    frames = list(src)
    assert src.stats.corrupt_skipped == 1
    assert [f.index for f in frames] == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    assert _levels(frames) == [0, 1, 2, 3, 5, 6, 7, 8, 9]


def test_image_folder_natural_order_and_corrupt_files(tmp_path: Path) -> None:
    for i in (1, 2, 10, 3):
        cv2.imwrite(str(tmp_path / f"frame{i}.png"), np.full((8, 8, 3), 20 * i, np.uint8))
    (tmp_path / "frame4.png").write_bytes(b"not a png")
    (tmp_path / "notes.txt").write_text("ignored")
    src = open_source(tmp_path, "cam", fps=5.0)
    assert isinstance(src, ImageFolderSource)
    frames = list(src)
    assert [int(f.image[0, 0, 0]) for f in frames] == [20, 40, 60, 200]
    assert [f.index for f in frames] == [0, 1, 2, 4]
    np.testing.assert_allclose([f.capture_time for f in frames], [0, 0.2, 0.4, 0.8])
    assert src.stats.corrupt_skipped == 1


class _FakeCapture:
    """Delivers ``n`` frames, then reads fail (a stream that stops)."""

    def __init__(self, n: int, opened: bool = True) -> None:
        self.n, self.opened, self.released = n, opened, False

    def isOpened(self) -> bool:
        return self.opened

    def read(self) -> tuple[bool, np.ndarray | None]:
        return self.retrieve() if self.grab() else (False, None)

    def grab(self) -> bool:
        if self.n <= 0:
            return False
        self.n -= 1
        return True

    def retrieve(self) -> tuple[bool, np.ndarray | None]:
        return True, np.zeros((4, 4, 3), np.uint8)

    def get(self, prop: int) -> float:
        return 25.0

    def release(self) -> None:
        self.released = True


def test_stalled_stream_is_reopened_with_backoff(caplog: pytest.LogCaptureFixture) -> None:
    clock = [0.0]
    sleeps: list[float] = []

    def sleep(s: float) -> None:
        sleeps.append(s)
        clock[0] += s

    caps = iter([_FakeCapture(3), _FakeCapture(0, opened=False), _FakeCapture(0, opened=False),
                 _FakeCapture(2)])
    src = LiveSource("rtsp://cam.local/stream", "gate", opener=lambda _t: next(caps),
                     stall_timeout_s=1.0, backoff_initial_s=0.5, monotonic=lambda: clock[0],
                     sleep=sleep, clock=lambda: 1000.0 + clock[0])
    got = []
    with caplog.at_level(logging.WARNING, logger="darkpath.edge.sources"):
        for f in src:
            got.append(f)
            if len(got) == 5:
                break
    assert [f.index for f in got] == list(range(5))
    assert src.stats.reopen_count == 3
    assert src.stats.state == "running" and src.stats.stalled_s == 0.0
    backoffs = [s for s in sleeps if s >= 0.5]
    assert backoffs == [0.5, 1.0, 2.0]  # exponential
    assert any(re.search(r"no frames from gate for \d+ s", r.getMessage())
               for r in caplog.records)
    assert got[3].capture_time > got[2].capture_time  # wall clock for live sources


def test_live_frames_are_stamped_when_grabbed_not_after_decoding() -> None:
    clock = [1000.0]
    grabbed: list[float] = []

    class SlowDecode(_FakeCapture):
        def grab(self) -> bool:
            grabbed.append(clock[0])
            return super().grab()

        def retrieve(self) -> tuple[bool, np.ndarray | None]:
            clock[0] += 0.08  # a slow decode
            return super().retrieve()

    src = LiveSource("rtsp://cam.local/stream", "gate", opener=lambda _t: SlowDecode(3),
                     clock=lambda: clock[0], monotonic=lambda: clock[0], max_reopens=0,
                     stall_timeout_s=0.5, sleep=lambda s: clock.__setitem__(0, clock[0] + s))
    got = [f.capture_time for f in src]
    assert got == grabbed[:3] and got[1] - got[0] == pytest.approx(0.08)


def test_open_source_errors() -> None:
    with pytest.raises(SourceError, match="not a URL"):
        open_source("/nonexistent/cam.avi", "cam")
    assert isinstance(open_source("/dev/video3", "cam"), LiveSource)
    assert isinstance(open_source("rtsp://x/y", "cam"), LiveSource)
    with pytest.raises(SourceError, match="fps must be > 0"):
        open_source("rtsp://x/y", "cam", fps=0)


def test_vanished_looped_file_is_retried_until_it_is_back(tmp_path: Path) -> None:
    """A looped file that disappears is "stalled" (no frames), retried with backoff, and plays
    again once it is back; it never ends."""
    path = tmp_path / "cam.avi"
    _write_video(path, n=5)
    backup = path.read_bytes()
    waits: list[float] = []
    src = VideoFileSource(path, "cam", loop=True, fps=50.0, backoff_initial_s=0.01)

    def sleep(s: float) -> None:
        waits.append(s)
        assert src.stats.state == "stalled"
        if len(waits) == 4:
            path.write_bytes(backup)  # the file is back

    src.sleep = sleep
    got = []
    for f in src:
        got.append(f)
        if len(got) == 5:
            path.unlink()
        if len(got) == 8:
            src.close()
    assert [f.index for f in got] == list(range(8)) and _levels(got) == [0, 1, 2, 3, 4, 0, 1, 2]
    assert waits == [0.01, 0.02, 0.04, 0.08], "exponential backoff while the file is gone"
    assert src.stats.state == "closed"


def test_file_played_once_ends(tmp_path: Path) -> None:
    path = tmp_path / "cam.avi"
    _write_video(path, n=3)
    src = VideoFileSource(path, "cam", loop=False)
    assert len(list(src)) == 3 and src.stats.state == "ended"

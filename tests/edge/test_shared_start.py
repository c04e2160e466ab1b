"""File sources replayed in step on several hosts: a shared wall-clock start time."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from darkpath.edge.sources import ImageFolderSource

FPS = 10.0


def folder(tmp_path: Path, n: int = 20) -> Path:
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(n):
        cv2.imwrite(str(d / f"f{i}.png"), np.full((8, 8, 3), i, np.uint8))
    return d


class Clock:
    """A wall clock that sleeping advances; records when each frame was handed out."""

    def __init__(self, t0: float) -> None:
        self.t = t0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += max(s, 0.0)


def play(path: Path, created_at: float, start_at: float,
         work_s: float = 0.0) -> list[tuple[int, float, float]]:
    """(index, capture time, wall time handed out) of every frame of a paced source made at
    ``created_at``; ``work_s`` of processing per frame."""
    clock = Clock(created_at)
    src = ImageFolderSource(path, "cam", fps=FPS, pace=True, start_time=100.0, start_at=start_at,
                            clock=clock, sleep=clock.sleep)
    out = []
    for f in src:
        out.append((f.index, f.capture_time, clock.t))
        clock.t += work_s
    return out


def test_two_hosts_started_apart_play_each_frame_at_the_same_moment(tmp_path: Path) -> None:
    d = folder(tmp_path)
    start = 1_800_000_000.0
    a = play(d, created_at=start - 3.0, start_at=start)
    b = play(d, created_at=start - 0.1, start_at=start, work_s=0.02)
    assert [f[0] for f in a] == [f[0] for f in b] == list(range(20))
    for (i, ta, wa), (_, tb, wb) in zip(a, b, strict=True):
        assert ta == tb == 100.0 + i / FPS  # the recording's time base, not the host's start
        assert abs(wa - (start + i / FPS)) < 1e-6 and abs(wb - wa) < 1e-6


def test_a_late_or_restarted_host_joins_in_step(tmp_path: Path) -> None:
    d = folder(tmp_path)
    start = 1_800_000_000.0
    late = play(d, created_at=start + 0.95, start_at=start)
    assert late[0][0] == 5  # frames 0..4 were due more than BEHIND_SKIP_S (0.5 s) ago
    caught_up = [(i, w) for i, _, w in late if w > start + 0.95 + 1e-9]
    assert caught_up[0][0] == 10  # 5..9 at once (catching up), then each when due
    assert all(abs(w - (start + i / FPS)) < 1e-6 for i, w in caught_up)


def test_an_edge_that_falls_behind_processes_every_frame_and_says_how_late(tmp_path: Path) -> None:
    d = folder(tmp_path)
    start = 1_800_000_000.0
    clock = Clock(start)
    src = ImageFolderSource(d, "cam", fps=FPS, pace=True, start_time=100.0, start_at=start,
                            clock=clock, sleep=clock.sleep)
    slow = []
    for f in src:  # 3 frames of work per frame
        slow.append((f.index, f.capture_time, clock.t))
        clock.t += 0.3
    assert [i for i, _, _ in slow] == list(range(20)) and src.stats.behind_skipped == 0
    assert all(t == 100.0 + i / FPS for i, t, _ in slow), "stamped with the recording's time"
    assert src.stats.behind_s == pytest.approx(19 * 0.2)  # handed out 0.2 s later per frame
    assert src.stats.max_behind_s == src.stats.behind_s

"""Frame sources through OpenCV: video files, RTSP/HTTP streams, V4L2 devices, image folders.

Every source iterates ``Frame(index, capture_time, image)``. Capture time is
``start_time + index / fps`` for files and folders (fps: the argument, else the video header,
else 15) and, for live sources, the host's wall clock when the frame was grabbed (before it is
decoded, so a slow decode does not shift it). Paced files play frame ``index`` at
``index / fps / speed`` after their first; with a shared ``start_at`` (a wall-clock time) after
``start_at`` on every host, so several hosts replay a recording in step, and an edge that starts
late (or restarts) skips the frames due more than half a second before its first and joins in
step. Once playing, a file never skips a frame: a recording stands in for a camera to get the
same answer on every run, and a frame the edge has not processed yet is not lost (a file is not
a sensor that overwrites it), so a paced file that falls behind hands out the next frames at
once, catching up, and reports by how much it is behind (``stats.behind_s``, the largest in
``max_behind_s``, logged once past ``BEHIND_LOG_S``); its capture times stay the recording's, so
fusion knows the batches are late. Corrupt or empty frames are skipped and counted. A live
source that stops delivering is reopened with exponential backoff and logged as "no frames from
<camera> for N s"; ``stats`` exposes the counters and state for the service.
"""

from __future__ import annotations

import logging
import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple, Protocol, TypeGuard

import cv2
import numpy as np

log = logging.getLogger(__name__)

DEFAULT_FPS = 15.0
BEHIND_SKIP_S = 0.5  # joining a shared start: frames due longer ago than this are skipped
BEHIND_LOG_S = 1.0  # a paced file this far behind its pace is logged (once)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")
SourceState = Literal["opening", "running", "stalled", "ended", "closed"]


class SourceError(ValueError):
    """A source that cannot be opened or is misconfigured; the message names it."""


class Frame(NamedTuple):
    index: int  # type: ignore[assignment]  # the frame number; shadows the method tuple.index
    capture_time: float
    image: np.ndarray


@dataclass
class SourceStats:
    """Counters shown in the service status."""

    frames: int = 0
    corrupt_skipped: int = 0
    reopen_count: int = 0
    stalled_s: float = 0.0
    state: SourceState = "opening"
    fps: float = DEFAULT_FPS
    behind_skipped: int = 0  # frames skipped when joining a shared start late
    behind_s: float = 0.0  # how late a paced file handed out its last frame
    max_behind_s: float = 0.0


class Capture(Protocol):
    def isOpened(self) -> bool: ...
    def read(self) -> tuple[bool, np.ndarray | None]: ...
    def grab(self) -> bool: ...
    def retrieve(self) -> tuple[bool, np.ndarray | None]: ...
    def release(self) -> None: ...
    def get(self, prop: int) -> float: ...


Opener = Callable[[Any], Capture]


def _good(img: np.ndarray | None, expect_shape: tuple[int, ...] | None) -> TypeGuard[np.ndarray]:
    if img is None or not isinstance(img, np.ndarray) or img.size == 0 or img.dtype != np.uint8:
        return False
    return expect_shape is None or img.shape == expect_shape


def _natural_key(p: Path) -> list[Any]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


class FrameSource:
    """Base: iteration, pacing, stats. Subclasses implement ``_frames()``."""

    live = False

    def __init__(self, camera: str, *, fps: float | None = None, pace: bool = False,
                 speed: float = 1.0,
                 start_time: float = 0.0, clock: Callable[[], float] = time.time,
                 sleep: Callable[[float], None] = time.sleep,
                 start_at: float | None = None) -> None:
        if fps is not None and fps <= 0:
            raise SourceError(f"{camera}: fps must be > 0, got {fps}")
        self.camera = camera
        self.fps_override = fps
        self.pace = pace
        if not speed > 0:
            raise SourceError(f"{camera}: playback speed must be > 0, got {speed}")
        self.speed = float(speed)
        self.start_time = float(start_time)
        self.clock = clock
        self.sleep = sleep
        self.stats = SourceStats()
        self._closed = False
        self.start_at = start_at

    def __iter__(self) -> Iterator[Frame]:
        t_wall0: float | None = None
        for index, t, img in self._frames():
            if self._closed:
                break
            if self.pace and not self.live and self.start_at is not None:
                if not self._in_step(t):
                    continue
            elif self.pace and not self.live:
                now = time.monotonic()
                if t_wall0 is None:
                    t_wall0 = now - (t - self.start_time) / self.speed
                self._wait(t_wall0 + (t - self.start_time) / self.speed - now)
            self.stats.frames += 1
            yield Frame(index, t, img)
        if self.stats.state != "closed":
            self.stats.state = "ended"

    def _frames(self) -> Iterator[tuple[int, float, np.ndarray]]:
        raise NotImplementedError

    def _in_step(self, t: float) -> bool:
        """Wait for the wall-clock moment the frame of capture time ``t`` is due after the
        shared ``start_at``; before the first frame, False (skip it) when it was due more than
        BEHIND_SKIP_S ago (joining late); after it, never (a lag is caught up by not waiting)."""
        assert self.start_at is not None
        delay = self.start_at + (t - self.start_time) / self.speed - self.clock()
        if self.stats.frames == 0 and -delay > BEHIND_SKIP_S:
            self.stats.behind_skipped += 1
            return False
        self._wait(delay)
        return True

    def _wait(self, delay: float) -> None:
        """Sleep until a paced frame is due in ``delay`` seconds; a negative delay is how far
        behind the source is."""
        st = self.stats
        if delay > 0:
            st.behind_s = 0.0
            self.sleep(delay)
            return
        st.behind_s = -delay
        if st.behind_s > BEHIND_LOG_S >= st.max_behind_s:
            log.warning("%s: %.1f s behind the recording's pace: every frame is still processed "
                        "and stamped with its recording time (fusion sees them late)",
                        self.camera, st.behind_s)
        st.max_behind_s = max(st.max_behind_s, st.behind_s)

    def close(self) -> None:
        self._closed = True
        self.stats.state = "closed"

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoFileSource(FrameSource):
    """A video file, optionally paced at its frame rate and looped (indices keep counting)."""

    def __init__(self, path: str | os.PathLike[str], camera: str = "camera", *,
                 loop: bool = False, max_bad_run: int = 30, opener: Opener = cv2.VideoCapture,
                 backoff_initial_s: float = 0.5, backoff_max_s: float = 10.0, **kw: Any) -> None:
        super().__init__(camera, **kw)
        self.path = str(path)
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        if not Path(self.path).is_file():
            raise SourceError(f"{camera}: video file {self.path} does not exist")
        self.loop = loop
        self.max_bad_run = max_bad_run
        self.opener = opener
        cap = opener(self.path)
        if not cap.isOpened():
            raise SourceError(f"{camera}: OpenCV cannot open video file {self.path}")
        header = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        cap.release()
        self.stats.fps = self.fps_override or (header if 0 < header < 1000 else DEFAULT_FPS)

    def _frames(self) -> Iterator[tuple[int, float, np.ndarray]]:
        """A looped file that vanishes or empties is retried with backoff ("stalled": no
        frames) until it is back; only a file played once ends."""
        index = 0
        shape: tuple[int, ...] | None = None
        fps = self.stats.fps
        backoff = self.backoff_initial_s
        last_frame = time.monotonic()
        while True:
            cap = self.opener(self.path)
            if not cap.isOpened():
                cap.release()
                if not self.loop or self._closed:
                    return
                backoff = self._stall(backoff, last_frame)
                continue
            self.stats.state = "running"
            n_total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            pos, bad_run, got_any = 0, 0, False
            try:
                while not self._closed:
                    ok, img = cap.read()
                    if not ok and (n_total <= 0 or pos >= n_total - 1 or bad_run >= self.max_bad_run):
                        break
                    pos += 1
                    if not ok or not _good(img, shape):
                        self.stats.corrupt_skipped += 1
                        bad_run += 1
                        index += 1  # the slot of the lost frame keeps the time base
                        continue
                    bad_run = 0
                    got_any = True
                    shape = img.shape
                    last_frame = time.monotonic()
                    yield index, self.start_time + index / fps, img
                    index += 1
            finally:
                cap.release()
            if not self.loop or self._closed:
                return
            if got_any:
                backoff = self.backoff_initial_s
                self.stats.reopen_count += 1
            else:
                backoff = self._stall(backoff, last_frame)

    def _stall(self, backoff: float, last_frame: float) -> float:
        """Wait ``backoff`` seconds as "stalled"; returns the next wait."""
        self.stats.state = "stalled"
        self.stats.stalled_s = time.monotonic() - last_frame
        self.stats.reopen_count += 1
        log.warning("%s: no frames from %s for %.0f s; retrying in %.1f s", self.camera, self.path,
                    self.stats.stalled_s, backoff)
        self.sleep(backoff)
        return min(backoff * 2.0, self.backoff_max_s)


class ImageFolderSource(FrameSource):
    """Images of a folder in natural order (frame2 before frame10); unreadable ones skipped."""

    def __init__(self, folder: str | os.PathLike[str], camera: str = "camera", *,
                 loop: bool = False, **kw: Any) -> None:
        super().__init__(camera, **kw)
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"{camera}: image folder {self.folder} does not exist")
        self.files = sorted((p for p in self.folder.iterdir()
                             if p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)
        if not self.files:
            raise SourceError(f"{camera}: no images ({', '.join(IMAGE_SUFFIXES)}) in "
                              f"{self.folder}")
        self.loop = loop
        self.stats.fps = self.fps_override or DEFAULT_FPS

    def _frames(self) -> Iterator[tuple[int, float, np.ndarray]]:
        index = 0
        shape: tuple[int, ...] | None = None
        self.stats.state = "running"
        while True:
            for p in self.files:
                if self._closed:
                    return
                img = cv2.imread(str(p), cv2.IMREAD_COLOR)
                if not _good(img, shape):
                    self.stats.corrupt_skipped += 1
                    log.warning("%s: skipping unreadable or mis-sized image %s", self.camera, p)
                    index += 1
                    continue
                shape = img.shape
                yield index, self.start_time + index / self.stats.fps, img
                index += 1
            if not self.loop:
                return
            self.stats.reopen_count += 1


class LiveSource(FrameSource):
    """RTSP/HTTP stream or V4L2 device; reopened with exponential backoff when it stalls."""

    live = True

    def __init__(self, target: str | int, camera: str = "camera", *,
                 stall_timeout_s: float = 2.0, backoff_initial_s: float = 0.5,
                 backoff_max_s: float = 30.0, max_reopens: int | None = None,
                 opener: Opener | None = None, monotonic: Callable[[], float] = time.monotonic,
                 **kw: Any) -> None:
        super().__init__(camera, **kw)
        self.target = target
        self.stall_timeout_s = stall_timeout_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.max_reopens = max_reopens
        self.opener = opener or self._default_open
        self.monotonic = monotonic

    @staticmethod
    def _default_open(target: str | int) -> Capture:
        if isinstance(target, int):
            return cv2.VideoCapture(target, cv2.CAP_V4L2)
        return cv2.VideoCapture(target)

    def _frames(self) -> Iterator[tuple[int, float, np.ndarray]]:
        index = 0
        shape: tuple[int, ...] | None = None
        backoff = self.backoff_initial_s
        last_frame = self.monotonic()
        reported = 0.0
        cap: Capture | None = None
        try:
            while not self._closed:
                if cap is None:
                    cap = self.opener(self.target)
                    if not cap.isOpened():
                        cap.release()
                        cap = None
                        self.stats.state = "stalled"
                        self.stats.stalled_s = self.monotonic() - last_frame
                        reported = self._report(reported)
                        if self._give_up():
                            return
                        self.sleep(backoff)
                        backoff = min(backoff * 2.0, self.backoff_max_s)
                        self.stats.reopen_count += 1
                        continue
                    if self.stats.state == "opening":
                        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
                        self.stats.fps = self.fps_override or (fps if 0 < fps < 1000
                                                               else DEFAULT_FPS)
                ok, img = cap.grab(), None
                grabbed = self.clock()  # the capture time: decoding may take a while
                if ok:
                    ok, img = cap.retrieve()
                now = self.monotonic()
                if ok and _good(img, shape):
                    shape = img.shape
                    self.stats.state = "running"
                    self.stats.stalled_s = 0.0
                    last_frame, reported, backoff = now, 0.0, self.backoff_initial_s
                    yield index, grabbed, img
                    index += 1
                    continue
                if ok:  # a frame arrived but is empty or mis-sized: corrupt
                    self.stats.corrupt_skipped += 1
                self.stats.stalled_s = now - last_frame
                if self.stats.stalled_s >= self.stall_timeout_s:
                    self.stats.state = "stalled"
                    reported = self._report(reported)
                    cap.release()
                    cap = None
                    if self._give_up():
                        return
                    self.sleep(backoff)
                    backoff = min(backoff * 2.0, self.backoff_max_s)
                    self.stats.reopen_count += 1
                elif not ok:
                    self.sleep(0.01)
        finally:
            if cap is not None:
                cap.release()

    def _report(self, reported: float) -> float:
        s = self.stats.stalled_s
        if s >= max(reported * 2.0, self.stall_timeout_s) or reported == 0.0:
            log.warning("no frames from %s for %.0f s", self.camera, s)
            return max(s, 1e-9)
        return reported

    def _give_up(self) -> bool:
        return self.max_reopens is not None and self.stats.reopen_count >= self.max_reopens


def open_source(source: str | int | os.PathLike[str], camera: str = "camera", *,
                fps: float | None = None, pace: bool = False, loop: bool = False,
                start_time: float = 0.0, **kw: Any) -> FrameSource:
    """The source for a site-YAML ``source`` string: URL, /dev/videoN or index, file, folder."""
    if isinstance(source, int) or (isinstance(source, str) and source.isdigit()):
        return LiveSource(int(source), camera, fps=fps, **kw)
    s = str(source)
    if "://" in s:
        return LiveSource(s, camera, fps=fps, **kw)
    m = re.fullmatch(r"/dev/video(\d+)", s)
    if m:
        return LiveSource(int(m.group(1)), camera, fps=fps, **kw)
    p = Path(s)
    if p.is_dir():
        return ImageFolderSource(p, camera, fps=fps, pace=pace, loop=loop,
                                 start_time=start_time, **kw)
    if p.is_file():
        return VideoFileSource(p, camera, fps=fps, pace=pace, loop=loop,
                               start_time=start_time, **kw)
    raise SourceError(f"{camera}: source {s!r} is not a URL, a /dev/video device, "
                      "an existing video file or an image folder")

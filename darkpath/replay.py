"""Recorded footage through the same edge, fusion and scorer cores, as fast as possible.

Deterministic: frames of every camera are merged in capture-time order (from the video's frame
rate, or the site's ``fps`` override), each goes through its camera's EdgePipeline, the
tracker cycles once the frames of a capture time are in, at that time (the fusion service
cycles on every arrival too), and the online scorer sees every cycle's track set through the
scorer service's own path (scorer.feed: rate limit, fresh confirmed tracks, robot match),
exactly as the services do over Zenoh.
"""

from __future__ import annotations

import csv
import heapq
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from darkpath.edge.configure import edge_params
from darkpath.edge.pipeline import BlobArrays, EdgePipeline
from darkpath.edge.sources import Frame, open_source
from darkpath.fusion.configure import tracker_from_site
from darkpath.fusion.tracker import TrackTable
from darkpath.fusion.wire import track_set
from darkpath.schemas.config import SiteConfig
from darkpath.scorer.configure import online_scorer, site_grid_and_visibility
from darkpath.scorer.feed import TrackFeed
from darkpath.scorer.online import AlertEvent, OnlineScorer, alert_message
from darkpath.trackscsv import HEADER, FrameRows

Progress = Callable[[float, str], None]
FrameHook = Callable[[float, str, np.ndarray, EdgePipeline, BlobArrays], None]


@dataclass
class ReplayResult:
    out_dir: Path
    frames: int
    cycles: int
    duration_s: float
    wall_s: float
    scores: list[dict] = field(default_factory=list)
    alerts: list[dict] = field(default_factory=list)
    intercepts: list[dict] = field(default_factory=list)

    @property
    def tracks_csv(self) -> Path:
        return self.out_dir / "tracks.csv"


def _frames(name: str, source: Iterator[Frame]) -> Iterator[tuple[float, str, Frame]]:
    for f in source:
        yield f.capture_time, name, f


def _event_row(ev: AlertEvent, scorer: OnlineScorer) -> dict:
    st = scorer.tracks.get(ev.track_id)
    return {"t": ev.t, "track_id": ev.track_id, "state": ev.kind, "covert_score": ev.score,
            "position": None if st is None else [float(st.xy[0]), float(st.xy[1])],
            "reason": ev.reason, "evidence": _clean(ev.metrics), "contributions": ev.contributions,
            "message": alert_message(ev)}


def _clean(metrics: dict) -> dict:
    return {k: (None if v is None or not np.isfinite(v) else float(v)) for k, v in metrics.items()}


class SiteReplay:
    """A whole site in one process; ``step_cycle`` hooks let callers watch (the demo)."""

    def __init__(self, site: SiteConfig, progress: Progress | None = None) -> None:
        self.site = site
        self.progress = progress
        self.pipelines = {n: EdgePipeline(edge_params(c, site)) for n, c in site.cameras.items()}
        self.tracker = tracker_from_site(site)
        vis_progress = (lambda f: progress(f, "visibility map")) if progress else None
        grid, vis = site_grid_and_visibility(site, vis_progress)
        self.scorer = online_scorer(site, grid, vis)
        self.feed = TrackFeed(self.scorer, site.scorer.update_hz)
        self.last_frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.final: dict[int, dict] = {}

    def run(self, out_dir: Path, on_cycle: Callable[[float, TrackTable], None] | None = None,
            on_frame: FrameHook | None = None, max_frames: int | None = None) -> ReplayResult:
        out_dir.mkdir(parents=True, exist_ok=True)
        site = self.site
        t_wall = time.perf_counter()
        sources = {n: open_source(c.source, n, fps=c.fps, pace=False, loop=False, start_time=c.start_time)
                   for n, c in site.cameras.items()}
        total = sum(_frame_count(c.source) for c in site.cameras.values()) or 1
        merged = heapq.merge(*(_frames(n, iter(s)) for n, s in sources.items()), key=lambda x: (x[0], x[1]))
        intercept_period = 1.0 / site.scorer.publish_hz
        seqs = dict.fromkeys(sources, 0)
        next_intercept = -np.inf
        frames = cycles = 0
        t_first = t_last = 0.0
        alerts: list[dict] = []
        intercepts: list[dict] = []
        with (out_dir / "tracks.csv").open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(HEADER)
            frame_rows = FrameRows()

            def cycle(now: float) -> None:
                nonlocal cycles, next_intercept
                table = self.tracker.cycle(now)
                cycles += 1
                events = self.feed.push(track_set(site.site, cycles, table))  # as the service
                if events is None:
                    write_rows(now, table)
                    return
                for row in self.scorer.state():
                    self.final[row["track_id"]] = row
                for ev in events:
                    alerts.append(_event_row(ev, self.scorer))
                    if ev.kind == "raised" and ev.intercept is not None:
                        intercepts.append(self._intercept(now, ev.track_id, ev.intercept, ev.score))
                if now >= next_intercept:
                    next_intercept = now + intercept_period
                    for tid, last_t, xy, score in self.scorer.alerted_targets(now):
                        intercepts.append(self._intercept(last_t, tid, xy, score))
                write_rows(now, table)
                if on_cycle is not None:
                    on_cycle(now, table)

            def write_rows(now: float, table: TrackTable) -> None:
                for t, tid, x, y in frame_rows.past(table.past):  # before the track's first row
                    st = self.scorer.tracks.get(tid)
                    writer.writerow([f"{t:.3f}", tid, f"{x:.3f}", f"{y:.3f}",
                                     st.role if st is not None else "unknown"])
                for t, tid, x, y in frame_rows.rows(table.ids, table.mean, table.last_update,
                                                    table.reported()):
                    st = self.scorer.tracks.get(tid)
                    writer.writerow([f"{t:.3f}", tid, f"{x:.3f}", f"{y:.3f}",
                                     st.role if st is not None else "unknown"])

            for t, name, frame in merged:
                if frames == 0:
                    t_first = t
                elif round(t, 3) > round(t_last, 3):  # one cycle per capture time (as written)
                    cycle(t_last)
                cam = site.cameras[name]
                img = frame.image
                if (img.shape[1], img.shape[0]) != tuple(cam.image_size):
                    img = cv2.resize(img, tuple(cam.image_size), interpolation=cv2.INTER_AREA)
                blobs = self.pipelines[name].process(img)
                self.tracker.push(name, seqs[name], t, blobs.ground_xy, blobs.marker, blobs.foot_hidden,
                                  ground_cov=blobs.ground_cov, bbox=blobs.bbox)
                self.last_frames[name] = (img, blobs.bbox)
                if on_frame is not None:
                    on_frame(t, name, img, self.pipelines[name], blobs)
                seqs[name] += 1
                frames += 1
                t_last = t
                if max_frames is not None and frames >= max_frames:
                    break
                if self.progress is not None and frames % 100 == 0:
                    self.progress(frames / total, "frames")
            if frames:
                p = self.tracker.params
                cycle(t_last)
                cycle(t_last + 2 * p.frame_s + p.feeder.max_wait_s)
        for s in sources.values():
            s.close()
        result = ReplayResult(out_dir, frames, cycles, t_last - t_first, time.perf_counter() - t_wall,
                              sorted(self.final.values(), key=lambda r: r["track_id"]), alerts, intercepts)
        _write_outputs(result)
        return result

    def _intercept(self, t: float, tid: int, xy: tuple[float, float], score: float) -> dict:
        ahead = self.site.scorer.intercept_lookahead_s
        return {"t": t, "t_target": t + ahead, "track_id": tid, "x": xy[0], "y": xy[1],
                "covert_score": float(score)}


def _frame_count(source: str) -> int:
    p = Path(source)
    if p.is_dir():
        return sum(1 for _ in p.iterdir())
    if p.is_file():
        cap = cv2.VideoCapture(str(p))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        return max(n, 0)
    return 0


def _write_outputs(r: ReplayResult) -> None:
    scores = [dict(row, metrics=_clean(row["metrics"])) for row in r.scores]
    (r.out_dir / "scores.json").write_text(json.dumps(scores, indent=2))
    with (r.out_dir / "alerts.jsonl").open("w") as fh:
        for a in r.alerts:
            fh.write(json.dumps(a) + "\n")
    with (r.out_dir / "intercepts.jsonl").open("w") as fh:
        for i in r.intercepts:
            fh.write(json.dumps(i) + "\n")


def replay_site(site: SiteConfig, out_dir: Path, progress: Progress | None = None,
                on_cycle: Callable[[float, TrackTable], None] | None = None,
                on_frame: FrameHook | None = None, max_frames: int | None = None) -> ReplayResult:
    return SiteReplay(site, progress).run(out_dir, on_cycle, on_frame, max_frames)

"""`darkpath snapshot --site S --out F.png`: the paper's figure 3 from a running site.

Queries each camera's latest frame (``darkpath/<site>/edge/<camera>/frame``) and the tracks
with their particles (``darkpath/<site>/tracks/**?particles=1``), listens to
``darkpath/<site>/scores`` briefly for roles and covert scores, and draws them over the site
map (darkpath.snapshot.render_snapshot). A piece that does not answer is reported on stderr
and left out; the exit code is 1 only when nothing answered at all.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import zenoh

from darkpath.bus.session import open_session
from darkpath.common import CommandError, add_site_argument, site_or_exit
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import EdgeFrame, ScoreSet, TrackQueryReply, TrackScore
from darkpath.schemas.tracks import TRACK_CONFIRMED
from darkpath.snapshot import CameraView, TrackView, render_snapshot

SCORES_WAIT_S = 1.5


@dataclass
class Gathered:
    """What a running site answered: frames by camera, confirmed tracks, and notes."""

    frames: dict[str, CameraView] = field(default_factory=dict)
    tracks: TrackView = field(default_factory=TrackView.empty)
    tracks_t: float | None = None
    answered: list[str] = field(default_factory=list)  # "camera cam0", "tracks", "scores"
    missing: list[str] = field(default_factory=list)  # one line per piece that did not answer

    @property
    def anything(self) -> bool:
        return bool(self.answered)


def _replies(handler) -> tuple[list[bytes], list[str]]:
    """Collect (ok payloads, error texts) of one pending query."""
    ok, err = [], []
    for reply in handler:
        if reply.ok is not None:
            ok.append(reply.ok.payload.to_bytes())
        else:
            err.append(reply.err.payload.to_bytes().decode("utf-8", "replace"))
    return ok, err


def _camera_view(raw: bytes) -> tuple[CameraView, EdgeFrame]:
    frame = decode(raw, EdgeFrame)
    img = cv2.imdecode(np.frombuffer(frame.jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DecodeError("the frame's JPEG does not decode")
    return CameraView(img, frame.bbox, frame.ground_xy, t=frame.t), frame


def _track_view(reply: TrackQueryReply, scores: dict[int, TrackScore]) -> TrackView:
    ts = reply.tracks.select(reply.tracks.status == TRACK_CONFIRMED)
    ids = ts.ids.tolist()
    roles: list[str] = [scores[i].role if i in scores else "unknown" for i in ids]
    covert = [scores[i].covert_score if i in scores else None for i in ids]
    particles = {i: reply.particles[i] for i in ids if i in reply.particles}
    return TrackView(ts.ids, ts.mean, ts.cov, ts.velocity, roles, covert, particles)


def gather(
    session: zenoh.Session,
    site: SiteConfig,
    timeout: float = 3.0,
    scores_wait: float = SCORES_WAIT_S,
    report: Callable[[str], None] = lambda line: None,
) -> Gathered:
    """Ask the site's edges and fusion for their state and listen to the scorer for up to
    ``scores_wait`` seconds (all at once, so the whole takes about max(timeout, scores_wait))."""
    s = site.site
    out = Gathered()
    latest: list[ScoreSet] = []
    got_scores = threading.Event()

    def on_scores(sample: zenoh.Sample) -> None:
        try:
            latest.append(decode(sample.payload.to_bytes(), ScoreSet))
        except DecodeError:
            return
        got_scores.set()

    start = time.monotonic()
    sub = session.declare_subscriber(keys.scores(s), on_scores)
    try:
        pending = {cam: session.get(keys.edge_frame(s, cam), timeout=timeout) for cam in site.cameras}
        tracks_q = session.get(keys.tracks_query(s) + "?particles=1", timeout=timeout)
        for cam, handler in pending.items():
            ok, err = _replies(handler)
            if not ok:
                why = f"error: {err[0]}" if err else "no reply (edge not running?)"
                out.missing.append(f"camera {cam}: {why}")
                continue
            try:
                view, frame = _camera_view(ok[0])
            except (DecodeError, ValueError) as exc:
                out.missing.append(f"camera {cam}: bad frame: {exc}")
                continue
            out.frames[cam] = view
            out.answered.append(f"camera {cam}")
            h, w = view.image_bgr.shape[:2]
            report(f"camera {cam}: frame seq {frame.seq} t={frame.t:.2f}s {w}x{h}, "
                   f"{len(view.bbox)} blobs")
        ok, err = _replies(tracks_q)
        reply = None
        if ok:
            try:
                reply = decode(ok[0], TrackQueryReply)
            except DecodeError as exc:
                out.missing.append(f"tracks: bad reply: {exc}")
        else:
            out.missing.append(f"tracks: {'error: ' + err[0] if err else 'no reply (fusion not running?)'}")
        got_scores.wait(max(0.0, scores_wait - (time.monotonic() - start)))
    finally:
        sub.undeclare()
    scores: dict[int, TrackScore] = {}
    if latest:
        scores = {sc.track_id: sc for sc in latest[-1].scores}
        out.answered.append("scores")
        report(f"scores: {len(scores)} tracks scored")
    else:
        out.missing.append(f"scores: nothing on {keys.scores(s)} in {scores_wait:g}s "
                           "(scorer not running?)")
    if reply is not None:
        out.tracks = _track_view(reply, scores)
        out.tracks_t = reply.tracks.t
        out.answered.append("tracks")
        n_part = sum(len(p) for p in out.tracks.particles.values())
        report(f"tracks: {len(out.tracks)} confirmed of {len(reply.tracks)} "
               f"(t={reply.tracks.t:.2f}s, {n_part} particles)")
    return out


def snapshot(
    session: zenoh.Session,
    site: SiteConfig,
    out_png: Path,
    timeout: float = 3.0,
    scores_wait: float = SCORES_WAIT_S,
    report: Callable[[str], None] = lambda line: None,
) -> Gathered:
    """Gather the site's state over ``session`` and draw figure 3 to ``out_png`` (unless
    nothing answered). The demo calls this with its own session at the moment of an alert."""
    from darkpath.scorer.grid import load_map

    grid = load_map(site.require_map("the snapshot").path)
    got = gather(session, site, timeout, scores_wait, report)
    for line in got.missing:
        report(f"missing {line}")
    if got.anything:
        when = f"  tracks t={got.tracks_t:.2f}s" if got.tracks_t is not None else ""
        title = f"site {site.site}{when}  ({time.strftime('%Y-%m-%d %H:%M:%S')})"
        render_snapshot(out_png, got.frames, grid, got.tracks, fov_deg=site.scorer.fov_deg,
                        max_range=site.scorer.max_range_m, title=title)
    return got


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("snapshot", help="draw the cameras, tracks and guard FOV of a running site (PNG)")
    add_site_argument(p)
    p.add_argument("--out", type=Path, required=True, help="PNG file to write")
    p.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for each query")
    p.add_argument("--scores-wait", type=float, default=SCORES_WAIT_S,
                   help="seconds to listen for the scorer's roles and scores")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.scorer.grid import MapError

    site = site_or_exit(args.site, cameras=())
    if not (args.timeout > 0):
        raise CommandError(f"--timeout must be > 0 seconds, got {args.timeout}")

    def report(line: str) -> None:
        print(f"snapshot: {line}", file=sys.stderr, flush=True)

    zcfg = site.zenoh.model_copy()
    zcfg.connect_timeout_ms = int(args.timeout * 1000)
    try:
        with open_session(zcfg) as session:
            got = snapshot(session, site, args.out, args.timeout, args.scores_wait, report)
    except MapError as exc:
        raise CommandError(f"{args.site}: map.path: {exc}") from None
    except zenoh.ZError as exc:
        report(f"cannot reach the site's Zenoh router ({', '.join(zcfg.connect)}): {exc}")
        return 1
    if not got.anything:
        report("nothing answered; no picture written")
        return 1
    report(f"wrote {args.out}")
    print(args.out)
    return 0

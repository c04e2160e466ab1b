"""`darkpath replay --site S --out DIR`: recorded video through edge, fusion and scorer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from darkpath.common import CommandError, add_site_argument, site_or_exit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="analyse a site's video files as fast as possible (deterministic)")
    add_site_argument(p)
    p.add_argument("--out", type=Path, required=True, help="folder for tracks.csv, scores, alerts")
    p.add_argument("--all-scores", action="store_true",
                   help="print covert scores even when no guard was ever seen (they then mean little)")
    p.add_argument("--overlay", type=Path, default=None, metavar="FILE.mp4",
                   help="write a video of every camera with the foreground mask, ignored "
                   "zones, blobs, foot points and track ids")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="stop after N frames (all cameras together)")
    p.add_argument("--blobs-csv", type=Path, default=None, metavar="FILE",
                   help="write every detection: t, camera, u, v, x, y, area, flags")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.replay import replay_site

    site = site_or_exit(args.site)
    if not site.cameras:
        raise CommandError(f"{args.site}: the site has no cameras to replay")
    live = [n for n, c in site.cameras.items() if not c.is_file_source]
    if live:
        raise CommandError(f"{args.site}: replay needs video files or image folders; "
                           f"cameras {', '.join(live)} are live streams")

    def progress(f: float, what: str) -> None:
        print(f"\r{what}: {100 * f:5.1f}%", end="", file=sys.stderr, flush=True)

    if args.frames is not None and args.frames < 1:
        raise CommandError(f"--frames must be >= 1, got {args.frames}")
    if args.overlay is not None and args.overlay.suffix.lower() != ".mp4":
        raise CommandError(f"--overlay {args.overlay}: the overlay is an .mp4 file")
    diag = None
    if args.overlay is not None or args.blobs_csv is not None:
        from darkpath.overlay import ReplayDiagnostics

        fps = max((c.fps or 15.0) for c in site.cameras.values())
        diag = ReplayDiagnostics(list(site.cameras), fps, args.overlay, args.blobs_csv)
    try:
        r = replay_site(site, args.out, progress,
                        on_cycle=diag.on_cycle if diag else None,
                        on_frame=diag.on_frame if diag else None, max_frames=args.frames)
    finally:
        if diag is not None:
            diag.close()
    print(file=sys.stderr)
    if diag is not None:
        if args.overlay is not None:
            print(f"overlay: {diag.video_frames} frames in {args.overlay}")
        if args.blobs_csv is not None:
            print(f"blobs: {diag.rows} detections in {args.blobs_csv}")
    print(f"{r.frames} frames, {r.duration_s:.1f} s of video in {r.wall_s:.1f} s "
          f"({r.duration_s / max(r.wall_s, 1e-9):.1f}x real time), {r.cycles} tracker cycles")
    for line in score_lines(r.scores, args.all_scores):
        print(line)
    print(f"{len(r.alerts)} alert events, {len(r.intercepts)} intercept targets; wrote {args.out}/"
          "tracks.csv, scores.json, alerts.jsonl, intercepts.jsonl")
    return 0


def score_lines(scores: list[dict], all_scores: bool = False) -> list[str]:
    """The summary's per-track lines; without a guard ever seen, one line saying why the
    covert scores are skipped (unless ``all_scores``)."""
    if not all_scores and not any(row["role"] == "guard" for row in scores):
        return [f"  {len(scores)} tracks, no guard ever seen: covert scores skipped (they measure how a "
                "person kept out of a guard's view; --all-scores prints them; scores.json has them)"]
    lines = []
    for row in scores:
        score = "-" if row["score"] is None else f"{row['score']:.2f}"
        lines.append(f"  track {row['track_id']:4d} {row['role']:9s} score {score:>5s} {row['verdict']}"
                     + ("  ALERT" if row["alerted"] else ""))
    return lines

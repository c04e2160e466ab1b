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

    r = replay_site(site, args.out, progress)
    print(file=sys.stderr)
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

"""bench/edge_parity: the edge pipeline of this tree against another checkout's, frame by frame.

    python bench/edge_parity.py --ref /path/to/other/checkout [--frames 300]
                                [--site RUN/site.yaml ...] [--skip-caviar]

A change meant to make the edge faster must not change what it finds. Each tree runs the same
frames in a child process of its own (its ``darkpath`` on the path) and records per frame the
foreground mask (after shadows and ignore polygons), the reduced mask that is labelled, the
blobs (boxes, areas, foot pixels, ground points, ground areas, marker, hidden, flags) and the
pipeline's state; at the end its counts and its background image. The two records must be
equal: masks and integers exactly, floats to 1e-9 (it says when they are not bit for bit).

Cases: the measured step of bench/edge.py (bgslibrary traffic at 640×480 with its ignore
polygons, person model and occluders), gray and colour; each camera of each ``--site`` (a
rendered run: the site file's own calibration, map and defaults); the CAVIAR clip with the
documented defaults (../shared/data/caviar_front; skipped where it is absent).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("bbox", "area_px", "foot_px", "ground_xy", "area_m2", "marker", "foot_hidden")


def _digest(a: np.ndarray | None) -> str:
    return "none" if a is None else hashlib.sha1(np.ascontiguousarray(a).tobytes()).hexdigest()


def _run_case(make_pipe: Callable[[], Any], frames: list[np.ndarray]) -> dict:
    pipe = make_pipe()
    rec: list[dict] = []
    for f in frames:
        b = pipe.process(f)
        small = pipe.extractor.last_small if pipe.foreground is not None else None
        rec.append({"state": pipe.state, "fg": _digest(pipe.foreground),
                    "small": _digest(small), "flags": pipe.last_flags.copy(),
                    **{k: getattr(b, k).copy() for k in FIELDS}})
    bg = None if pipe.model.mean is None else _digest(pipe.model.background)
    return {"frames": rec, "counts": dict(pipe.counts), "background": bg}


def child(tree: Path, out: Path, n: int, sites: list[str], caviar: bool) -> None:
    """Runs the edge of ``tree``; the frames and the measured step's settings are those of
    this script's bench/edge.py (imported after ``tree``'s darkpath, which it then uses)."""
    import cv2

    sys.path.insert(0, str(tree))
    import darkpath

    if not Path(darkpath.__file__).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"darkpath came from {darkpath.__file__}, not from {tree}")
    from darkpath.edge.configure import edge_params
    from darkpath.edge.pipeline import EdgeParams, EdgePipeline
    from darkpath.edge.sources import open_source
    from darkpath.schemas.config import BackgroundConfig, load_site

    spec = importlib.util.spec_from_file_location("bench_edge", ROOT / "bench" / "edge.py")
    assert spec is not None and spec.loader is not None
    bench_edge = importlib.util.module_from_spec(spec)
    sys.modules["bench_edge"] = bench_edge  # its dataclasses look their module up
    spec.loader.exec_module(bench_edge)

    cv2.setNumThreads(1)
    res: dict[str, dict] = {}
    traffic = list(bench_edge.frames(n))
    for colour in (False, True):
        def make(colour: bool = colour) -> EdgePipeline:
            return EdgePipeline(EdgeParams(
                background=BackgroundConfig(color=colour), intrinsics=bench_edge.K_BENCH,
                homography=bench_edge.H_BENCH, fps=25.0, occluders=bench_edge.bench_occluders(),
                ignore=bench_edge.IGNORE))
        imgs = traffic if colour else [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in traffic]
        res[f"traffic {'colour' if colour else 'gray'}"] = _run_case(make, imgs)
    for s in sites:
        site = load_site(s)
        for name, cam in site.cameras.items():
            imgs = []
            for fr in open_source(cam.source, name, fps=cam.fps, pace=False, loop=False):
                imgs.append(fr.image)
                if len(imgs) >= n:
                    break
            def make_site(cam: Any = cam, site: Any = site) -> EdgePipeline:
                return EdgePipeline(edge_params(cam, site))

            res[f"{s} {name}"] = _run_case(make_site, imgs)
    clip = ROOT.parent / "shared" / "data" / "caviar_front" / "EnterExitCrossingPaths1front.mpg"
    if caviar and clip.exists():
        cap = cv2.VideoCapture(str(clip))
        imgs = []
        while len(imgs) < n:
            ok, f = cap.read()
            if not ok:
                break
            imgs.append(f)
        cap.release()
        res["caviar_front"] = _run_case(lambda: EdgePipeline(EdgeParams(fps=25.0)), imgs)
    out.write_bytes(pickle.dumps(res))


INEXACT: list[float] = []  # largest difference of each float array equal only to 1e-9


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind == "f":
        if np.array_equal(a, b, equal_nan=True):
            return True
        if not np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True):
            return False
        INEXACT.append(float(np.nanmax(np.abs(a - b))))
        return True
    return bool(np.array_equal(a, b))


def compare(ours: dict, ref: dict) -> int:
    bad = 0
    for case, r in ref.items():
        o = ours.get(case)
        if o is None:
            print(f"  {case}: missing in this tree")
            bad += 1
            continue
        diffs = []
        for i, (fo, fr) in enumerate(zip(o["frames"], r["frames"], strict=True)):
            for k, v in fr.items():
                w = fo[k]
                same = _same(w, v) if isinstance(v, np.ndarray) else w == v
                if not same:
                    diffs.append(f"frame {i} {k}")
        if o["counts"] != r["counts"]:
            diffs.append(f"counts {o['counts']} != {r['counts']}")
        if o["background"] != r["background"]:
            diffs.append("final background image")
        blobs = sum(len(f["bbox"]) for f in r["frames"])
        n_inexact = len(INEXACT)
        INEXACT.clear()
        same = "same" + (f" ({n_inexact} float arrays within 1e-9, not bit for bit)"
                         if n_inexact else ", bit for bit")
        print(f"  {case}: {len(r['frames'])} frames, {blobs} blobs: "
              + (same if not diffs else f"DIFFERENT ({len(diffs)}): " + "; ".join(diffs[:6])))
        bad += bool(diffs)
    return bad


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ref", type=Path, help="the checkout to compare with (its root)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--site", action="append", default=[], help="a rendered run's site.yaml")
    ap.add_argument("--skip-caviar", action="store_true")
    ap.add_argument("--child", type=Path, nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child[0], args.child[1], args.frames, args.site, not args.skip_caviar)
        return
    if args.ref is None:
        ap.error("--ref is required")
    sites = [str(Path(s).resolve()) for s in args.site]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, root in (("this tree", ROOT), ("ref", args.ref.resolve())):
            out = Path(tmp) / f"{label.replace(' ', '_')}.pkl"
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(root), str(out),
                   "--frames", str(args.frames), *(a for s in sites for a in ("--site", s))]
            if args.skip_caviar:
                cmd.append("--skip-caviar")
            env = {**os.environ, "PYTHONPATH": str(root)}
            subprocess.run(cmd, check=True, env=env, cwd=root)
            results[label] = pickle.loads(out.read_bytes())
    print(f"bench/edge_parity: {ROOT} against {args.ref}")
    bad = compare(results["this tree"], results["ref"])
    print("same output" if bad == 0 else f"{bad} case(s) differ")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()

"""bench/baseline: a naive OpenCV MOG2 + greedy nearest-neighbour tracker against darkpath.

    python bench/baseline.py RUN [RUN ...] [--out DIR] [--no-darkpath]

The baseline issue 13 compared darkpath with, written here from its description:

1. Per camera, ``cv2.createBackgroundSubtractorMOG2()`` with its defaults (shadows detected;
   only mask == 255 is foreground, shadow pixels (127) are dropped), a 3×3 morphological
   opening, connected components of at least ``MIN_AREA_PX`` pixels.
2. Foot point = bottom-centre of each component's box, undistorted with the camera's
   intrinsics and mapped to the ground by its homography, both as the project builds them
   from the site file (``EdgeParams.from_camera``, edge/calibration.py). A point whose
   homogeneous w is not positive (above the horizon) has no ground point and is dropped.
3. Several cameras: every camera's ground points of one frame are pooled and clustered
   greedily (a point and every point within ``FUSE_M`` of it form one cluster); each cluster
   gives one detection, at the cluster's mean.
4. Greedy nearest-neighbour association on the ground: all (track, detection) pairs within
   ``GATE_M`` by increasing distance, each track and detection used once; a track is started
   for every unmatched detection and deleted after ``MAX_UNSEEN_S`` unseen. A track is written
   (t, track_id, x, y) at every frame it is matched, at its detection.

Then, in the same run, ``darkpath replay`` (a subprocess, as a user runs it) on the same site
file, and ``darkpath evaluate`` (subprocess) on both tracks.csv files; prints MOTA, IDF1,
false positives, misses and track counts side by side, and darkpath's MOTA over the baseline's.
RUN is a ``darkpath sim run`` folder (site.yaml, videos, truth.csv). Output in ``--out``/NAME:
baseline/tracks.csv, darkpath/tracks.csv; an existing darkpath/tracks.csv is reused with
``--reuse``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from darkpath.edge.calibration import image_to_ground, undistort_points
from darkpath.edge.pipeline import EdgeParams
from darkpath.schemas.config import load_site

MIN_AREA_PX = 50
GATE_M = 1.0
FUSE_M = 0.5
MAX_UNSEEN_S = 1.0
_OPEN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


def camera_ground_points(mog: cv2.BackgroundSubtractorMOG2, frame: np.ndarray,
                         params: EdgeParams) -> np.ndarray:
    """(n, 2) ground points of one frame's foreground components (steps 1–2)."""
    mask = mog.apply(frame)
    fg = cv2.morphologyEx((mask == 255).astype(np.uint8), cv2.MORPH_OPEN, _OPEN)
    _, _, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    keep = stats[1:, cv2.CC_STAT_AREA] >= MIN_AREA_PX
    s = stats[1:][keep].astype(np.float64)
    if s.shape[0] == 0:
        return np.empty((0, 2))
    foot = np.column_stack([s[:, 0] + (s[:, 2] - 1) / 2, s[:, 1] + s[:, 3] - 1])
    px = undistort_points(foot, params.intrinsics)
    H = params.homography
    assert H is not None, "the camera has no homography"
    w = px @ H[2, :2] + H[2, 2]
    return image_to_ground(H, px[w > 0])


def fuse(points: np.ndarray) -> np.ndarray:
    """One detection per greedy cluster of radius ``FUSE_M`` (step 3)."""
    left = list(range(points.shape[0]))
    out = []
    while left:
        i = left[0]
        d = np.hypot(*(points[left] - points[i]).T)
        members = [left[k] for k in np.flatnonzero(d <= FUSE_M)]
        out.append(points[members].mean(axis=0))
        left = [k for k in left if k not in members]
    return np.array(out).reshape(-1, 2)


class GreedyTracker:
    """Step 4: nearest-neighbour association within ``GATE_M``, deletion after ``max_unseen``."""

    def __init__(self, max_unseen: int) -> None:
        self.max_unseen = max_unseen
        self.pos: dict[int, np.ndarray] = {}
        self.unseen: dict[int, int] = {}
        self.next_id = 1
        self.started = 0

    def step(self, dets: np.ndarray) -> list[tuple[int, np.ndarray]]:
        ids = list(self.pos)
        matched: list[tuple[int, np.ndarray]] = []
        used_t: set[int] = set()
        used_d: set[int] = set()
        if ids and dets.shape[0]:
            P = np.array([self.pos[i] for i in ids])
            D = np.hypot(P[:, None, 0] - dets[None, :, 0], P[:, None, 1] - dets[None, :, 1])
            for k in np.argsort(D, axis=None):
                r, c = divmod(int(k), dets.shape[0])
                if D[r, c] > GATE_M:
                    break
                if r in used_t or c in used_d:
                    continue
                used_t.add(r)
                used_d.add(c)
                matched.append((ids[r], dets[c]))
        for tid, xy in matched:
            self.pos[tid] = xy
            self.unseen[tid] = 0
        for r, tid in enumerate(ids):
            if r not in used_t:
                self.unseen[tid] += 1
                if self.unseen[tid] > self.max_unseen:
                    del self.pos[tid], self.unseen[tid]
        for c in range(dets.shape[0]):
            if c not in used_d:
                tid = self.next_id
                self.next_id += 1
                self.started += 1
                self.pos[tid] = dets[c]
                self.unseen[tid] = 0
                matched.append((tid, dets[c]))
        return matched


def run_baseline(site_path: Path, out_csv: Path) -> dict[str, float]:
    """Write the baseline's tracks.csv for a site file's videos; its track count and time."""
    site = load_site(site_path)
    cams = []
    for cam in site.cameras.values():
        cams.append((cv2.VideoCapture(str(cam.source)), cv2.createBackgroundSubtractorMOG2(),
                     EdgeParams.from_camera(cam)))
    fps = float(next(iter(site.cameras.values())).fps or 15.0)
    tracker = GreedyTracker(max(1, round(MAX_UNSEEN_S * fps)))
    t0 = time.perf_counter()
    rows = []
    frame = 0
    while True:
        pts = []
        for cap, mog, params in cams:
            ok, img = cap.read()
            if not ok:
                break
            pts.append(camera_ground_points(mog, img, params))
        if len(pts) < len(cams):
            break
        allp = np.concatenate(pts) if pts else np.empty((0, 2))
        dets = fuse(allp) if len(cams) > 1 else allp
        t = frame / fps
        rows += [f"{t:.3f},{tid},{xy[0]:.3f},{xy[1]:.3f}" for tid, xy in tracker.step(dets)]
        frame += 1
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    out_csv.write_text("t,track_id,x,y\n" + "\n".join(rows) + "\n")
    return {"tracks": float(tracker.started), "seconds": time.perf_counter() - t0,
            "frames": float(frame)}


def evaluate(truth: Path, tracks: Path) -> dict[str, float]:
    res = subprocess.run([sys.executable, "-m", "darkpath", "evaluate", "--truth", str(truth),
                          "--tracks", str(tracks)], capture_output=True, text=True, check=True)
    return json.loads(res.stdout)["all"]


def track_count(tracks: Path) -> int:
    ids = np.loadtxt(tracks, delimiter=",", skiprows=1, usecols=1, ndmin=1)
    return int(np.unique(ids).size)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("/tmp/baseline"))
    ap.add_argument("--no-darkpath", action="store_true", help="the baseline only")
    ap.add_argument("--reuse", action="store_true", help="reuse an existing darkpath/tracks.csv")
    args = ap.parse_args()
    head = (f"{'run':<22}{'':>10}{'MOTA':>7}{'IDF1':>7}{'FP':>7}{'miss':>7}{'IDsw':>6}"
            f"{'tracks':>7}{'people':>7}")
    lines = [head]
    for run in args.runs:
        out = args.out / run.name
        b = run_baseline(run / "site.yaml", out / "baseline" / "tracks.csv")
        results = {"baseline": evaluate(run / "truth.csv", out / "baseline" / "tracks.csv")}
        results["baseline"]["tracks"] = b["tracks"]
        if not args.no_darkpath:
            dp = out / "darkpath" / "tracks.csv"
            if not (args.reuse and dp.exists()):
                subprocess.run([sys.executable, "-m", "darkpath", "replay", "--site",
                                str(run / "site.yaml"), "--out", str(dp.parent)], check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            results["darkpath"] = evaluate(run / "truth.csv", dp)
            results["darkpath"]["tracks"] = float(track_count(dp))
        block = [f"{run.name:<22}{name:>10}{m['mota']:7.3f}{m['idf1']:7.3f}"
                 f"{m['num_false_positives']:7.0f}{m['num_misses']:7.0f}"
                 f"{m['num_switches']:6.0f}{m['tracks']:7.0f}{m['num_unique_objects']:7.0f}"
                 for name, m in results.items()]
        if "darkpath" in results:
            base = results["baseline"]["mota"]
            ratio = f"{results['darkpath']['mota'] / base:7.2f}" if base > 0 else "    n/a"
            block.append(f"{run.name:<22}{'ratio':>10}{ratio}  (darkpath MOTA / baseline "
                         f"MOTA; baseline: {b['frames']:.0f} frames in {b['seconds']:.1f} s)")
        print("\n".join(block), flush=True)
        lines += block
    print("\n" + "\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

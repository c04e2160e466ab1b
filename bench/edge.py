"""bench/edge: the whole per-frame edge step against OpenCV's MOG2 alone, one thread, one run.

    python bench/edge.py [--frames 300] [--skip-dmode] [--skip-rss]

Per frame (640×480, real frames of /work/shared/data/bgslibrary_traffic, resized): our step is
segmentation, shadows, morphology, blobs, foot points, undistortion, homography and msgpack
encoding of the BlobArrays; the anchor is cv2.createBackgroundSubtractorMOG2().apply. Both run
on the same decoded frame, interleaved, so load from other processes hits both alike. Prints
the frame-rate ratio for gray and colour (targets ≥ 3× and ≥ 2×), the median and range of the
ratios of blocks of 50 timed frames, the ratio of the thread's CPU times (time other processes
hold the core left out) and the time per stage of our step.

Also: the resident memory of an edge process (a child running source → pipeline on a video,
colour), and the d_mode measurement (per-pixel vs global D, pixel-level F1 on objects with
known masks pasted into real footage and in simulated footage) behind the default.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import msgpack
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from darkpath.edge.background import BackgroundModel  # noqa: E402
from darkpath.edge.calibration import CameraIntrinsics  # noqa: E402
from darkpath.edge.occluders import Occluders  # noqa: E402
from darkpath.edge.pipeline import BlobArrays, EdgeParams, EdgePipeline  # noqa: E402
from darkpath.schemas.config import BackgroundConfig  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "bgslibrary_traffic"
VIDEOS = ("video.avi", "video02.avi", "video03.avi")
SIZE = (640, 480)
H_BENCH = np.array([[0.02, 0.0, -6.4], [0.0, 0.05, -2.0], [0.0, 0.002, 1.0]])
K_BENCH = CameraIntrinsics(np.array([[520.0, 0, 320], [0, 520, 240], [0, 0, 1]]),
                           np.array([-0.25, 0.08, 0.0, 0.0, 0.0]))


def frames(limit: int):
    """Real frames, resized to 640×480, cycling through the three videos."""
    missing = [name for name in VIDEOS if not (DATA / name).is_file()]
    if missing:
        raise SystemExit(f"bench/edge.py: {DATA} lacks {', '.join(missing)}"
                         " (../shared/data beside the checkout)")
    n = 0
    while n < limit:
        for name in VIDEOS:
            cap = cv2.VideoCapture(str(DATA / name))
            while n < limit:
                ok, f = cap.read()
                if not ok:
                    break
                yield cv2.resize(f, SIZE)
                n += 1
            cap.release()


def encode(b: BlobArrays) -> bytes:
    return msgpack.packb({k: (v.dtype.str, list(v.shape), v.tobytes())
                          for k, v in b.as_dict().items() if v is not None})


def bench_occluders() -> Occluders:
    """A 20 × 20 m map with a few 1.5 m obstacles in the bench camera's view."""
    occ = np.zeros((400, 400), bool)
    for r0, c0 in ((220, 150), (260, 230), (300, 180)):
        occ[r0:r0 + 20, c0:c0 + 40] = True
    return Occluders(occ, 0.05, (-10.0, -5.0), 1.5)


# a timestamp overlay and a tree: the ignore polygons of the measured step
IGNORE = [[(0.0, 0.0), (260.0, 0.0), (260.0, 24.0), (0.0, 24.0)],
          [(560.0, 40.0), (639.0, 40.0), (639.0, 200.0), (600.0, 220.0), (560.0, 160.0)]]


BLOCK = 50  # timed frames per block of the per-block ratios


@dataclass
class Speed:
    """Per timed frame: MOG2's and our step's wall-clock and thread CPU seconds, our stages,
    blobs; the wall-clock ratio MOG2 / ours of each block of ``BLOCK`` timed frames."""

    mog: float
    ours: float
    mog_cpu: float
    ours_cpu: float
    stage: dict[str, float]
    blobs: float
    blocks: list[float]


def bench_speed(n: int, colour: bool) -> Speed:
    """The measured step has the ignore polygons, the person model (H and K given), the
    stacked-blob cut and the hidden-foot test against the map's obstacles. Timed by the wall
    clock (the ratio) and by this thread's CPU time (which leaves out the time other
    processes hold the core); per block of frames too (load that comes and goes hits some
    blocks, not the whole run)."""
    params = EdgeParams(background=BackgroundConfig(color=colour), intrinsics=K_BENCH,
                        homography=H_BENCH, fps=25.0, occluders=bench_occluders(),
                        ignore=IGNORE)
    pipe = EdgePipeline(params)
    mog = cv2.createBackgroundSubtractorMOG2()
    t_ours = t_mog = c_ours = c_mog = 0.0
    stage = dict.fromkeys(EdgePipeline.STAGES, 0.0)
    timed = 0
    blobs_total = 0
    blocks: list[float] = []
    block_mog = block_ours = 0.0
    was_running = False  # the frame that completes training is not timed either
    for f in frames(n):
        img = f if colour else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
        c0, t0 = time.thread_time(), time.perf_counter()
        mog.apply(img)
        c1, t1 = time.thread_time(), time.perf_counter()
        b = pipe.process(img)
        payload = encode(b)
        t2, c2 = time.perf_counter(), time.thread_time()
        settled = pipe.state == "running" and not pipe.model.refining
        if not (settled and was_running):
            was_running = settled
            continue  # our training frames are excluded; MOG2 has no training phase
        timed += 1
        t_mog += t1 - t0
        t_ours += t2 - t1
        c_mog += c1 - c0
        c_ours += c2 - c1
        block_mog += t1 - t0
        block_ours += t2 - t1
        if timed % BLOCK == 0:
            blocks.append(block_mog / block_ours)
            block_mog = block_ours = 0.0
        blobs_total += len(b)
        for k, v in pipe.timings.items():
            stage[k] += v
        stage.setdefault("encode", 0.0)
        stage["encode"] += (t2 - t1) - pipe.timings["total"]
        assert len(payload) > 0
    return Speed(t_mog / timed, t_ours / timed, c_mog / timed, c_ours / timed,
                 {k: v / timed for k, v in stage.items()}, blobs_total / timed, blocks)


# ---------------------------------------------------------------- resident memory of an edge

CHILD = r"""
import sys, cv2
sys.path.insert(0, {root!r})
cv2.setNumThreads(1)
from darkpath.edge.sources import open_source
from darkpath.schemas.config import BackgroundConfig
from darkpath.edge.pipeline import EdgeParams, EdgePipeline
p = EdgePipeline(EdgeParams(background=BackgroundConfig(color=True)))
for fr in open_source({video!r}, "bench", loop=True):
    p.process(cv2.resize(fr.image, (640, 480)))
    if fr.index >= 600:
        break
"""


def bench_rss() -> float:
    code = CHILD.format(root=str(ROOT), video=str(DATA / "video.avi"))
    subprocess.run([sys.executable, "-c", code], check=True)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


# ---------------------------------------------------------------- per-pixel vs global D

def _f1(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float, float]:
    tp = float(np.count_nonzero(pred & gt))
    fp = float(np.count_nonzero(pred & ~gt))
    fn = float(np.count_nonzero(~pred & gt))
    p = tp / max(tp + fp, 1.0)
    r = tp / max(tp + fn, 1.0)
    return p, r, 2 * p * r / max(p + r, 1e-9)


def _paste(frame: np.ndarray, patch: np.ndarray, x: int, y: int) -> np.ndarray:
    h, w = patch.shape[:2]
    out = frame.copy()
    out[y:y + h, x:x + w] = patch
    return out


def _objects(rng: np.random.Generator, colour: bool) -> list[np.ndarray]:
    """Person-sized patches: a dark and a light one with some texture (values 0-255)."""
    pats = []
    for base in (45.0, 200.0):
        p = base + rng.normal(0, 12, (90, 30, 3 if colour else 1))
        pats.append(np.clip(p, 0, 255).astype(np.uint8).squeeze())
    return pats


def _eval(train: list[np.ndarray], test: list[np.ndarray], gts: list[np.ndarray],
          d_mode: str, colour: bool) -> tuple[float, float, float]:
    m = BackgroundModel(BackgroundConfig(train_frames=len(train), d_mode=d_mode, color=colour,
                                         update_rate=0.0))
    m.fit(np.stack(train))
    tp = fp = fn = 0.0
    for f, g in zip(test, gts, strict=True):
        fg = m.foreground(m.compensate_gain(f)) > 0
        tp += np.count_nonzero(fg & g)
        fp += np.count_nonzero(fg & ~g)
        fn += np.count_nonzero(~fg & g)
    p, r = tp / max(tp + fp, 1), tp / max(tp + fn, 1)
    return p, r, 2 * p * r / max(p + r, 1e-9)


def _moving(frames_: list[np.ndarray], rng: np.random.Generator, colour: bool):
    pats = _objects(rng, colour)
    H_, W_ = frames_[0].shape[:2]
    test, gts = [], []
    for i, f in enumerate(frames_):
        g = np.zeros((H_, W_), bool)
        out = f
        for j, p in enumerate(pats):
            x = int((40 + 9 * i + 260 * j) % (W_ - 40))
            y = int(120 + 150 * j) % (H_ - 100)
            out = _paste(out, p, x, y)
            g[y:y + p.shape[0], x:x + p.shape[1]] = True
        test.append(out)
        gts.append(g)
    return test, gts


def dmode_real(colour: bool) -> dict[str, tuple[float, float, float]]:
    """video.avi frames 0-59 show an empty road: train on 0-39, paste objects into 40-59."""
    cap = cv2.VideoCapture(str(DATA / "video.avi"))
    fr = []
    for _ in range(60):
        _ok, f = cap.read()
        fr.append(cv2.resize(f, SIZE) if colour else cv2.cvtColor(cv2.resize(f, SIZE),
                                                                  cv2.COLOR_BGR2GRAY))
    cap.release()
    rng = np.random.default_rng(0)
    test, gts = _moving(fr[40:], rng, colour)
    return {d: _eval(fr[:40], test, gts, d, colour) for d in ("global", "pixel")}


def models_real() -> dict[str, tuple[float, float, float]]:
    """W4 (the defaults), MOG2 and KNN (OpenCV's defaults) on the same pasted objects in
    video.avi, gray: each learns from frames 0-39 (the OpenCV models by applying them), then
    segments 40-59 (W4 without upkeep, the OpenCV models still learning, as they run)."""
    cap = cv2.VideoCapture(str(DATA / "video.avi"))
    fr = []
    for _ in range(60):
        _ok, f = cap.read()
        fr.append(cv2.cvtColor(cv2.resize(f, SIZE), cv2.COLOR_BGR2GRAY))
    cap.release()
    test, gts = _moving(fr[40:], np.random.default_rng(0), False)
    out = {"w4": _eval(fr[:40], test, gts, "pixel", False)}
    for name, sub in (("mog2", cv2.createBackgroundSubtractorMOG2()),
                      ("knn", cv2.createBackgroundSubtractorKNN())):
        for f in fr[:40]:
            sub.apply(f)
        tp = fp = fn = 0
        for f, g in zip(test, gts, strict=True):
            fg = sub.apply(f) > 200
            tp += int(np.count_nonzero(fg & g))
            fp += int(np.count_nonzero(fg & ~g))
            fn += int(np.count_nonzero(~fg & g))
        p, r = tp / max(tp + fp, 1), tp / max(tp + fn, 1)
        out[name] = (p, r, 2 * p * r / max(p + r, 1e-9))
    return out


def dmode_sim(colour: bool) -> dict[str, tuple[float, float, float]]:
    """A textured floor; noise σ 1.5 (dark) to 4 (bright), a flickering lamp, JPEG coding."""
    rng = np.random.default_rng(1)
    C = 3 if colour else 1
    coarse = rng.normal(0, 1, (60, 80, C)).astype(np.float32)
    tex = cv2.resize(coarse, SIZE, interpolation=cv2.INTER_CUBIC).reshape(480, 640, C)
    base = np.clip(120 + 40 * tex / np.abs(tex).max(), 0, 255)
    base[:, :200] *= 0.5  # a dim part of the room
    sigma = 1.5 + 2.5 * (base / 255.0)
    frames_: list[np.ndarray] = []
    for i in range(70):
        f = base + rng.normal(0, 1, base.shape) * sigma
        f[40:120, 500:600] += 10 * np.sin(i * 1.3)  # a flickering lamp / monitor
        f = np.clip(np.rint(f), 0, 255).astype(np.uint8).squeeze()
        _ok, buf = cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, 85])
        decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR if colour else cv2.IMREAD_GRAYSCALE)
        assert decoded is not None, "OpenCV decodes the JPEG it just encoded"
        frames_.append(decoded)
    test, gts = _moving(frames_[40:], rng, colour)
    return {d: _eval(frames_[:40], test, gts, d, colour) for d in ("global", "pixel")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--skip-dmode", action="store_true")
    ap.add_argument("--skip-rss", action="store_true")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print(f"bench/edge: {args.frames} real frames at 640x480, one thread "
          f"(cv2 {cv2.__version__})")
    for colour in (False, True):
        sp = bench_speed(args.frames, colour)
        name = "colour" if colour else "gray"
        target = 2.0 if colour else 3.0
        ratio = sp.mog / sp.ours
        blocks = sp.blocks
        spread = (f"median {np.median(blocks):4.2f}x, range {min(blocks):4.2f}-{max(blocks):4.2f}x"
                  if blocks else "none")
        print(f"{name:6s}: MOG2.apply {1e3 * sp.mog:6.2f} ms ({1 / sp.mog:6.1f} fps) | "
              f"edge step {1e3 * sp.ours:6.2f} ms ({1 / sp.ours:6.1f} fps) | "
              f"ratio {ratio:4.2f}x (target >= {target:.0f}x: "
              f"{'met' if ratio >= target else 'NOT met'}) | {sp.blobs:.1f} blobs/frame")
        print(f"        per-block ratio ({len(blocks)} blocks of {BLOCK} frames): {spread}; "
              f"CPU time MOG2 {1e3 * sp.mog_cpu:.2f} / edge {1e3 * sp.ours_cpu:.2f} ms: "
              f"ratio {sp.mog_cpu / sp.ours_cpu:4.2f}x")
        print("        stages ms: " + ", ".join(f"{k} {1e3 * v:.3f}" for k, v in sp.stage.items()
                                                if k != "total"))
    if not args.skip_rss:
        rss = bench_rss()
        print(f"edge process (colour, 640x480, source+pipeline, 600 frames): peak RSS "
              f"{rss:.0f} MB (limit 200 MB: {'met' if rss < 200 else 'NOT met'})")
    if not args.skip_dmode:
        res = models_real()
        print("background.model, pixel-level P / R / F1, video.avi + pasted objects, gray: "
              + "; ".join(f"{m}: P {p:.3f} R {r:.3f} F1 {f:.3f}" for m, (p, r, f) in res.items()))
        print("d_mode, pixel-level precision / recall / F1 of the band rule (k=4):")
        for label, fn in (("real (video.avi + pasted objects)", dmode_real),
                          ("simulated (varying noise, flicker, JPEG)", dmode_sim)):
            for colour in (False, True):
                res = fn(colour)
                txt = "; ".join(f"{d}: P {p:.3f} R {r:.3f} F1 {f:.3f}"
                                for d, (p, r, f) in res.items())
                print(f"  {label:42s} {'colour' if colour else 'gray  '}  {txt}")


if __name__ == "__main__":
    main()

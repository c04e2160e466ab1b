"""bench/fusion: darkpath's tracker against Stone Soup's particle-filter tracker, same scenario.

    python bench/fusion.py [--quick] [--no-memory]

1. Head to head (the anchor is Stone Soup, run here in the same process): 10 constant-velocity
   targets in a 20 m square (each from a random start to a random end inside it over the run),
   σ = 0.15 m, 10 Hz, 300 steps, 500 particles per track, every target detected every step,
   no clutter; then the same with 5 % missed and one clutter point per frame.
   Stone Soup: ParticlePredictor with ConstantVelocity (q = 0.3) per axis, ParticleUpdater
   with SystematicResampler, Mahalanobis DistanceHypothesiser (missed_distance 5: with 3 its
   tight clouds rejected their own targets' measurements and spawned duplicates, MOTA 0.65),
   GNNWith2DAssignment, SimpleMeasurementInitiator inside GaussianParticleInitiator,
   CovarianceBasedDeleter. darkpath: TrackerParams defaults (500 particles).
   Prints per-step times, the ratio, and MOTA / IDF1 of both; darkpath's on what a recorder
   writes (the per-step rows plus each track's past: the cluster points from before it was
   reported) and on the per-step rows alone.
2. Scaling: per-cycle time for 1–200 targets at 500 and 1000 particles (target density fixed at
   10 per 400 m²).
3. Memory: resident set size during one hour of simulated time at 10 Hz with people coming and
   going (10 present, each leaving after 20–60 s and replaced elsewhere).
Stone Soup is a benchmark-only dependency (pip install stonesoup).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.params import FilterParams, TrackerParams
from darkpath.fusion.synthetic import measure, straight_targets
from darkpath.fusion.tracker import Tracker

SIGMA = 0.15
RATE = 10.0
Q = 0.3
BLOCK = 25  # steps of one tracker before the other's turn (head_to_head)


def scenario(n: int, steps: int, seed: int, p_miss: float = 0.0,
             clutter: float = 0.0) -> tuple[np.ndarray, list]:
    rng = np.random.default_rng(seed)
    size = 20.0 * max(1.0, np.sqrt(n / 10.0))
    truth = straight_targets(n, steps, 1.0 / RATE, size, rng)
    batches = measure(truth, rng, sigma=SIGMA, p_miss=p_miss, clutter_per_frame=clutter,
                      area=(0, 0, size, size))
    return truth, batches


def darkpath_steps(batches: list, params: TrackerParams) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    """Per step: its time, the reported rows at that step, and the past handed on then."""
    tracker = Tracker(params)
    for b in batches:
        t0 = time.perf_counter()
        tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        table = tracker.cycle(b.t)
        took = time.perf_counter() - t0
        r = table.rows()
        r[:, 0] = b.t
        yield took, r, table.past


def run_darkpath(batches: list, params: TrackerParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step times, the per-step rows (reported tracks at each step) and what a recorder
    writes (those rows plus each track's past, handed on once when it is first reported)."""
    steps = list(darkpath_steps(batches, params))
    step_rows = np.concatenate([r for _, r, _ in steps])
    past = [pa for _, _, pa in steps]
    return np.array([t for t, _, _ in steps]), step_rows, np.concatenate([*past, step_rows])


def stonesoup_steps(batches: list, n_particles: int) -> Iterator[tuple[float, np.ndarray]]:
    """Stone Soup's particle-filter tracker (module docstring) per step: time, track rows."""
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.deleter.error import CovarianceBasedDeleter
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.initiator.simple import GaussianParticleInitiator, SimpleMeasurementInitiator
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.particle import ParticlePredictor
    from stonesoup.resampler.particle import SystematicResampler
    from stonesoup.tracker.simple import MultiTargetTracker
    from stonesoup.types.array import CovarianceMatrix, StateVector
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.updater.particle import ParticleUpdater

    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(Q), ConstantVelocity(Q)])
    mm = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2) * SIGMA**2)
    predictor = ParticlePredictor(transition)
    updater = ParticleUpdater(mm, resampler=SystematicResampler())
    hypothesiser = DistanceHypothesiser(predictor, updater, measure=Mahalanobis(),
                                        missed_distance=5)
    associator = GNNWith2DAssignment(hypothesiser)
    prior = GaussianState(StateVector([0, 0, 0, 0]), CovarianceMatrix(np.diag([0, 1.0, 0, 1.0])))
    initiator = GaussianParticleInitiator(
        number_particles=n_particles,
        initiator=SimpleMeasurementInitiator(prior_state=prior, measurement_model=mm),
    )
    # mapping as a list: a tuple indexes its 1-D diagonal as 2-D (IndexError, stonesoup 1.9.1)
    deleter = CovarianceBasedDeleter(covar_trace_thresh=1.0, mapping=[0, 2])
    start = dt.datetime(2026, 12, 13)
    frames = []
    for b in batches:
        ts = start + dt.timedelta(seconds=b.t)
        frames.append((ts, {Detection(StateVector(z), timestamp=ts, measurement_model=mm)
                            for z in b.xy}))
    tracker = MultiTargetTracker(initiator=initiator, deleter=deleter, detector=frames,
                                 data_associator=associator, updater=updater)
    ids: dict[int, int] = {}
    it = iter(tracker)
    for b in batches:
        t0 = time.perf_counter()
        _, tracks = next(it)
        took = time.perf_counter() - t0
        rows = []
        for tr in tracks:
            sv = np.asarray(tr.state.mean, dtype=np.float64).ravel()
            tid = ids.setdefault(id(tr), len(ids) + 1)
            rows.append((b.t, tid, sv[0], sv[2]))
        yield took, np.array(rows, dtype=np.float64).reshape(-1, 4)


def head_to_head(steps: int, p_miss: float = 0.0, clutter: float = 0.0) -> dict[str, float]:
    """Both trackers on the same batches, in turn by blocks of BLOCK steps (the order
    alternating), so that load from other processes on a shared machine falls on both alike.
    Blocks rather than single steps: stepping Stone Soup between two darkpath steps evicts
    darkpath's particles from the caches (measured: darkpath 0.58 -> 0.85 ms per step)."""
    truth, batches = scenario(10, steps, seed=1, p_miss=p_miss, clutter=clutter)
    params = TrackerParams(filter=FilterParams(particles=500))
    run_darkpath(batches[:20], params)  # warm-up (imports, first allocations)
    d_it, s_it = darkpath_steps(batches, params), stonesoup_steps(batches, 500)
    d_times, s_times = np.empty(len(batches)), np.empty(len(batches))
    d_rows, d_past, s_rows = [], [], []
    for first in range(0, len(batches), BLOCK):
        block = range(first, min(first + BLOCK, len(batches)))
        for which in ((0, 1) if (first // BLOCK) % 2 == 0 else (1, 0)):
            for k in block:
                if which == 0:
                    d_times[k], r, pa = next(d_it)
                    d_rows.append(r)
                    d_past.append(pa)
                else:
                    s_times[k], r = next(s_it)
                    s_rows.append(r)
    step_rows = np.concatenate(d_rows)
    dm = evaluate(truth, np.concatenate([*d_past, step_rows]))
    dm_step = evaluate(truth, step_rows)
    sm = evaluate(truth, np.concatenate(s_rows))
    d_ms, s_ms = np.median(d_times) * 1e3, np.median(s_times) * 1e3
    print("\n== head to head: 10 CV targets, 20 m square, σ 0.15 m, 10 Hz, "
          f"{steps} steps, 500 particles/track, {p_miss:.0%} missed, "
          f"{clutter:g} clutter/frame (in turn, blocks of {BLOCK} steps)")
    print(f"{'tracker':<12}{'median ms/step':>16}{'mean ms/step':>14}{'MOTA':>8}{'IDF1':>8}"
          f"{'HOTA':>8}{'switches':>10}")
    rows = (("stonesoup", s_times, sm), ("darkpath", d_times, dm), ("  per-step", d_times, dm_step))
    for name, tms, m in rows:
        print(f"{name:<12}{np.median(tms) * 1e3:>16.2f}{np.mean(tms) * 1e3:>14.2f}"
              f"{m['mota']:>8.3f}{m['idf1']:>8.3f}{m['hota']:>8.3f}{m['num_switches']:>10.0f}")
    print("darkpath: recorded rows (per-step rows + each track's past, as `darkpath record` writes);"
          " per-step: the reported rows of each step alone")
    print(f"ratio stonesoup/darkpath (median per step): {s_ms / d_ms:.1f}x "
          f"(load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores at the end)")
    return {"ratio": s_ms / d_ms, "d_mota": dm["mota"], "s_mota": sm["mota"],
            "d_mota_step": dm_step["mota"]}


def scaling(steps: int) -> None:
    print("\n== scaling: median (p90) ms per cycle, one camera at 10 Hz")
    counts = (1, 10, 50, 100, 200)
    print(f"{'targets':>8}" + "".join(f"{f'{p} particles':>22}" for p in (500, 1000)))
    for n in counts:
        cells = []
        for p in (500, 1000):
            _, batches = scenario(n, steps, seed=2)
            times, _, _ = run_darkpath(batches, TrackerParams(filter=FilterParams(particles=p)))
            warm = times[steps // 3:]
            cells.append(f"{np.median(warm) * 1e3:>12.2f} ({np.percentile(warm, 90) * 1e3:.2f})")
        print(f"{n:>8}" + "".join(f"{c:>22}" for c in cells), flush=True)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory(hours: float) -> None:
    print(f"\n== memory: {hours:g} h simulated at 10 Hz, 10 people coming and going, "
          "500 particles")
    rng = np.random.default_rng(3)
    tracker = Tracker(TrackerParams(filter=FilterParams(particles=500)))
    n, size = 10, 20.0
    pos = rng.uniform(1, size - 1, (n, 2))
    vel = rng.normal(0, 0.8, (n, 2))
    leave = rng.uniform(20, 60, n)
    steps = int(hours * 3600 * RATE)
    report = int(600 * RATE)
    t0 = time.perf_counter()
    print(f"{'sim min':>8}{'RSS MB':>9}{'tracks':>8}{'started':>9}{'ms/cycle':>10}")
    for k in range(steps):
        t = k / RATE
        gone = t >= leave
        if np.any(gone):
            g = int(np.count_nonzero(gone))
            pos[gone] = rng.uniform(1, size - 1, (g, 2))
            vel[gone] = rng.normal(0, 0.8, (g, 2))
            leave[gone] = t + rng.uniform(20, 60, g)
        pos += vel / RATE
        out = (pos < 0) | (pos > size)
        vel[out] *= -1
        pos = np.clip(pos, 0, size)
        tracker.push("cam0", k, t, pos + rng.normal(0, SIGMA, pos.shape), np.zeros(n))
        tracker.cycle(t + 0.05)
        if k % report == 0 or k == steps - 1:
            el = (time.perf_counter() - t0) / (k + 1) * 1e3
            print(f"{t / 60:>8.0f}{rss_mb():>9.1f}{len(tracker.table()):>8}"
                  f"{tracker.counters['tracks_started']:>9}{el:>10.2f}", flush=True)


def seeds(n: int, steps: int) -> None:
    """darkpath alone over seeds 1..n of the head-to-head scenario: MOTA / IDF1 of the recorded
    rows (and of the per-step rows), clean and with misses and clutter."""
    for p_miss, clutter in ((0.0, 0.0), (0.05, 1.0)):
        rec, step = [], []
        for seed in range(1, n + 1):
            truth, batches = scenario(10, steps, seed=seed, p_miss=p_miss, clutter=clutter)
            _, step_rows, recorded = run_darkpath(batches, TrackerParams(filter=FilterParams(particles=500)))
            rec.append(evaluate(truth, recorded))
            step.append(evaluate(truth, step_rows))
        print(f"\n== seeds 1-{n}, {steps} steps, {p_miss:.0%} missed, {clutter:g} clutter/frame")
        print("recorded MOTA " + " ".join(f"{m['mota']:.3f}" for m in rec))
        for name, ms in (("recorded", rec), ("per-step", step)):
            print(f"{name:<9} mean MOTA {np.mean([m['mota'] for m in ms]):.4f}  mean IDF1 "
                  f"{np.mean([m['idf1'] for m in ms]):.4f}  switches "
                  f"{sum(m['num_switches'] for m in ms):.0f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, 6 simulated minutes")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--seeds", type=int, default=0, metavar="N",
                    help="only darkpath's accuracy over seeds 1..N (150 steps each)")
    args = ap.parse_args()
    if args.seeds:
        seeds(args.seeds, 150)
        return 0
    steps = 100 if args.quick else 300
    head_to_head(steps)
    head_to_head(steps, p_miss=0.05, clutter=1.0)
    scaling(60 if args.quick else 150)
    if not args.no_memory:
        memory(0.1 if args.quick else 1.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

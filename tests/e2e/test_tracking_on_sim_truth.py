"""The tracker on simulated people (a guard, an intruder, ordinary walkers, a robot) in the
arena: ground truth turned into noisy measurements from two cameras (σ 0.15 m, 5 % missed,
clutter), the paper's 15 Hz frame rate."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.params import FilterParams, TrackerParams
from darkpath.fusion.synthetic import measure
from darkpath.fusion.tracker import Tracker


def truth_rows(run: Path) -> np.ndarray:
    with (run / "truth.csv").open() as fh:
        rows = [(float(r["t"]), float(r["actor_id"]), float(r["x"]), float(r["y"]))
                for r in csv.DictReader(fh)]
    return np.array(rows)


@pytest.mark.parametrize("label,seed", [("covert", 201), ("overt", 202)])
def test_mota_and_idf1_on_simulated_people(tmp_path: Path, label: str, seed: int) -> None:
    from darkpath.sim.experiment import make_run

    run = make_run(tmp_path / "run", site="arena", label=label, seed=seed, walkers=2, robots=1, render=False)
    truth = truth_rows(run)
    assert len(np.unique(truth[:, 1])) >= 4
    x0, y0 = truth[:, 2].min() - 0.5, truth[:, 3].min() - 0.5
    x1, y1 = truth[:, 2].max() + 0.5, truth[:, 3].max() + 0.5
    rng = np.random.default_rng(seed)
    batches = measure(truth, rng, cameras={"cam0": 0.0, "cam1": 0.013}, sigma=0.15, p_miss=0.05,
                      clutter_per_frame=0.3, area=(x0, y0, x1, y1))
    tracker = Tracker(TrackerParams(filter=FilterParams(seed=seed)))
    out = []
    for b in batches:  # a cycle on every arrival, as the fusion service and replays do
        tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        out.append(tracker.cycle(b.t).rows())
    out.append(tracker.cycle(batches[-1].t + 1.0).rows())
    tracks = np.concatenate(out)
    m = evaluate(truth, tracks, threshold_m=1.0)
    print(f"{label}: MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} HOTA {m['hota']:.3f}")
    assert m["mota"] >= 0.95
    assert m["idf1"] >= 0.9

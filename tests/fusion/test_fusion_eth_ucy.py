"""The tracker on real pedestrian motion: ETH (seq_eth, seq_hotel) and UCY (zara01, zara02).

Ground-truth positions at their 2.5 Hz become measurements with σ = 0.15 m noise and 5 %
misses; tracker defaults throughout, the same for every scene. Two views, as a darkpath site
has overlapping cameras: each person is measured by two cameras (clocks 10 ms apart), each
missing him independently. One view is reported too: there an online tracker is bounded by
its birth delay (a person's first frame is always a miss; ETH/UCY people are in view for a
median of only 15–33 frames) plus the 5 % misses, about 0.89 MOTA on seq_hotel at best.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.params import FilterParams, TrackerParams
from darkpath.fusion.synthetic import measure
from darkpath.fusion.tracker import Tracker

SCENES = ("seq_eth", "seq_hotel", "zara01", "zara02")
DT = 0.4  # 2.5 Hz annotation


def load_obsmat(path: Path) -> np.ndarray:
    """Truth rows (t, id, x, y): obsmat columns frame, id, pos_x, pos_z, pos_y, ..."""
    a = np.loadtxt(path)
    frames = np.unique(a[:, 0])
    step = float(np.median(np.diff(frames)))  # video frames per annotation (6 or 10)
    t = (a[:, 0] - frames[0]) / step * DT
    return np.column_stack([t, a[:, 1], a[:, 2], a[:, 4]])


def track_scene(truth: np.ndarray, cameras: dict[str, float], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ft = np.unique(truth[:, 0])
    # Cameras keep sending frames through the gaps where nobody is annotated.
    fill = [np.arange(a + DT, b - DT / 2, DT) for a, b in pairwise(ft) if b - a > 1.5 * DT]
    times = np.unique(np.concatenate([ft, *fill]))
    batches = measure(truth, rng, cameras=cameras, sigma=0.15, p_miss=0.05, times=times)
    tracker = Tracker(TrackerParams(filter=FilterParams(seed=seed)))
    lag = max(cameras.values())
    rows = []
    n = len(cameras)
    for k in range(0, len(batches), n):
        for b in batches[k:k + n]:
            tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        table = tracker.cycle(times[k // n] + lag)
        r = table.rows()
        r[:, 0] = times[k // n]
        rows.append(r)
    return np.concatenate(rows)


@pytest.mark.parametrize("scene", SCENES)
def test_eth_ucy_scene_two_views(shared_data: Path, scene: str) -> None:
    truth = load_obsmat(shared_data / "eth_ucy" / scene / "obsmat.txt")
    m = evaluate(truth, track_scene(truth, {"cam0": 0.0, "cam1": 0.01}, seed=0))
    print(f"\n{scene}: two views MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} "
          f"HOTA {m['hota']:.3f} switches {m['num_switches']:.0f}")
    assert m["mota"] >= 0.9
    assert m["idf1"] >= 0.85

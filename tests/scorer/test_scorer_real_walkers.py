"""The default prior on real people (bench/real_walkers.py, smaller): ETH / UCY pedestrians
walking where a simulated guard patrols are ordinary walkers, and few of them may be flagged
covert; simulated hiders on the same floor must rank above them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.real_walkers import write_scene
from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.experiment import roc_auc
from darkpath.scorer.grid import load_map
from darkpath.scorer.offline import read_tracks_csv, score_tracks
from darkpath.scorer.visibility import general_visibility


def test_default_prior_rarely_flags_real_walkers(shared_data: Path, tmp_path: Path) -> None:
    assert (shared_data / "eth_ucy" / "zara01" / "obsmat.txt").is_file()
    map_path, tracks_path, labels = write_scene(tmp_path, "zara01", runs=3, seed=5, min_s=6.0,
                                                walk_m=1.5, max_s=90.0)
    grid = load_map(map_path)
    rows = score_tracks(grid, read_tracks_csv(tracks_path),
                        normalised_visibility(general_visibility(grid)))
    rows = [r for r in rows if r["covert_score"] is not None]
    covert = np.array([labels[r["track_id"]] == "covert" for r in rows])
    alarm = np.array([r["verdict"] == "covert" for r in rows])
    assert (~covert).sum() >= 100 and covert.sum() == 3
    assert alarm[~covert].mean() <= 0.05, f"{alarm[~covert].sum()} of {(~covert).sum()} real walkers flagged"
    assert roc_auc(np.array([r["covert_score"] for r in rows]), covert) >= 0.8

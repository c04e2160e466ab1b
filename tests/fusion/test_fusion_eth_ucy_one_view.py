"""ETH/UCY with a single view (see test_fusion_eth_ucy.py): reported per scene; the bound is
the birth delay plus the 5 % misses, so the assertion is a regression floor, not 0.9."""

from __future__ import annotations

from pathlib import Path

import pytest

from darkpath.fusion.evaluation import evaluate
from tests.fusion.test_fusion_eth_ucy import SCENES, load_obsmat, track_scene


@pytest.mark.parametrize("scene", SCENES)
def test_eth_ucy_scene_one_view(shared_data: Path, scene: str) -> None:
    truth = load_obsmat(shared_data / "eth_ucy" / scene / "obsmat.txt")
    m = evaluate(truth, track_scene(truth, {"cam0": 0.0}, seed=0))
    print(f"\n{scene}: one view MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} "
          f"HOTA {m['hota']:.3f} switches {m['num_switches']:.0f}")
    assert m["mota"] >= 0.85
    assert m["idf1"] >= 0.8

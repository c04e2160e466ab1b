"""Simulator runs shared by the end-to-end tests (generated once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

# seeds outside the demo's experiment (seed 0: runs 1-16) and its calibration set (seed 7)
COVERT_SEED = 101
OVERT_SEED = 102


@pytest.fixture(scope="session")
def e2e_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from darkpath.sim.experiment import make_run

    root = tmp_path_factory.mktemp("e2e_runs")
    return {
        "covert": make_run(root / "covert", site="arena", label="covert", seed=COVERT_SEED),
        "overt": make_run(root / "overt", site="arena", label="overt", seed=OVERT_SEED),
    }

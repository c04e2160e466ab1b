"""Shared fixtures: where ../shared/data is, and skipping cleanly when it is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

from darkpath.launcher import free_port

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data; tests that need it skip (saying so) where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent on this machine")
    return SHARED_DATA


def write_minimal_site(folder: Path, port: int, site: str = "t", cameras: dict | None = None) -> Path:
    """A valid site file with a small map and a router on 127.0.0.1:<port>."""
    import numpy as np
    import yaml

    from darkpath.scorer.grid import OccupancyGrid, save_map

    folder.mkdir(parents=True, exist_ok=True)
    occ = np.zeros((40, 50), bool)
    occ[10:20, 10:20] = True
    save_map(OccupancyGrid(occ, 0.1, (0.0, 0.0)), folder / "map.yaml")
    endpoint = f"tcp/127.0.0.1:{port}"
    data = {
        "site": site,
        "zenoh": {"connect": [endpoint], "router_listen": [endpoint]},
        "map": {"path": "map.yaml"},
        "cameras": cameras or {},
        "robot": {"enabled": False},
    }
    path = folder / "site.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture()
def site_file(tmp_path: Path) -> Path:
    """A minimal site on a free loopback port."""
    return write_minimal_site(tmp_path / "site", free_port())

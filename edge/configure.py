"""Site configuration -> the edge pipeline (the boundary between pydantic and the core)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from darkpath.edge.pipeline import EdgeParams
from darkpath.schemas.config import CameraConfig, SiteConfig


def site_occupancy(site: SiteConfig) -> tuple[np.ndarray, float, tuple[float, float]] | None:
    """The site map as (occupied, resolution, origin) for the hidden-foot test; None when the
    map file is absent (a camera can run before the site is mapped)."""
    from darkpath.scorer.grid import load_map

    if site.map is None or not Path(site.map.path).exists():
        return None
    grid = load_map(site.map.path)
    return np.asarray(grid.occupied, bool), float(grid.resolution), grid.origin


def edge_params(cam: CameraConfig, site: SiteConfig | None = None) -> EdgeParams:
    """``site`` adds its map's obstacles (edge/occluders.py)."""
    occupancy = site_occupancy(site) if site is not None else None
    return EdgeParams.from_camera(cam, occupancy)

"""Site configuration -> scorer core objects (the boundary between pydantic and the core)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from darkpath.schemas.config import ScorerConfig, SiteConfig
from darkpath.scorer.classifier import Calibration
from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.grid import OccupancyGrid, load_map
from darkpath.scorer.metrics import MetricParams
from darkpath.scorer.online import OnlineParams, OnlineScorer
from darkpath.scorer.visibility import load_or_build_general_visibility


def metric_params(cfg: ScorerConfig) -> MetricParams:
    return MetricParams(
        fov=math.radians(cfg.fov_deg),
        max_range=cfg.max_range_m,
        d_max=cfg.proximity_d_max_m,
        alpha=cfg.dark_path_alpha,
    )


def online_params(cfg: ScorerConfig) -> OnlineParams:
    return OnlineParams(
        metric=metric_params(cfg),
        min_duration_s=cfg.min_track_s,
        alert_margin=cfg.alert_margin,
        guard_evidence_threshold=cfg.friendly_threshold,
        second_entry_is_intruder=cfg.role_rule == "second_entity",
        intercept_horizon_s=cfg.intercept_lookahead_s,
    )


def calibration(cfg: ScorerConfig) -> Calibration:
    """The calibrated classifier if the site names one, else the default prior; the site's
    threshold, where set, replaces its own."""
    cal = Calibration.load(cfg.calibration) if cfg.calibration is not None else Calibration.default()
    return cal if cfg.threshold is None else replace(cal, threshold=cfg.threshold)


def site_grid_and_visibility(
    site: SiteConfig, progress: Callable[[float], None] | None = None
) -> tuple[OccupancyGrid, np.ndarray]:
    grid = load_map(site.require_map("the scorer").path)
    assert site.scorer.visibility_cache is not None
    vis = load_or_build_general_visibility(grid, site.scorer.visibility_cache, progress)
    return grid, vis


def online_scorer(site: SiteConfig, grid: OccupancyGrid, general_vis: np.ndarray) -> OnlineScorer:
    return OnlineScorer(
        grid, normalised_visibility(general_vis), calibration(site.scorer), online_params(site.scorer)
    )

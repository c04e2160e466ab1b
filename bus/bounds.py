"""Where and when a site's messages may be: the map's extent plus a margin, a window of now.

A message whose coordinates fall outside the extent, or whose time is too old or too far ahead
of the receiver's clock, is invalid (counted and dropped by the receiving service): nothing
outside the site, or replayed from the past, drives tracks, scores or the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from darkpath.schemas.config import SiteConfig
from darkpath.scorer.grid import load_map


@dataclass(frozen=True)
class SiteBounds:
    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool for (N,2) points (NaN is outside)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        x, y = xy[:, 0], xy[:, 1]
        return (x >= self.x_min) & (x <= self.x_max) & (y >= self.y_min) & (y <= self.y_max)

    def contains(self, x: float, y: float) -> bool:
        return bool(self.inside(np.array([[x, y]]))[0])


@dataclass(frozen=True)
class TimeWindow:
    """The times a receiver accepts: no older than ``max_age_s`` and no more than ``max_ahead_s``
    (the hosts' clock skew) ahead of its clock."""

    max_age_s: float
    max_ahead_s: float

    def problem(self, t: float, now: float) -> str | None:
        """``"future"``, ``"stale"``, or None when ``t`` is inside the window of ``now``."""
        if t > now + self.max_ahead_s:
            return "future"
        if t < now - self.max_age_s:
            return "stale"
        return None


def site_bounds(site: SiteConfig) -> SiteBounds:
    """The map's extent grown by ``map.margin_m`` on every side."""
    mp = site.require_map("the site bounds")
    x0, x1, y0, y1 = load_map(mp.path).extent
    m = mp.margin_m
    return SiteBounds(x0 - m, y0 - m, x1 + m, y1 + m)

"""Site configuration -> the tracker (the boundary between pydantic and the core)."""

from __future__ import annotations

from darkpath.fusion.tracker import Tracker, TrackerParams
from darkpath.schemas.config import SiteConfig


def tracker_from_site(site: SiteConfig) -> Tracker:
    return Tracker(TrackerParams(**site.fusion.tracker_overrides()))

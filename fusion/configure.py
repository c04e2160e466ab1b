"""Site configuration -> the tracker (the boundary between pydantic and the core)."""

from __future__ import annotations

from fusion.tracker import Tracker, TrackerParams
from schemas.config import SiteConfig


def tracker_from_site(site: SiteConfig) -> Tracker:
    return Tracker(TrackerParams(**site.fusion.tracker_overrides()))

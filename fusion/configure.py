"""Site configuration -> the tracker (the site's fusion section is the tracker's params)."""

from __future__ import annotations

from darkpath.fusion.tracker import Tracker
from darkpath.schemas.config import SiteConfig


def tracker_from_site(site: SiteConfig) -> Tracker:
    return Tracker(site.fusion)

"""Site configuration -> the tracker (the site's fusion section is the tracker's params; its
cameras' ground calibration is the occlusion hold's geometry)."""

from __future__ import annotations

from darkpath.edge.pipeline import EdgeConfigError, EdgeParams
from darkpath.fusion.occlusion import CameraView, OcclusionHold
from darkpath.fusion.tracker import Tracker
from darkpath.schemas.config import SiteConfig


def camera_views(site: SiteConfig) -> dict[str, CameraView]:
    """Each camera's ground -> image mapping, from the homography its edge uses; a camera whose
    calibration does not fit is left out (nobody is held for it)."""
    views = {}
    for name, cam in site.cameras.items():
        try:
            e = EdgeParams.from_camera(cam)
        except EdgeConfigError:
            continue
        if e.homography is not None:
            views[name] = CameraView.from_homography(e.homography, e.intrinsics, cam.image_size)
    return views


def tracker_from_site(site: SiteConfig) -> Tracker:
    """The site's tracker; with the occlusion hold only when it is on (``hold_s`` > 0)."""
    hold = site.fusion.occlusion
    return Tracker(site.fusion, occlusion=OcclusionHold(camera_views(site), hold)
                   if hold.hold_s > 0 else None)

"""People (and the robot) as a few solid parts: elliptic cylinders and spheres.

Every part is a point cloud on its surface; the renderer projects the cloud and fills its convex
hull, so perspective and lens distortion come from the camera model alone. Sizes are those of
an adult: about 1.7 m upright, about 1.1 m crouched (scaled by each actor's height factor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Appearance", "body_parts", "shadow_outline"]

_ANG = np.linspace(0, 2 * np.pi, 12, endpoint=False)
_CIRCLE = np.stack([np.cos(_ANG), np.sin(_ANG)], -1)  # (12, 2) in (forward, lateral)
_lat = np.array([-0.6, 0.0, 0.6])
_SPHERE = np.concatenate([
    np.stack([np.cos(_ANG)[None] * np.cos(_lat)[:, None], np.sin(_ANG)[None] * np.cos(_lat)[:, None],
              np.repeat(np.sin(_lat)[:, None], 12, 1)], -1).reshape(-1, 3),
    np.array([[0, 0, 1.0], [0, 0, -1.0]]),
])  # (38, 3) unit sphere

PART_POINTS = 2 * len(_CIRCLE)  # every part is padded to this many points
_SPHERE_PTS = _SPHERE[np.linspace(0, len(_SPHERE) - 1, PART_POINTS).astype(int)]


@dataclass(frozen=True)
class Appearance:
    """Clothing colours (BGR) and size of one actor."""

    shirt: tuple[int, int, int]
    trousers: tuple[int, int, int]
    sleeves: tuple[int, int, int]
    skin: tuple[int, int, int]
    hair: tuple[int, int, int]
    height: float = 1.0  # scale factor on the nominal 1.72 m
    kind: str = "person"  # person | robot


def _cylinder(bottom: np.ndarray, top: np.ndarray, r_fwd: float, r_lat: float) -> np.ndarray:
    ring = np.concatenate([_CIRCLE * [r_fwd, r_lat], np.zeros((len(_CIRCLE), 1))], 1)
    return np.concatenate([ring + bottom, ring + top])


def _sphere(centre: np.ndarray, r: float) -> np.ndarray:
    return _SPHERE_PTS * r + centre


def body_parts(
    app: Appearance, crouched: bool, gait: float, stride: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parts in the actor's own frame (x forward, y left, z up, metres).

    Returns points (P, PART_POINTS, 3), centres (P, 3), colours (P, 3) BGR; parts are listed
    in drawing order for a camera behind the actor (back to front is settled per camera by the
    renderer from the centres).
    """
    s = app.height
    sw = stride * np.sin(gait)
    if app.kind == "robot":
        base = _cylinder(np.array([0, 0, 0.04]), np.array([0, 0, 0.36]), 0.26, 0.26)
        plate = _cylinder(np.array([0, 0, 0.36]), np.array([0, 0, 0.40]), 0.22, 0.22)
        mast = _cylinder(np.array([-0.08, 0, 0.40]), np.array([-0.08, 0, 0.62]), 0.05, 0.05)
        pts = np.stack([base, plate, mast])
        cols = np.array([app.trousers, app.shirt, app.sleeves], float)
        return pts, pts.mean(1), cols
    if not crouched:
        parts = [
            (_cylinder(np.array([sw, 0.1, 0.0]), np.array([0, 0.1, 0.86]), 0.08, 0.08) * s,
             app.trousers),
            (_cylinder(np.array([-sw, -0.1, 0.0]), np.array([0, -0.1, 0.86]), 0.08, 0.08) * s,
             app.trousers),
            (_cylinder(np.array([0, 0, 0.82]), np.array([0, 0, 1.46]), 0.12, 0.19) * s,
             app.shirt),
            (_cylinder(np.array([-0.6 * sw, 0.25, 0.86]), np.array([0, 0.24, 1.42]), 0.05, 0.05)
             * s, app.sleeves),
            (_cylinder(np.array([0.6 * sw, -0.25, 0.86]), np.array([0, -0.24, 1.42]), 0.05, 0.05)
             * s, app.sleeves),
            (_sphere(np.array([0, 0, 1.6]), 0.11) * s, app.skin),
            (_sphere(np.array([-0.02, 0, 1.63]), 0.095) * s, app.hair),
        ]
    else:
        k = 0.5 * sw
        parts = [
            (_cylinder(np.array([0.12 + k, 0.11, 0.0]), np.array([-0.02, 0.1, 0.5]), 0.09, 0.09)
             * s, app.trousers),
            (_cylinder(np.array([0.12 - k, -0.11, 0.0]), np.array([-0.02, -0.1, 0.5]), 0.09,
                       0.09) * s, app.trousers),
            (_cylinder(np.array([0, 0, 0.48]), np.array([0.2, 0, 0.9]), 0.13, 0.19) * s,
             app.shirt),
            (_cylinder(np.array([0.32, 0.24, 0.5]), np.array([0.2, 0.24, 0.88]), 0.05, 0.05) * s,
             app.sleeves),
            (_cylinder(np.array([0.32, -0.24, 0.5]), np.array([0.2, -0.24, 0.88]), 0.05, 0.05)
             * s, app.sleeves),
            (_sphere(np.array([0.3, 0, 0.98]), 0.11) * s, app.skin),
            (_sphere(np.array([0.28, 0, 1.01]), 0.095) * s, app.hair),
        ]
    pts = np.stack([p for p, _ in parts])
    cols = np.array([c for _, c in parts], float)
    return pts, pts.mean(1), cols


def shadow_outline(crouched: bool, robot: bool = False) -> np.ndarray:
    """(16, 2) outline of the soft floor shadow in the actor's frame (overhead lighting)."""
    a, b = (0.34, 0.26) if robot else ((0.42, 0.3) if crouched else (0.32, 0.26))
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    return np.stack([a * np.cos(ang) + 0.04, b * np.sin(ang) - 0.03], -1)

"""What `darkpath check-config` checks beyond the schema: what would fail later, at start-up.

The map loads and its image matches its YAML; every camera's ground calibration gives a usable
homography (ground points not degenerate); on a secured site, the certificates present are the
site CA's and each key is its certificate's.
"""

from __future__ import annotations

import numpy as np

from darkpath.bus import credentials
from darkpath.schemas.config import SiteConfig

MIN_DET = 1e-12


def map_problems(site: SiteConfig, map_needed: bool = True) -> list[str]:
    """``map_needed`` False: a camera host, whose edge runs without the map if it lacks it."""
    from darkpath.scorer.grid import MapError, load_map

    if site.map is None or (not map_needed and not site.map.path.is_file()):
        return []
    try:
        grid = load_map(site.map.path)
    except MapError as exc:
        return [f"map.path: {exc}"]
    except Exception as exc:  # a corrupt image can fail inside OpenCV or numpy
        return [f"map.path: {site.map.path}: cannot load: {type(exc).__name__}: {exc}"]
    problems = []
    if not (np.isfinite(grid.resolution) and grid.resolution > 0):
        problems.append(f"map.path: {site.map.path}: resolution {grid.resolution} must be > 0")
    if not all(np.isfinite(grid.origin)):
        problems.append(f"map.path: {site.map.path}: origin {grid.origin} must be finite")
    if min(grid.shape) < 2:
        problems.append(f"map.path: {site.map.path}: the image is {grid.shape[1]}x{grid.shape[0]} cells")
    elif grid.occupied.all():
        problems.append(f"map.path: {site.map.path}: no free cell (check negate and the thresholds)")
    return problems


def camera_problems(site: SiteConfig) -> list[str]:
    from darkpath.edge.configure import edge_params

    problems = []
    for name, cam in site.cameras.items():
        if cam.homography is not None:
            H = np.asarray(cam.homography, np.float64)
            if not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < MIN_DET:
                problems.append(f"cameras.{name}.homography: singular or not finite")
                continue
        try:
            edge_params(cam, site)
        except Exception as exc:  # the edge would fail the same way at start
            problems.append(f"cameras.{name}: {exc}")
    return problems


def credential_problems(site: SiteConfig) -> tuple[list[str], list[str]]:
    """(problems, identities found) of a secured site's security folder."""
    if not site.zenoh.secured:
        return [], []
    folder = site.zenoh.security.dir
    if not credentials.ca_certificate(folder).is_file():
        return [f"zenoh.security.dir: no site CA in {folder} (run `darkpath secure init --site SITE`)"], []
    names = [credentials.ROUTER, *credentials.ROLES,
             *(credentials.camera_identity(c) for c in site.cameras)]
    present = [n for n in names if credentials.identity(folder, n).certificate.is_file()]
    problems = [f"zenoh.security: {p}" for n in present for p in credentials.check_identity(folder, n)]
    if not present:
        problems.append(f"zenoh.security.dir: no identity's certificate in {folder}")
    return problems, present


def site_problems(site: SiteConfig, map_needed: bool = True) -> tuple[list[str], list[str]]:
    """(problems, notes) of a schema-valid site (``map_needed``: see map_problems)."""
    cred, present = credential_problems(site)
    notes = []
    if site.zenoh.secured:
        notes.append(f"security: mutual TLS and the router's ACL; identities here: {', '.join(present)}")
    else:
        notes.append("security: OFF — anyone who reaches the router may publish "
                     "(`darkpath secure init --site SITE`)")
    return map_problems(site, map_needed) + camera_problems(site) + cred, notes

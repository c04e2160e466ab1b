"""bench/ground_noise.py: the edge's per-blob ground covariance (edge/ground_noise.py) on a run.

    python bench/ground_noise.py RUN --blobs BLOBS.csv [--ratio 0.1] [--hidden-ratio 0.5]
        [--floor 0.2] [--set gate.sigma=0.3]

RUN is a `darkpath sim run` folder, BLOBS its `darkpath replay --blobs-csv` file (foot pixel
u, v and ground x, y per blob). For each blob the covariance is computed from the camera's
calibration in RUN/site.yaml as the edge computes it. Prints
1. how well it describes the blobs' real errors: each blob against the nearest person (truth,
   within 3 m), the squared Mahalanobis distance d² (a right model: median 1.39, 95 % under
   5.99), seen and hidden feet apart, by the person's distance band;
2. the tracker on the blobs with σ_m² I (today) and with the covariances (MOTA / IDF1 at 1 m).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from office_loss import _params, score

from darkpath.edge.configure import edge_params
from darkpath.edge.foot import CameraGeometry
from darkpath.edge.ground_noise import blob_covariance
from darkpath.fusion.params import TrackerParams
from darkpath.fusion.tracker import Tracker
from darkpath.schemas.config import FootConfig, load_site


def covariances(run: Path, blobs: pd.DataFrame, ratio: float, hidden_ratio: float,
                floor: float) -> np.ndarray:
    """Each blob's covariance as its camera's edge computes it (edge/ground_noise.py)."""
    site = load_site(run / "site.yaml", check_files=False)
    R = np.full((len(blobs), 2, 2), np.nan)
    for name, cam in site.cameras.items():
        sel = np.flatnonzero((blobs.camera == name).to_numpy())
        if sel.size == 0:
            continue
        ep = edge_params(cam, site)
        assert ep.homography is not None and ep.intrinsics is not None
        H = ep.homography
        geo = CameraGeometry.from_homography(H, ep.intrinsics.camera_matrix)
        raw = blobs[["u", "v"]].to_numpy()[sel]
        ground = blobs[["x", "y"]].to_numpy()[sel]
        foot = FootConfig(noise_ratio=ratio, hidden_noise_ratio=hidden_ratio, noise_floor_m=floor)
        R[sel] = blob_covariance(foot, geo, H, np.linalg.inv(H), ep.intrinsics, raw, ground,
                                 blobs.hidden.to_numpy()[sel])
    return R


def calibration(blobs: pd.DataFrame, R: np.ndarray, truth: pd.DataFrame) -> pd.DataFrame:
    by_frame = {f: d[["x", "y"]].to_numpy() for f, d in truth.groupby("frame")}
    d2, err, hid, sd = [], [], [], []
    xy = blobs[["x", "y"]].to_numpy()
    for i, f in enumerate(blobs.frame.to_numpy()):
        p = by_frame.get(f)
        if p is None or not np.isfinite(R[i]).all():
            continue
        dist = np.hypot(*(p - xy[i]).T)
        j = int(np.argmin(dist))
        if dist[j] > 3.0:
            continue
        r = xy[i] - p[j]
        d2.append(float(r @ np.linalg.solve(R[i], r)))
        err.append(float(dist[j]))
        hid.append(bool(blobs.hidden.iat[i]))
        sd.append(float(np.sqrt(np.linalg.eigvalsh(R[i])[-1])))
    df = pd.DataFrame({"d2": d2, "err": err, "hidden": hid, "sd_max": sd})
    df["band"] = pd.cut(df.sd_max, [0, 0.2, 0.5, 1.0, 100])
    return df.groupby(["hidden", "band"], observed=True).agg(
        n=("d2", "size"), err_med=("err", "median"), sd_max_med=("sd_max", "median"),
        d2_med=("d2", "median"), under_5_99=("d2", lambda x: float(np.mean(x < 5.99))))


def track(blobs: pd.DataFrame, R: np.ndarray | None, cameras: list[str], params: TrackerParams,
          fps: float) -> pd.DataFrame:
    tr = Tracker(params)
    groups = {k: v for k, v in blobs.groupby(["frame", "camera"]).indices.items()}
    out = []
    frames = blobs.frame.to_numpy()
    xy, hid = blobs[["x", "y"]].to_numpy(), blobs.hidden.to_numpy()
    for f in range(int(frames.min()), int(frames.max()) + 1):
        t = f / fps
        for c in cameras:
            idx = groups.get((f, c), np.zeros(0, np.int64))
            tr.push(c, f, t, xy[idx], None, hid[idx], 0, None,
                    None if R is None else R[idx])
        out.append(tr.cycle(t).rows())
    rows = np.concatenate(out) if out else np.zeros((0, 4))
    return pd.DataFrame(rows, columns=["t", "track_id", "x", "y"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--blobs", type=Path, required=True)
    ap.add_argument("--ratio", type=float, default=0.1)
    ap.add_argument("--hidden-ratio", type=float, default=0.5)
    ap.add_argument("--floor", type=float, default=0.2)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.NAME=VALUE")
    ap.add_argument("--skip-base", action="store_true", help="do not run the tracker without R")
    a = ap.parse_args()
    site_cams = sorted(load_site(a.run / "site.yaml", check_files=False).cameras)
    truth = pd.read_csv(a.run / "truth.csv")
    fps = 15.0
    blobs = pd.read_csv(a.blobs, keep_default_na=False)
    blobs["frame"] = np.round(blobs.t * fps).astype(int)
    blobs["hidden"] = blobs["flags"].astype(str).str.contains("hidden")
    R = covariances(a.run, blobs, a.ratio, a.hidden_ratio, a.floor)
    ok = np.isfinite(R).all(axis=(1, 2))
    pd.set_option("display.width", 160)
    print(f"== 1. covariance against the real error (ratio {a.ratio}, hidden {a.hidden_ratio}, "
          f"floor {a.floor} m; {int((~ok).sum())} of {len(R)} blobs without one)")
    print(calibration(blobs, R, truth).round(3).to_string())
    params = _params(a.set)
    if not a.skip_base:
        print("== 2. tracker, sigma_m^2 I:", score(truth, track(blobs, None, site_cams, params, fps)))
    R = np.where(ok[:, None, None], R, params.gate.sigma**2 * np.eye(2))
    print("== 2. tracker, edge covariance:", score(truth, track(blobs, R, site_cams, params, fps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

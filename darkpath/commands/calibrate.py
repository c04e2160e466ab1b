"""`darkpath calibrate intrinsics|ground`: calibrate a camera and write its site-YAML section.

intrinsics IMAGES... : chessboard views → K, distortion, RMS reprojection error (px).
ground POINTS.csv    : marked pairs (columns u,v,x,y in any case: raw pixel, ground metres) →
                       H by the paper's DLT (RANSAC beyond four pairs), reprojection error in m.

Only the camera's keys are rewritten (darkpath/siteedit.py, a ruamel.yaml round trip): the rest
of the site file keeps its comments and layout.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from darkpath.edge.calibration import (
    CalibrationError,
    CameraIntrinsics,
    calibrate_intrinsics,
    fit_homography,
    undistort_points,
)

EXIT_BAD_INPUT = 2


class CalibrateInputError(ValueError):
    """Unusable command input (file, CSV columns, board size); exit code 2."""


def add_parser(sub: Any) -> None:
    p = sub.add_parser("calibrate", help="calibrate a camera: intrinsics (chessboard) or "
                       "ground homography (marked points)")
    csub = p.add_subparsers(dest="calibrate_what", required=True)

    pi = csub.add_parser("intrinsics", help="K and lens distortion from chessboard images")
    pi.add_argument("images", nargs="+", help="chessboard images (one camera, one size)")
    pi.add_argument("--board", default="9x6",
                    help="inner corners per row x per column (default 9x6)")
    pi.add_argument("--square", type=float, default=0.025,
                    help="square side in metres (default 0.025)")
    pi.add_argument("--fisheye", action="store_true", help="fit the fisheye (k1..k4) model")
    pi.add_argument("--site", help="site YAML to write cameras.<C>.intrinsics into")
    pi.add_argument("--camera", help="camera name in the site YAML")
    pi.set_defaults(func=run)

    pg = csub.add_parser("ground", help="ground-plane homography from marked point pairs")
    pg.add_argument("points", help="CSV with columns u,v,x,y (raw pixel; ground metres)")
    pg.add_argument("--site", required=True, help="site YAML (read for intrinsics, written)")
    pg.add_argument("--camera", required=True, help="camera name in the site YAML")
    pg.add_argument("--ransac-threshold", type=float, default=0.15,
                    help="RANSAC inlier distance on the ground, metres (default 0.15)")
    pg.set_defaults(func=run)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        if args.calibrate_what == "intrinsics":
            return _intrinsics(args)
        return _ground(args)
    except (CalibrationError, CalibrateInputError) as exc:
        print(f"darkpath calibrate: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _parse_board(s: str) -> tuple[int, int]:
    try:
        c, r = (int(v) for v in s.lower().split("x"))
    except ValueError:
        raise CalibrateInputError(f"--board must look like 9x6, got {s!r}") from None
    if c < 2 or r < 2:
        raise CalibrateInputError(f"--board needs at least 2x2 inner corners, got {s!r}")
    return c, r


def _load_site(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CalibrateInputError(f"site file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise CalibrateInputError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise CalibrateInputError(f"{path} must hold a mapping at the top level")
    return data


def _camera_section(site: dict[str, Any], camera: str, path: Path) -> dict[str, Any]:
    cams = site.get("cameras")
    if not isinstance(cams, dict) or camera not in cams:
        names = ", ".join(cams) if isinstance(cams, dict) else "(none)"
        raise CalibrateInputError(f"{path}: no camera {camera!r} under cameras "
                                  f"(cameras: {names})")
    if cams[camera] is None:
        cams[camera] = {}
    if not isinstance(cams[camera], dict):
        raise CalibrateInputError(f"{path}: cameras.{camera} must be a mapping")
    return cams[camera]


def _flow(value: Any) -> Any:
    """Lists of numbers and small mappings written inline, as the example site writes them."""
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    if isinstance(value, dict):
        m = CommentedMap((k, _flow(v)) for k, v in value.items())
        m.fa.set_flow_style()
        return m
    if isinstance(value, (list, tuple)):
        s = CommentedSeq(_flow(v) for v in value)
        if all(not isinstance(v, (dict, list, tuple)) for v in value):
            s.fa.set_flow_style()
        return s
    return value


def _save_camera(path: Path, camera: str, values: dict[str, Any]) -> None:
    """Set ``cameras.<camera>.<key>`` for each of ``values``, keeping the rest of the file."""
    from darkpath.siteedit import edit_site, section

    def change(data: Any) -> None:
        cam = section(data, "cameras", camera)
        for k, v in values.items():
            cam[k] = _flow(v)

    edit_site(path, change)


def _intrinsics(args: argparse.Namespace) -> int:
    board = _parse_board(args.board)
    if args.square <= 0:
        raise CalibrateInputError(f"--square must be > 0, got {args.square}")
    if bool(args.site) != bool(args.camera):
        raise CalibrateInputError("--site and --camera go together")
    site = None
    if args.site:
        site = _load_site(Path(args.site))
        _camera_section(site, args.camera, Path(args.site))
    images, names = [], []
    for name in args.images:
        img = cv2.imread(name, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise CalibrateInputError(f"cannot read image {name}")
        images.append(img)
        names.append(name)

    def progress(done: int, total: int) -> None:
        print(f"\rfinding the board: {100 * done // total}%", end="", file=sys.stderr)

    fit = calibrate_intrinsics(images, names, board=board, square=args.square,
                               fisheye=args.fisheye, progress=progress)
    print(file=sys.stderr)
    if fit.rejected:
        print(f"board not found in (skipped): {', '.join(fit.rejected)}", file=sys.stderr)
    K, D = fit.intrinsics.camera_matrix, fit.intrinsics.distortion
    np.set_printoptions(precision=6, suppress=True)
    print(f"views used: {len(fit.used)} of {len(names)}; image size "
          f"{fit.image_size[0]}x{fit.image_size[1]}; model {fit.intrinsics.model}")
    print(f"K =\n{K}")
    print(f"distortion = {D}")
    print(f"RMS reprojection error = {fit.rms_px:.4f} px")
    if site is not None:
        cam = _camera_section(site, args.camera, Path(args.site))
        values: dict[str, Any] = {"intrinsics": fit.intrinsics.to_mapping()}
        if "image_size" not in cam:
            values["image_size"] = list(fit.image_size)
        _save_camera(Path(args.site), args.camera, values)
        print(f"wrote cameras.{args.camera}.intrinsics to {args.site}")
    return 0


def read_points_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) raw pixels and (N, 2) ground metres from a CSV with header u,v,x,y (any case)."""
    if not path.is_file():
        raise CalibrateInputError(f"points file {path} does not exist")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        cols = [c.strip().lower() for c in (reader.fieldnames or [])]
        missing = [c for c in ("u", "v", "x", "y") if c not in cols]
        if missing:
            raise CalibrateInputError(f"{path}: missing column(s) {', '.join(missing)}; "
                                      "the header must name u,v,x,y")
        px, gr = [], []
        for i, row in enumerate(reader, start=2):
            row = {k.strip().lower(): v for k, v in row.items() if k is not None}
            try:
                px.append((float(row["u"]), float(row["v"])))
                gr.append((float(row["x"]), float(row["y"])))
            except (TypeError, ValueError):
                raise CalibrateInputError(f"{path}:{i}: u,v,x,y must be numbers, "
                                          f"got {row}") from None
    return np.array(px, np.float64).reshape(-1, 2), np.array(gr, np.float64).reshape(-1, 2)


def _ground(args: argparse.Namespace) -> int:
    site_path = Path(args.site)
    site = _load_site(site_path)
    cam = _camera_section(site, args.camera, site_path)
    px, gr = read_points_csv(Path(args.points))
    intr = CameraIntrinsics.from_mapping(cam["intrinsics"]) if cam.get("intrinsics") else None
    und = undistort_points(px, intr)
    fit = fit_homography(und, gr, ransac_threshold_m=args.ransac_threshold)
    print(f"{len(px)} pairs, {int(fit.inliers.sum())} inliers; "
          f"{'undistorted with the camera intrinsics' if intr else 'no intrinsics: raw pixels'}")
    print("   u        v        x        y     error_m")
    for (u, v), (x, y), e, ok in zip(px, gr, fit.errors_m, fit.inliers, strict=True):
        print(f"{u:8.1f} {v:8.1f} {x:8.3f} {y:8.3f} {e:9.4f}{'' if ok else '  outlier'}")
    print(f"RMS reprojection error = {fit.rms_m:.4f} m (inliers)")
    points = [{"pixel": [float(u), float(v)], "ground": [float(x), float(y)]}
              for (u, v), (x, y) in zip(px, gr, strict=True)]
    _save_camera(site_path, args.camera, {"homography": fit.H.tolist(), "ground_points": points})
    print(f"wrote cameras.{args.camera}.homography and ground_points to {site_path}")
    return 0

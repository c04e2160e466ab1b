"""`darkpath check-config` catches what would fail at start-up: map, ground points, certificates."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from darkpath.bus.credentials import identity
from darkpath.schemas.config import load_site
from tests.conftest import ROOT
from tests.faults.harness import secure_site

GOOD_POINTS = [{"pixel": [0, 0], "ground": [0, 0]}, {"pixel": [100, 0], "ground": [1, 0]},
               {"pixel": [100, 100], "ground": [1, 1]}, {"pixel": [0, 100], "ground": [0, 1]}]


def check(site_file: Path) -> tuple[int, str]:
    p = subprocess.run([sys.executable, "-m", "darkpath", "check-config", str(site_file)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout + p.stderr


def edit(site_file: Path, **cams: object) -> None:
    data = yaml.safe_load(site_file.read_text())
    for name, cam in cams.items():
        data["cameras"][name].update(cam)
    site_file.write_text(yaml.safe_dump(data))


def test_a_good_secured_site_is_ok(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "s", cameras=("c0",))
    edit(site_file, c0={"homography": None, "ground_points": GOOD_POINTS})
    code, out = check(site_file)
    assert code == 0 and out.rstrip().endswith("ok"), out
    assert "mutual TLS" in out


def test_corrupt_or_missing_map_image(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "s", cameras=())
    pgm = load_site(site_file).require_map("the test").path.parent / "map.pgm"
    pgm.write_bytes(b"P5\n50 40\n255\n" + b"\x00" * 10)  # truncated
    code, out = check(site_file)
    assert code == 2 and "map.path" in out, out
    pgm.unlink()
    code, out = check(site_file)
    assert code == 2 and "map.path" in out and "map.pgm" in out, out


def test_collinear_ground_points(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "s", cameras=("c0",))
    line = [{"pixel": [i * 10, i * 10], "ground": [i, 0]} for i in range(5)]
    edit(site_file, c0={"homography": None, "ground_points": line})
    code, out = check(site_file)
    assert code == 2 and "cameras.c0" in out and "collinear" in out, out


def test_certificate_that_does_not_match(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "s", cameras=("c0",))
    folder = load_site(site_file).zenoh.security.dir
    other = secure_site(tmp_path / "other", cameras=("c0",))
    theirs = identity(load_site(other).zenoh.security.dir, "core")
    identity(folder, "core").certificate.write_bytes(theirs.certificate.read_bytes())
    code, out = check(site_file)
    assert code == 2 and "not signed by the site CA" in out and "is not the key" in out, out

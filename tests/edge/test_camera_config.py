"""Bad camera sections for the edge are refused by `darkpath check-config`, naming the field."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from tests.conftest import ROOT

EXAMPLE = ROOT / "deploy" / "site.example.yaml"


def _check(tmp_path: Path, edit: Callable[[dict], None]) -> tuple[int, str]:
    site = yaml.safe_load(EXAMPLE.read_text())
    site["map"]["path"] = str(EXAMPLE.parent / site["map"]["path"])
    edit(site["cameras"]["cam0"])
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(site))
    r = subprocess.run([sys.executable, "-m", "darkpath", "check-config", str(path)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    return r.returncode, r.stdout + r.stderr


def test_the_example_with_its_mask_is_valid(tmp_path: Path) -> None:
    code, out = _check(tmp_path, lambda cam: None)
    assert code == 0, out


@pytest.mark.parametrize(("poly", "why"), [
    ([[0, 0], [700, 0], [700, 20], [0, 20]], "outside the 640x480 image"),
    ([[10, 10], [100, 100], [100, 10], [10, 100]], "self-intersecting"),
    ([[10, 10], [100, 10]], "at least 3 points"),
    ([[10, 10], [50, 10], [90, 10]], "no area"),
])
def test_bad_mask_polygons_are_refused(tmp_path: Path, poly: list, why: str) -> None:
    def edit(cam: dict) -> None:
        cam["mask"] = {"ignore": [[[5, 5], [50, 5], [50, 50]], poly]}

    code, out = _check(tmp_path, edit)
    assert code == 2
    assert "cameras.cam0" in out and "mask.ignore.1" in out and why in out, out
    assert "site.yaml" in out


@pytest.mark.parametrize("height", [0, 5.0])
def test_impossible_person_heights_are_refused(tmp_path: Path, height: float) -> None:
    code, out = _check(tmp_path, lambda cam: cam["foot"].update(person_height_m=height))
    assert code == 2
    assert "cameras.cam0.foot.person_height_m" in out, out


def test_unknown_background_model_is_refused(tmp_path: Path) -> None:
    code, out = _check(tmp_path, lambda cam: cam["background"].update(model="vibe"))
    assert code == 2
    assert "cameras.cam0.background.model" in out and "w4" in out, out

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from darkpath.fusion.params import TrackerParams
from darkpath.schemas.config import ConfigError, load_site, summary
from tests.conftest import ROOT

EXAMPLE = ROOT / "deploy" / "site.example.yaml"


def write(tmp_path: Path, data: object) -> Path:
    example = yaml.safe_load(EXAMPLE.read_text())
    example["map"]["path"] = str(EXAMPLE.parent / example["map"]["path"])
    if callable(data):
        data(example)
        data = example
    p = tmp_path / "site.yaml"
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def problems(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_site(path)
    text = str(info.value)
    assert str(path) in text, "the error must name the file"
    return text


def test_example_is_valid_and_summarised() -> None:
    cfg = load_site(EXAMPLE)
    assert cfg.site == "example" and "cam0" in cfg.cameras
    assert cfg.map is not None
    assert cfg.map.path.is_absolute() and cfg.map.path.is_file()
    text = summary(cfg)
    assert "cam0" in text and "fusion" in text and "scorer" in text


def test_missing_field(tmp_path: Path) -> None:
    text = problems(write(tmp_path, lambda d: d.pop("site")))
    assert "site: required field is missing" in text


def test_wrong_type(tmp_path: Path) -> None:
    text = problems(write(tmp_path, lambda d: d["fusion"]["filter"].update(particles="many")))
    assert "fusion.filter.particles" in text and "integer" in text


def test_fusion_settings_are_the_trackers_own(tmp_path: Path) -> None:
    cfg = load_site(write(tmp_path, lambda d: d["fusion"].update(gate={"sigma": 0.2},
                                                                 deletion={"tau": 12})))
    assert isinstance(cfg.fusion, TrackerParams)
    assert cfg.fusion.gate.sigma == 0.2 and cfg.fusion.deletion.tau == 12
    assert cfg.fusion.gate.sigmas == TrackerParams().gate.sigmas  # unset: the default
    assert "gate.sigma=0.2" in summary(cfg) and "deletion.tau=12" in summary(cfg)
    text = problems(write(tmp_path, lambda d: d["fusion"].update(gate={"sigma": -1.0})))
    assert "fusion.gate" in text and "GateParams.sigma must be > 0" in text
    text = problems(write(tmp_path, lambda d: d["fusion"]["gate"].update(width=3)))
    assert "fusion.gate.width: unknown field" in text


def test_an_old_flat_fusion_section_names_the_new_places(tmp_path: Path) -> None:
    old = {"cycle_hz": 50.0, "particles": 300, "delete_tau": 8, "measurement_sigma": None}
    text = problems(write(tmp_path, lambda d: d.update(fusion=old)))
    assert "fusion.delete_tau moved to fusion.deletion.tau" in text
    assert "fusion.particles moved to fusion.filter.particles" in text
    assert "fusion.measurement_sigma moved to fusion.gate.sigma" in text
    assert "fusion.cycle_hz is gone" in text


def test_unknown_key(tmp_path: Path) -> None:
    text = problems(write(tmp_path, lambda d: d["cameras"]["cam0"]["background"].update(kk=4)))
    assert "cameras.cam0.background.kk: unknown field" in text


def test_bad_path(tmp_path: Path) -> None:
    text = problems(write(tmp_path, lambda d: d["map"].update(path="nowhere/map.yaml")))
    assert "map.path" in text and "does not exist" in text


def test_bad_source_file(tmp_path: Path) -> None:
    text = problems(write(tmp_path, lambda d: d["cameras"]["cam0"].update(source="missing.avi")))
    assert "cameras.cam0.source" in text


def test_camera_needs_calibration(tmp_path: Path) -> None:
    def no_points(d: dict) -> None:
        d["cameras"]["cam0"]["ground_points"] = d["cameras"]["cam0"]["ground_points"][:2]

    text = problems(write(tmp_path, no_points))
    assert "cameras.cam0" in text and "ground_points" in text


def test_bad_site_name_and_yaml(tmp_path: Path) -> None:
    assert "site" in problems(write(tmp_path, lambda d: d.update(site="a/b")))
    bad = tmp_path / "broken.yaml"
    bad.write_text("site: [unclosed\n")
    assert "line" in problems(bad)
    assert "not found" in problems(tmp_path / "absent.yaml")


def test_relative_paths_resolve_against_the_file(tmp_path: Path) -> None:
    cfg = load_site(EXAMPLE)
    assert cfg.map is not None
    assert cfg.map.path == (EXAMPLE.parent / "maps" / "example.yaml").resolve()


def check_config(*args: str) -> tuple[int, str]:
    """`darkpath check-config ARGS` in a subprocess: (exit code, output)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "darkpath", "check-config", *args],
                          capture_output=True, text=True, timeout=60)
    return done.returncode, done.stdout + done.stderr


def camera_only(tmp_path: Path, video: Path) -> Path:
    """A camera host's file: the site name, the router endpoint and its own camera."""
    example = yaml.safe_load(EXAMPLE.read_text())
    cam = example["cameras"]["cam0"]
    cam["source"] = str(video)
    data = {"site": "example", "zenoh": {"connect": ["tcp/10.0.0.1:7447"]}, "cameras": {"cam0": cam}}
    p = tmp_path / "cam0.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_camera_host_file_naming_only_its_camera_passes_check_config(tmp_path: Path) -> None:
    video = tmp_path / "cam0.avi"
    video.write_bytes(b"")  # existence is what the file check asks
    code, out = check_config(str(camera_only(tmp_path, video)))
    assert code == 0, out
    assert "cam0" in out and "10.0.0.1" in out and "map: none" in out
    cfg = load_site(camera_only(tmp_path, video), cameras=["cam0"])
    assert cfg.map is None and list(cfg.cameras) == ["cam0"]
    with pytest.raises(ConfigError) as info:
        cfg.require_map("the scorer")
    assert "map" in str(info.value) and "scorer" in str(info.value)


def test_core_file_needs_the_map_and_no_camera(tmp_path: Path) -> None:
    core = write(tmp_path, lambda d: d.pop("cameras"))
    code, out = check_config(str(core), "--core")
    assert code == 0, out
    assert "cameras (0)" in out
    no_map = tmp_path / "nomap.yaml"
    no_map.write_text(yaml.safe_dump({"site": "example"}))
    code, out = check_config(str(no_map), "--core")
    assert code == 2 and "map: required field is missing" in out, out


def test_one_file_serves_every_host(tmp_path: Path) -> None:
    """Each host holds only its own camera's video: a host checks only the sources it runs."""
    here = tmp_path / "cam0.avi"
    here.write_bytes(b"")

    def two_cameras(d: dict) -> None:
        d["cameras"]["cam0"]["source"] = str(here)
        d["cameras"]["cam1"] = dict(d["cameras"]["cam0"], source=str(tmp_path / "elsewhere.avi"))

    site = write(tmp_path, two_cameras)
    assert "cameras.cam1.source" in problems(site)
    cfg = load_site(site, cameras=["cam0"])
    assert set(cfg.cameras) == {"cam0", "cam1"}
    assert load_site(site, cameras=()).cameras["cam1"].source == str(tmp_path / "elsewhere.avi")
    assert check_config(str(site), "--camera", "cam0")[0] == 0
    assert check_config(str(site), "--core")[0] == 0
    code, out = check_config(str(site), "--camera", "cam1")
    assert code == 2 and "cameras.cam1.source" in out
    code, out = check_config(str(site), "--camera", "cam9")
    assert code == 2 and "cameras.cam9: no such camera" in out
    # nor the core's map: a camera host's edge runs without it (the core still needs it)
    data = yaml.safe_load(site.read_text())
    data["map"]["path"] = str(tmp_path / "on-the-core-only.yaml")
    site.write_text(yaml.safe_dump(data))
    assert check_config(str(site), "--camera", "cam0")[0] == 0
    code, out = check_config(str(site), "--core")
    assert code == 2 and "map.path" in out


def test_shared_start_time(tmp_path: Path) -> None:
    from darkpath.schemas.config import parse_start_at

    cfg = load_site(write(tmp_path, lambda d: d.update(start_at="2026-12-16T23:00:00Z")))
    assert cfg.start_at is not None and cfg.start_at.timestamp() == 1797462000.0
    assert parse_start_at("1797462000") == parse_start_at("2026-12-16T23:00:00+00:00")
    assert "start_at" in problems(write(tmp_path, lambda d: d.update(start_at="2026-12-16T23:00:00")))
    with pytest.raises(ValueError, match="--start-at"):
        parse_start_at("tomorrow")


def test_per_host_examples_pass_check_config() -> None:
    assert check_config(str(ROOT / "deploy" / "site.camera.example.yaml"))[0] == 0
    assert check_config("--core", str(ROOT / "deploy" / "site.core.example.yaml"))[0] == 0
    code, out = check_config("--core", str(ROOT / "deploy" / "site.camera.example.yaml"))
    assert code == 2 and "map" in out, "a camera host's file is not a core's"


def test_systemd_units_run_commands_that_parse() -> None:
    """Every darkpath command line of deploy/systemd parses (%i and ${DARKPATH_SITE} filled)."""
    from darkpath.cli import build_parser

    units = sorted((ROOT / "deploy" / "systemd").glob("*.service"))
    assert units
    for unit in units:
        for line in unit.read_text().splitlines():
            if line.startswith(("ExecStart=", "ExecStartPre=")) and "bin/darkpath " in line:
                cmd = line.split("bin/darkpath ", 1)[1].replace("%i", "cam0")
                argv = cmd.replace("${DARKPATH_SITE}", "/etc/darkpath/site.yaml").split()
                build_parser().parse_args(argv)

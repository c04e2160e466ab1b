"""`darkpath scorer calibrate --simulate N --site S`: calibration without labelled runs."""

from __future__ import annotations

import argparse

import numpy as np
import yaml

from darkpath.commands import scorer as scorer_cmd
from darkpath.scorer.classifier import DEFAULT_FEATURES, Calibration
from darkpath.scorer.grid import OccupancyGrid, load_map, save_map
from darkpath.sim.site_calibration import calibration_path


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="darkpath")
    scorer_cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_calibrate_by_simulation_on_the_sites_map_is_stored_and_cached(tmp_path, capsys):
    occ = np.zeros((70, 90), bool)  # 9 x 7 m: two blocks to hide behind, a closed-off room
    occ[20:45, 25:35] = True
    occ[30:40, 55:70] = True
    occ[:12, 78:] = True
    occ[:10, 80:] = False
    occ[:10, 80] = True
    save_map(OccupancyGrid(occ, 0.1, (0.0, 0.0)), tmp_path / "map.yaml")
    site = tmp_path / "site.yaml"
    site.write_text(yaml.safe_dump({
        "site": "yard", "map": {"path": "map.yaml"},
        "scorer": {"guard_beat": [[1.5, 1.5], [7.5, 1.5], [7.5, 5.5], [1.5, 5.5]]},
    }))
    argv = ["scorer", "calibrate", "--simulate", "6", "--site", str(site), "--workers", "1"]
    assert _cli(argv) == 0
    first = capsys.readouterr()
    out = calibration_path(tmp_path, load_map(tmp_path / "map.yaml"))
    cal = Calibration.load(out)
    assert cal.n_runs == 6 and set(cal.features) <= set(DEFAULT_FEATURES)
    assert "simulated 6/6 runs" in first.err
    assert yaml.safe_load(site.read_text())["scorer"]["calibration"] == str(out.resolve())
    assert _cli(argv) == 0  # the map is unchanged: the stored calibration is used
    assert "map unchanged" in capsys.readouterr().err
    assert Calibration.load(out) == cal

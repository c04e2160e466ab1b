"""Offline scoring: tracks CSV, `darkpath score`, `darkpath visibility build`, the experiment."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from darkpath.commands import experiment as experiment_cmd
from darkpath.commands import score as score_cmd
from darkpath.commands import visibility as visibility_cmd
from darkpath.common import CommandError
from darkpath.scorer.dark_path import dark_path
from darkpath.scorer.experiment import calibrate_runs, roc_auc, run_experiment
from darkpath.scorer.grid import OccupancyGrid, save_map
from darkpath.scorer.offline import TracksError, read_tracks_csv
from tests.scorer.scorer_fixtures import (
    GOAL,
    START,
    guard_patrol,
    hall_vhat,
    hall_with_corridor,
    walk,
    write_run,
)


def cli(module, argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="darkpath")
    module.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def write_tracks(path, rows, header="t,track_id,x,y,role"):
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    grid = hall_with_corridor()
    save_map(grid, folder / "map.yaml")
    return folder, grid


def test_tracks_csv_errors(tmp_path):
    with pytest.raises(TracksError, match="missing column"):
        read_tracks_csv(write_tracks(tmp_path / "a.csv", [[0, 1, 2]], "t,track_id,x"))
    with pytest.raises(TracksError, match="line 3"):
        read_tracks_csv(write_tracks(tmp_path / "b.csv", [[0, 1, 2, 3, ""], [1, 1, "x", 3, ""]]))
    with pytest.raises(TracksError, match="two rows at t=0"):
        read_tracks_csv(write_tracks(tmp_path / "c.csv", [[0, 1, 2, 3, ""], [0, 1, 2, 3, ""]]))
    with pytest.raises(TracksError, match="no track rows"):
        read_tracks_csv(write_tracks(tmp_path / "d.csv", []))
    with pytest.raises(TracksError, match="not found"):
        read_tracks_csv(tmp_path / "none.csv")
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(TracksError, match="empty"):
        read_tracks_csv(tmp_path / "e.csv")
    tr = read_tracks_csv(write_tracks(tmp_path / "f.csv", [[1, 4, 2, 3, "guard"], [0, 4, 1, 3, ""]]))
    assert tr[4].role == "guard" and tr[4].t.tolist() == [0.0, 1.0]


def test_recorded_past_rows_out_of_time_order_are_sorted_per_track(tmp_path):
    """A recorder writes a track's past (earlier, role unknown) when the tracker first reports
    it, possibly after rows of it and of other tracks: each track reads back in time order
    with its latest known role."""
    rows = [[0.6, 7, 0.6, 0.0, "unknown"], [0.6, 8, 5.0, 5.0, "guard"],
            [0.2, 7, 0.2, 0.0, "unknown"], [0.4, 7, 0.4, 0.0, "unknown"],
            [0.8, 7, 0.8, 0.0, "intruder"], [0.7, 8, 5.0, 5.1, "guard"]]
    tr = read_tracks_csv(write_tracks(tmp_path / "p.csv", rows))
    assert tr[7].t.tolist() == [0.2, 0.4, 0.6, 0.8]
    assert tr[7].xy[:, 0].tolist() == [0.2, 0.4, 0.6, 0.8] and tr[7].role == "intruder"
    assert tr[8].t.tolist() == [0.6, 0.7] and tr[8].role == "guard"


def test_score_command_prints_metrics_json(site, tmp_path, capsys):
    folder, grid = site
    vhat = hall_vhat(grid)
    t, xy = walk(dark_path(grid, START, GOAL, vhat, 6.0).xy, 0.8, 0.2)
    gt, gxy = guard_patrol(t[-1], 0.2)
    rows = [[f"{a:.2f}", 1, f"{p[0]:.3f}", f"{p[1]:.3f}", "guard"] for a, p in zip(gt, gxy, strict=True)]
    rows += [[f"{a:.2f}", 2, f"{p[0]:.3f}", f"{p[1]:.3f}", ""] for a, p in zip(t, xy, strict=True)]
    csv = write_tracks(tmp_path / "tracks.csv", rows)
    assert cli(score_cmd, ["score", "--map", str(folder / "map.yaml"), "--tracks", str(csv)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [tr["track_id"] for tr in out["tracks"]] == [2]  # the guard is not scored
    m = out["tracks"][0]["metrics"]
    assert m["mean_sentry_proximity"] is not None and m["dark_path_conformity"] > 0.5
    assert 0 <= out["tracks"][0]["covert_score"] <= 1
    assert out["tracks"][0]["verdict"] in ("covert", "overt")
    # without the guard the sentry metric is missing, not zero
    csv2 = write_tracks(tmp_path / "t2.csv", rows[len(gt) :])
    cli(score_cmd, ["score", "--map", str(folder / "map.yaml"), "--tracks", str(csv2)])
    m2 = json.loads(capsys.readouterr().out)["tracks"][0]["metrics"]
    assert m2["mean_sentry_proximity"] is None and "mean_sentry_proximity" in m2["missing"]


def test_score_command_clear_errors(site, tmp_path):
    folder, _ = site
    csv = write_tracks(tmp_path / "out.csv", [[0, 1, 1.0, 1.0, ""], [1, 1, 40.0, 1.0, ""]])
    with pytest.raises(CommandError, match=r"track 1: .*outside the map"):
        cli(score_cmd, ["score", "--map", str(folder / "map.yaml"), "--tracks", str(csv)])
    bad = write_tracks(tmp_path / "bad.csv", [[0, 1, 1.0]], "t,track_id,x")
    with pytest.raises(CommandError, match="missing column"):
        cli(score_cmd, ["score", "--map", str(folder / "map.yaml"), "--tracks", str(bad)])
    solid = tmp_path / "solid"
    save_map(OccupancyGrid(np.ones((5, 5), bool), 0.5), solid / "map.yaml")
    with pytest.raises(CommandError, match="no free cells"):
        cli(score_cmd, ["score", "--map", str(solid / "map.yaml"), "--tracks", str(csv)])
    with pytest.raises(CommandError, match="not found"):
        cli(score_cmd, ["score", "--map", str(tmp_path / "nomap.yaml"), "--tracks", str(csv)])


def test_visibility_build_command(site, tmp_path, capsys):
    folder, grid = site
    cache = tmp_path / "cache"
    argv = ["visibility", "build", "--map", str(folder / "map.yaml"), "--cache", str(cache)]
    assert cli(visibility_cmd, argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["free_cells"] == int(grid.free.sum())
    assert (cache / f"genvis_{grid.digest()}.npy").is_file()


def test_experiment_on_crafted_runs(tmp_path, capsys):
    grid = hall_with_corridor()
    vhat = hall_vhat(grid)
    runs = tmp_path / "runs"
    for i in range(8):
        write_run(runs / f"run{i:02d}", grid, vhat, covert=i % 2 == 0, seed=i)
    res = run_experiment(runs, tmp_path / "out", log=lambda s: None)
    names = {p.name for p in res.files}
    assert {"fig4_sentry_visibility.png", "fig5_general_visibility.png", "runs.csv"} <= names
    assert all(p.stat().st_size > 1000 for p in res.files if p.suffix == ".png")
    covert = [r.metrics["mean_sentry_proximity"] for r in res.results if r.label == "covert"]
    overt = [r.metrics["mean_sentry_proximity"] for r in res.results if r.label == "overt"]
    assert max(covert) < min(overt)
    assert res.accuracy == 1.0 and res.auc == 1.0
    cal = calibrate_runs(runs)
    assert cal.n_runs == 8 and 0 <= cal.threshold <= 1
    assert cli(experiment_cmd, ["experiment", "--runs", str(runs), "--out", str(tmp_path / "o2")]) == 0
    assert "ROC AUC 1.000" in capsys.readouterr().out


def test_roc_auc():
    assert roc_auc(np.array([0.9, 0.8, 0.1, 0.2]), np.array([1, 1, 0, 0])) == 1.0
    assert roc_auc(np.array([0.5, 0.5]), np.array([1, 0])) == 0.5
    assert np.isnan(roc_auc(np.array([0.5]), np.array([1])))


def _darkpath(*argv: str):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "darkpath", *argv], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ))


def test_score_bad_input_is_one_clear_line_naming_file_and_track(site, tmp_path):
    """Through the real command line: one row per track, guards only, times going back
    inside a track, a map that does not hold the tracks: a message naming the file and the
    track, exit status 2, no traceback."""
    folder, _ = site
    mp = str(folder / "map.yaml")
    cases = {
        "single.csv": ([[0.0, i, 2.0 + 0.1 * i, 3.0, ""] for i in range(1, 6)], "single row"),
        "guards.csv": ([[0.0, 1, 2.0, 3.0, "guard"], [1.0, 1, 2.5, 3.0, "guard"]], "no track to score"),
        "back.csv": ([[0.0, 3, 2.0, 3.0, ""], [1.0, 3, 2.5, 3.0, ""], [2.0, 3, 3.0, 3.0, ""],
                      [1.5, 3, 3.5, 3.0, ""]], "track 3: time goes backwards"),
        "away.csv": ([[float(k), 4, 60.0 + k, 3.0, ""] for k in range(5)], "track 4: .*outside the map"),
    }
    import re

    for name, (rows, expect) in cases.items():
        path = write_tracks(tmp_path / name, rows)
        res = _darkpath("score", "--map", mp, "--tracks", str(path), "--cache", str(tmp_path / "c"))
        assert res.returncode == 2, (name, res.stdout, res.stderr)
        assert "Traceback" not in res.stderr, res.stderr
        assert str(path) in res.stderr and re.search(expect, res.stderr), (name, res.stderr)


def test_score_short_track_is_insufficient_and_scores_explain_themselves(site, tmp_path, capsys):
    folder, grid = site
    vhat = hall_vhat(grid)
    t, xy = walk(dark_path(grid, START, GOAL, vhat, 6.0).xy, 0.8, 0.2)
    rows = [[f"{a:.2f}", 2, f"{p[0]:.3f}", f"{p[1]:.3f}", ""] for a, p in zip(t, xy, strict=True)]
    rows += [[0.0, 5, 3.0, 3.0, ""], [0.5, 5, 3.2, 3.0, ""]]  # two rows over half a second
    csv = write_tracks(tmp_path / "tracks.csv", rows)
    assert cli(score_cmd, ["score", "--map", str(folder / "map.yaml"), "--tracks", str(csv)]) == 0
    out = {tr["track_id"]: tr for tr in json.loads(capsys.readouterr().out)["tracks"]}
    assert out[5]["verdict"] == "insufficient" and out[5]["covert_score"] is None
    c = out[2]["contributions"]
    assert set(c) == set(json.loads(json.dumps(out[2]["contributions"])))
    from darkpath.scorer.classifier import DEFAULT_FEATURES, Calibration

    assert set(c) == set(DEFAULT_FEATURES)
    cal = Calibration.default()
    logit = cal.bias + sum(c.values())
    assert out[2]["covert_score"] == pytest.approx(1 / (1 + np.exp(-logit)))
    for k in ("gaze_contingency", "cover_stop_fraction", "relative_exposure", "stops_per_min",
              "hidden_stop_fraction", "mean_visibility_quantile", "moving_speed",
              "open_stop_fraction", "cover_fraction", "watched_stop_contrast",
              "sight_contingency", "cover_stop_share"):
        assert k in out[2]["metrics"]


def test_score_with_a_site_uses_the_threshold_the_scorer_service_uses(site, tmp_path, capsys):
    """One threshold for offline and live: the default prior's own unless the site sets one."""
    import yaml

    from darkpath.schemas.config import load_site
    from darkpath.scorer.classifier import Calibration
    from darkpath.scorer.configure import calibration

    folder, grid = site
    t, xy = walk(dark_path(grid, START, GOAL, hall_vhat(grid), 6.0).xy, 0.8, 0.2)
    csv = write_tracks(tmp_path / "tracks.csv", [[f"{a:.2f}", 2, f"{p[0]:.3f}", f"{p[1]:.3f}", ""]
                                                 for a, p in zip(t, xy, strict=True)])
    prior = Calibration.default().threshold
    for threshold, expected in ((None, prior), (0.97, 0.97)):
        scorer: dict[str, object] = {"visibility_cache": str(tmp_path / "cache")}
        if threshold is not None:
            scorer["threshold"] = threshold
        data = {"site": "s", "map": {"path": str(folder / "map.yaml")}, "scorer": scorer}
        path = tmp_path / f"site-{threshold}.yaml"
        path.write_text(yaml.safe_dump(data))
        assert calibration(load_site(path, cameras=()).scorer).threshold == expected
        assert cli(score_cmd, ["score", "--site", str(path), "--tracks", str(csv)]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["threshold"] == expected
        tr = out["tracks"][0]
        assert tr["verdict"] == ("covert" if tr["covert_score"] >= expected else "overt")

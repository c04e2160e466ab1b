"""MOTA / MOTP / IDF1 (py-motmetrics) and our HOTA on crafted cases; `darkpath evaluate`."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from darkpath.commands import evaluate as cmd
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.evaluation import ALPHAS, evaluate


def _truth(frames: int = 20) -> np.ndarray:
    t = np.arange(frames) * 0.1
    a = np.column_stack([t, np.full(frames, 1.0), t, np.zeros(frames)])
    b = np.column_stack([t, np.full(frames, 2.0), t, np.full(frames, 5.0)])
    return np.concatenate([a, b])


def test_perfect_tracks_score_one() -> None:
    truth = _truth()
    tracks = truth.copy()
    tracks[:, 1] += 100
    m = evaluate(truth, tracks)
    assert m["mota"] == 1.0 and m["idf1"] == 1.0 and m["motp_m"] == 0.0
    assert m["hota"] == pytest.approx(1.0) and m["loca"] == pytest.approx(1.0)


def test_offset_tracks_give_the_hota_of_the_alpha_grid() -> None:
    """Every track 0.5 m off: similarity 0.5, a true positive for α <= 0.5 only."""
    truth = _truth()
    tracks = truth.copy()
    tracks[:, 3] += 0.5
    m = evaluate(truth, tracks)
    share = np.mean(ALPHAS <= 0.5 + 1e-9)
    assert m["hota"] == pytest.approx(share)
    assert m["loca"] == pytest.approx(0.5)
    assert m["mota"] == 1.0 and m["motp_m"] == pytest.approx(0.5)


def test_misses_false_positives_and_a_switch() -> None:
    truth = _truth()
    tracks = truth[truth[:, 1] == 1].copy()  # person 2 never tracked
    tracks[10:, 1] = 7  # person 1's track changes id halfway
    far = np.array([[0.5, 9.0, 50.0, 50.0]])  # a false alarm far from anyone
    m = evaluate(truth, np.concatenate([tracks, far]))
    assert m["num_misses"] == 20
    assert m["num_false_positives"] == 1
    assert m["num_switches"] == 1
    assert m["mota"] == pytest.approx(1 - (20 + 1 + 1) / 40)
    assert 0 < m["idf1"] < 0.5


def test_tracks_snap_to_the_nearest_truth_frame_within_half_a_frame() -> None:
    truth = _truth()
    tracks = truth.copy()
    tracks[:, 0] += 0.04  # 40 ms late: still its own frame
    assert evaluate(truth, tracks)["mota"] == 1.0
    tracks[:, 0] = truth[:, 0] + 0.06  # 60 ms: nearer the next frame, wrong positions
    assert evaluate(truth, tracks)["mota"] < 1.0


def test_bad_input_is_named() -> None:
    with pytest.raises(FusionInputError, match="truth is empty"):
        evaluate(np.zeros((0, 4)), np.zeros((0, 4)))
    with pytest.raises(FusionInputError, match="duplicate"):
        evaluate(np.array([[0, 1, 0, 0], [0, 1, 1, 1.0]]), np.zeros((0, 4)))
    with pytest.raises(FusionInputError, match="NaN"):
        evaluate(_truth(), np.array([[0.0, 1, np.nan, 0]]))


def _write(tmp_path, truth: np.ndarray, roles: dict[int, str], tracks: np.ndarray,
           track_roles: dict[int, str] | None):
    tp = tmp_path / "truth.csv"
    with tp.open("w") as f:
        f.write("t,frame,actor_id,role,x,y,heading,posture\n")
        for k, (t, i, x, y) in enumerate(truth):
            f.write(f"{t:.3f},{k},{int(i)},{roles[int(i)]},{x:.3f},{y:.3f},0.0,upright\n")
    kp = tmp_path / "tracks.csv"
    with kp.open("w") as f:
        f.write("t,track_id,x,y" + (",role" if track_roles else "") + "\n")
        for t, i, x, y in tracks:
            extra = f",{track_roles[int(i)]}" if track_roles else ""
            f.write(f"{t:.3f},{int(i)},{x:.3f},{y:.3f}{extra}\n")
    return tp, kp


def _evaluate_cli(capsys, truth_csv, tracks_csv, *extra: str) -> dict:
    """`darkpath evaluate --truth T --tracks K [extra]` through its parser; its JSON."""
    parser = argparse.ArgumentParser()
    cmd.add_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "--truth", str(truth_csv), "--tracks", str(tracks_csv),
                              *extra])
    assert args.func(args) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("with_role_column", [True, False])
def test_evaluate_command_per_role(tmp_path, capsys, with_role_column: bool) -> None:
    truth = _truth()
    tracks = truth.copy()
    tracks[:, 1] += 10
    tp, kp = _write(tmp_path, truth, {1: "intruder", 2: "guard"}, tracks,
                    {11: "intruder", 12: "guard"} if with_role_column else None)
    out = _evaluate_cli(capsys, tp, kp, "--role", "intruder,guard")
    assert set(out) == {"intruder", "guard"}
    for role in out:
        assert out[role]["mota"] == 1.0  # the other role's track is neither hit nor FP
        assert out[role]["num_objects"] == 20
    assert _evaluate_cli(capsys, tp, kp)["all"]["num_objects"] == 40


def test_rows_out_of_time_order_score_the_same(tmp_path, capsys) -> None:
    """A recorder writes each track's past (earlier rows, role unknown) after some of its
    rows: the evaluation and `darkpath evaluate` (per role too) read rows in any order."""
    truth = _truth()
    tracks = truth.copy()
    tracks[:, 1] += 10
    rng = np.random.default_rng(0)
    shuffled = tracks[rng.permutation(tracks.shape[0])]
    a, b = evaluate(truth, tracks), evaluate(truth, shuffled)
    assert a == b and a["mota"] == 1.0
    # the file: track 11's first three rows come last, as its past, with role unknown
    late = tracks[:, 0] < 0.25
    order = np.concatenate([np.flatnonzero(~late), np.flatnonzero(late)])
    roles = {11: "intruder", 12: "guard"}
    tp, kp = _write(tmp_path, truth, {1: "intruder", 2: "guard"}, tracks[order], None)
    with kp.open("w") as f:
        f.write("t,track_id,x,y,role\n")
        for k in order.tolist():
            t, i, x, y = tracks[k]
            role = "unknown" if late[k] or t < 0.45 else roles[int(i)]
            f.write(f"{t:.3f},{int(i)},{x:.3f},{y:.3f},{role}\n")
    out = _evaluate_cli(capsys, tp, kp, "--role", "intruder,guard")
    for role in ("intruder", "guard"):
        assert out[role]["mota"] == 1.0 and out[role]["num_misses"] == 0


def test_evaluate_command_reports_bad_files(tmp_path, capsys) -> None:
    bad = tmp_path / "t.csv"
    bad.write_text("t,x,y\n0,1,2\n")
    parser = argparse.ArgumentParser()
    cmd.add_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "--truth", str(bad), "--tracks", str(bad)])
    assert args.func(args) == 2
    assert "missing column(s) actor_id" in capsys.readouterr().err

"""The paper's protocol: run folders, covert vs overt exposure, reproducibility."""

from __future__ import annotations

import csv
import json

import cv2
import numpy as np
import pytest
import yaml

from darkpath.sim.actors import Actor
from darkpath.sim.experiment import LABELS, ExperimentError, make_run, simulate
from darkpath.sim.exposure import exposure, exposure_from_truth
from darkpath.sim.planning import general_visibility_hat
from darkpath.sim.sites import arena


def test_covert_runs_less_exposed_than_overt_median():
    """Over the 16 runs of the default experiment (seeds 1..16, odd covert), every covert run
    has a lower ground-truth exposure to the guard than the overt median (PAPER.md §4), and
    covert runs keep to lower generalized visibility: the covert median below every overt
    run. START and GOAL are drawn the same way for both labels: doors on opposite walls."""
    site = arena()
    vhat = general_visibility_hat(site.grid)
    figs: dict[str, list[dict]] = {"covert": [], "overt": []}
    for i in range(16):
        label = LABELS[i % 2]
        sc = simulate(site, label=label, seed=i + 1)
        ex = exposure(site.grid, sc.actors, sc.n_frames)
        tr = sc.intruder.track
        k = tr.present[: sc.n_frames]
        rc = site.grid.world_to_cell(np.stack([tr.x[: sc.n_frames][k], tr.y[: sc.n_frames][k]], 1))
        ex["mean_vhat"] = float(np.mean(vhat[rc[:, 0], rc[:, 1]]))
        figs[label].append(ex)
        walls = {side for xy in (sc.start, sc.goal) for side, (p, q) in site.sides.items()
                 if _on_segment(xy, p, q)}
        assert walls in ({"left", "right"}, {"bottom", "top"}), (label, sc.start, sc.goal)
    for key in ("mean_proximity", "seen_fraction"):
        covert = np.array([f[key] for f in figs["covert"]])
        overt = np.array([f[key] for f in figs["overt"]])
        assert (covert < np.median(overt)).all(), (key, covert, overt)
        assert covert.mean() < 0.5 * overt.mean()
    covert = np.array([f["mean_vhat"] for f in figs["covert"]])
    overt = np.array([f["mean_vhat"] for f in figs["overt"]])
    assert np.median(covert) < overt.min(), (covert, overt)


def _on_segment(xy: np.ndarray, p: tuple, q: tuple, tol: float = 0.15) -> bool:
    a, b = np.asarray(p, float), np.asarray(q, float)
    u = np.clip(np.dot(xy - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return bool(np.linalg.norm(a + u * (b - a) - xy) < tol)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("run") / "run01", label="overt", seed=4,
                    duration_s=14.0)


def test_run_folder_contract(run_dir):
    for name in ("site.yaml", "map.yaml", "map.pgm", "cam0.avi", "cam1.avi", "truth.csv",
                 "truth_camera.csv", "markers.csv", "run.json"):
        assert (run_dir / name).is_file(), name
    run = json.loads((run_dir / "run.json").read_text())
    assert run["label"] == "overt" and run["intruder_id"] == 2 and run["guard_ids"] == [1]
    assert run["site"] == "arena" and run["duration_s"] == pytest.approx(14.0)
    n = round(run["duration_s"] * run["fps"])
    for cam in ("cam0", "cam1"):
        cap = cv2.VideoCapture(str(run_dir / f"{cam}.avi"))
        frames = 0
        while True:
            ok, f = cap.read()
            if not ok:
                break
            assert f.shape == (480, 640, 3)
            frames += 1
        assert frames == n
    truth = list(csv.DictReader((run_dir / "truth.csv").read_text().splitlines()))
    assert {r["role"] for r in truth} == {"guard", "intruder"}
    assert {r["posture"] for r in truth} <= {"upright", "crouched"}
    cams = list(csv.DictReader((run_dir / "truth_camera.csv").read_text().splitlines()))
    assert len(cams) == 2 * len(truth)
    assert {r["visible"] for r in cams} == {"0", "1"}
    site = yaml.safe_load((run_dir / "site.yaml").read_text())
    for name, cam in site["cameras"].items():
        assert cam["homography"] is None
        assert len(cam["ground_points"]) >= 4
        assert cam["source"] == f"{name}.avi"
    marks = list(csv.DictReader((run_dir / "markers.csv").read_text().splitlines()))
    assert len(marks) == sum(len(c["ground_points"]) for c in site["cameras"].values())


def test_site_yaml_validates(run_dir):
    config = pytest.importorskip("darkpath.schemas.config")
    cfg = config.load_site(run_dir / "site.yaml")
    assert set(cfg.cameras) == {"cam0", "cam1"}


def test_exposure_from_truth_matches(run_dir):
    ex = json.loads((run_dir / "exposure.json").read_text())
    back = exposure_from_truth(run_dir)
    assert back["frames"] == ex["frames"]
    assert back["mean_proximity"] == pytest.approx(ex["mean_proximity"], abs=0.02)


def test_guard_wears_the_marker_colour(run_dir):
    site = yaml.safe_load((run_dir / "site.yaml").read_text())
    m = site["cameras"]["cam1"]["marker"]
    cap = cv2.VideoCapture(str(run_dir / "cam1.avi"))
    cams = list(csv.DictReader((run_dir / "truth_camera.csv").read_text().splitlines()))
    hits = {"guard": 0, "intruder": 0}
    counts = {"guard": 0, "intruder": 0}
    for k in range(0, 200):
        ok, frame = cap.read()
        if not ok:
            break
        if k % 10:
            continue
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, np.array(m["hsv_lower"]), np.array(m["hsv_upper"]))
        rows = [r for r in cams if int(r["frame"]) == k and r["camera"] == "cam1"]
        boxes = {r["actor_id"]: [int(float(r[c])) for c in ("x0", "y0", "x1", "y1")]
                 for r in rows}
        for r in rows:
            if r["visible"] != "1":
                continue
            x0, y0, x1, y1 = boxes[r["actor_id"]]
            role = "guard" if r["actor_id"] == "1" else "intruder"
            m_roi = mask.copy()
            if role == "intruder" and "1" in boxes:  # not the guard's pixels where they overlap
                gx0, gy0, gx1, gy1 = boxes["1"]
                m_roi[gy0: gy1 + 1, gx0: gx1 + 1] = 0
            counts[role] += 1
            hits[role] += m_roi[y0: y1 + 1, x0: x1 + 1].sum() / 255 > 20
    assert counts["guard"] > 3 and hits["guard"] >= 0.8 * counts["guard"]
    assert hits["intruder"] == 0


def test_same_seed_same_output(tmp_path):
    a = make_run(tmp_path / "a", label="covert", seed=9, duration_s=6.0)
    b = make_run(tmp_path / "b", label="covert", seed=9, duration_s=6.0)
    for name in ("truth.csv", "truth_camera.csv", "markers.csv", "site.yaml", "run.json",
                 "map.pgm"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    for cam in ("cam0", "cam1"):
        ca, cb = cv2.VideoCapture(str(a / f"{cam}.avi")), cv2.VideoCapture(str(b / f"{cam}.avi"))
        for _ in range(90):
            oa, fa = ca.read()
            ob, fb = cb.read()
            assert oa and ob and np.array_equal(fa, fb)


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ExperimentError, match="label"):
        make_run(tmp_path, label="sneaky", seed=1)
    with pytest.raises(ExperimentError, match="duration"):
        make_run(tmp_path, label="overt", seed=1, duration_s=1.0)
    with pytest.raises(ValueError, match="site"):
        make_run(tmp_path, site="moon", label="overt", seed=1)


def test_dash_family_hides_differently_and_speeds_overlap():
    """The second family: covert intruders wait at cover and dash upright; overt strollers
    stop to look at things. Covert and overt speeds overlap (a dasher moves faster than many
    strollers), and the covert runs spend more of their time stopped next to cover; the hiders
    who freeze when the guard turns towards them stand more while he looks their way."""
    from darkpath.scorer.metrics import GuardTrack, track_metrics

    site = arena()
    vhat = general_visibility_hat(site.grid)
    mean: dict[str, list[float]] = {"covert": [], "overt": []}
    cover: dict[str, list[float]] = {"covert": [], "overt": []}
    drawn: dict[str, list[float]] = {"covert": [], "overt": []}
    contrast: dict[str, list[float]] = {"covert": [], "overt": []}
    for i in range(20):
        label = LABELS[i % 2]
        sc = simulate(site, label=label, seed=300 + i, family="dash")
        assert not sc.intruder.track.crouched.any()  # nobody crouches in this family

        def samples(actor: Actor, n: int = sc.n_frames) -> tuple[np.ndarray, np.ndarray]:
            k = np.flatnonzero(actor.track.present[:n])[::3]
            return k / 15.0, np.stack([actor.track.x[k], actor.track.y[k]], 1)

        m = track_metrics(site.grid, *samples(sc.intruder), [GuardTrack(*samples(sc.guard))], vhat)
        mean[label].append(m.mean_speed)
        drawn[label].append(sc.intruder.info["dash_speed" if label == "covert" else "speed"])
        cover[label].append(m.cover_stop_fraction)
        contrast[label].append(m.watched_stop_contrast)
    for speed in (drawn, mean):  # the speeds overlap (walking pace drawn; mean over the run)
        assert max(speed["overt"]) > min(speed["covert"]) and max(speed["covert"]) > min(speed["overt"])
    assert np.median(cover["covert"]) > np.median(cover["overt"])
    assert np.nanmedian(contrast["covert"]) > np.nanmedian(contrast["overt"])
    with pytest.raises(ExperimentError, match="family"):
        simulate(site, label="covert", seed=1, family="ninja")

"""The paper's protocol (section 6): runs with a patrolling guard and a covert or overt intruder,
each written as a run folder (site.yaml, map, videos, ground truth, run.json); see README.md."""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from darkpath.scorer.grid import save_map
from darkpath.sim.actors import (
    ROUTE_CLEARANCE,
    Actor,
    companion,
    guard_actor,
    lingerer,
    overt_intruder,
    robot_actor,
    stander,
    standing_guard,
    walker,
)
from darkpath.sim.covert import CovertParams, covert_intruder
from darkpath.sim.dash import dash_intruder, stroller
from darkpath.sim.exposure import exposure
from darkpath.sim.planning import inflate, main_region, nearest_free
from darkpath.sim.render import FLOOR_GREY, CameraRenderer, Tape, floor_texture
from darkpath.sim.sites import GUARD_HSV_LOWER, GUARD_HSV_UPPER, Site, camera_sees, site_by_name

__all__ = ["FAMILIES", "LABELS", "Scenario", "make_experiment", "make_run", "simulate", "site_yaml"]

LABELS = ("covert", "overt")
# behaviour families: "plan" (sim.covert's planner, sim.actors' steady walkers) and "dash"
# (sim.dash: wait behind cover for the guard to look away, then dash; strollers)
FAMILIES = ("plan", "dash")
MAX_DURATION_S = 90.0
MAX_DURATION_S_LARGE = 180.0  # generated offices: longer routes
_renderers: dict[tuple[str, str, tuple[int, int] | None],
                 tuple[Site, list[CameraRenderer]]] = {}


class ExperimentError(ValueError):
    """Bad arguments to the experiment generator."""


def _site_and_renderers(name: str, site_seed: int, image_size: tuple[int, int] | None = None
                        ) -> tuple[Site, list[CameraRenderer]]:
    """The site and a renderer per camera; ``image_size`` (width, height): every camera's
    sensor resized to it (same view, ``Camera.resized``), None: the site's own."""
    key = (name, str(site_seed), image_size)
    if key not in _renderers:
        site = site_by_name(name, site_seed)
        if image_size is not None:
            site = replace(site, cameras=[c.resized(image_size) for c in site.cameras])
        obstacles = [b for b in site.boxes if b.kind != "scenery"]
        tex = floor_texture(site.extent, obstacles, site.markers, seed=site_seed)
        rends = [CameraRenderer(c, site.boxes, tex, site.extent, seed=site_seed * 31 + i)
                 for i, c in enumerate(site.cameras)]
        _renderers[key] = (site, rends)
    return _renderers[key]


def _start_goal(site: Site, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """START, GOAL and the guard's door, drawn the same way whatever the run's label. Arena:
    START and GOAL are entry points on opposite walls (doors on the middle half of the wall,
    not in a corner pocket), so any route between them crosses the floor; the guard's door is
    on one of the other two walls. Office: two free cells far apart, and a random door, all in
    the floor's main region (a route joins any two of them)."""
    safe = inflate(site.grid, 0.45)
    if site.sides:
        pairs = [("left", "right"), ("right", "left"), ("bottom", "top"), ("top", "bottom")]
        a, b = pairs[int(rng.integers(len(pairs)))]

        def on(side: str) -> np.ndarray:
            p, q = (np.asarray(v, float) for v in site.sides[side])
            return nearest_free(safe, p + rng.uniform(0.25, 0.75) * (q - p))

        others = [s for s in site.sides if s not in (a, b)]
        return on(a), on(b), on(others[int(rng.integers(len(others)))])
    free = np.argwhere(safe.free & main_region(inflate(site.grid, ROUTE_CLEARANCE)))
    pts = safe.cell_to_world(free)
    for _ in range(200):
        s, g = pts[rng.integers(len(pts), size=2)]
        if np.linalg.norm(s - g) > 0.5 * np.hypot(*np.ptp(pts, axis=0)):
            break
    door = pts[int(rng.integers(len(pts)))]
    return s, g, door


def site_yaml(site: Site, fps: float, markers: dict[str, list[tuple[np.ndarray, np.ndarray]]]
              ) -> dict:
    cams = {}
    for cam in site.cameras:
        cams[cam.name] = {
            "source": f"{cam.name}.avi",
            "fps": float(fps),
            "image_size": [int(cam.image_size[0]), int(cam.image_size[1])],
            "intrinsics": cam.intrinsics_yaml(),
            "homography": None,
            "ground_points": [
                {"pixel": [float(u) for u in uv], "ground": [float(v) for v in xy]}
                for uv, xy in markers[cam.name]
            ],
            "marker": {"hsv_lower": list(GUARD_HSV_LOWER), "hsv_upper": list(GUARD_HSV_UPPER),
                       "min_score": 0.1},
            "shadow": {"enabled": True, "beta": 0.8, "gamma": 1.0},
            # colour cameras: segmenting in colour splits fewer bodies whose clothes match the
            # floor's grey level (measured: 2-4x fewer split blobs than gray; bench/RESULTS.md, edge)
            "background": {"color": True},
        }
    return {
        "site": site.name,
        "zenoh": {"mode": "client", "connect": ["tcp/127.0.0.1:7447"], "listen": [],
                  "config_file": None},
        "map": {"path": "map.yaml"},
        "cameras": cams,
    }


def _marker_pixels(site: Site) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Where each camera shows each floor marker it sees, in raw pixels, as a user marking the
    cross centres to 0.1 px would report them."""
    out = {}
    for cam in site.cameras:
        seen = camera_sees(cam, site.markers, site.boxes, margin=15.0)
        uv, _ = cam.ground_to_pixel(site.markers[seen])
        out[cam.name] = [(np.round(p, 1), m) for p, m in zip(uv, site.markers[seen], strict=True)]
    return out


def _lighting(rng: np.random.Generator, n: int, fps: float, n_cams: int) -> np.ndarray:
    """(n_cams, n) gain: a slow shared drift of a few per cent, a slower per-camera exposure
    wander, and occasional one- or two-frame flicker dips."""
    t = np.arange(n) / fps
    shared = 1 + 0.03 * np.sin(2 * np.pi * t / rng.uniform(30, 50) + rng.uniform(0, 6.3))
    gains = np.empty((n_cams, n))
    for c in range(n_cams):
        g = shared * (1 + 0.012 * np.sin(2 * np.pi * t / rng.uniform(15, 25) + rng.uniform(0, 6.3)))
        for k in np.nonzero(rng.random(n) < 1.0 / (20 * fps))[0]:
            g[k: k + int(rng.integers(1, 3))] *= 1 - rng.uniform(0.02, 0.05)
        gains[c] = g
    return gains


@dataclass
class Scenario:
    """Everything a run is made of before rendering."""

    site: Site
    actors: list[Actor]
    n_frames: int
    start: np.ndarray
    goal: np.ndarray
    rng: np.random.Generator

    @property
    def guard(self) -> Actor:
        return self.actors[0]

    @property
    def intruder(self) -> Actor:
        return self.actors[1]


def simulate(site: Site, *, label: str, seed: int, duration_s: float | None = None,
             fps: float = 15.0, walkers: int = 0, standing_guards: int = 0, robots: int = 0,
             family: str = "plan", beat: np.ndarray | None = None, pairs: int = 0,
             standers: int = 0, lingerers: int = 0) -> Scenario:
    """The actors of one run (no rendering): a guard who walks in after ~3 s (the first
    frames are empty, for background training, unless ``standers``) and patrols; then the
    intruder (the second entity to enter) from START to GOAL; optional others: ``pairs``
    walkers who each have a companion beside them, ``standers`` people in the scene from the
    first frame who stand for 4-14 s (through the background's training) and then leave,
    ``lingerers`` walkers who come in during the first 15 s, stand at one spot for 40-70 s (past
    the background's absorption time) and then leave."""
    if label not in LABELS:
        raise ExperimentError(f"label must be one of {LABELS}, got {label!r}")
    if family not in FAMILIES:
        raise ExperimentError(f"family must be one of {FAMILIES}, got {family!r}")
    if not (fps > 0):
        raise ExperimentError(f"fps must be > 0, got {fps}")
    if duration_s is not None and not (5.0 <= duration_s <= 600.0):
        raise ExperimentError(f"duration_s must be within 5-600 s, got {duration_s}")
    st = site
    rng = np.random.default_rng([seed, 7])
    start, goal, door = _start_goal(st, rng)
    big = max(st.extent[1] - st.extent[0], st.extent[3] - st.extent[2]) > 20.0
    n_max = round((duration_s or (MAX_DURATION_S_LARGE if big else MAX_DURATION_S)) * fps)
    t_guard = float(rng.uniform(2.8, 3.6))
    guard = guard_actor(1, seed * 10 + 1, st.grid, n_max, fps, door, t_guard,
                        extent=st.extent, route=beat)
    # the paper's protocol: the guard is already patrolling his beat when the intruder enters;
    # but by mid-run at the latest, so that a short run on a large floor (a long walk to the
    # beat) still has its labelled intruder
    t_int = min(guard.info["t_join"], 0.5 * n_max / fps) + float(rng.uniform(2.0, 6.0))
    if family == "dash":
        maker = dash_intruder if label == "covert" else stroller
        args = (guard,) if label == "covert" else ()
        intruder = maker(2, seed * 10 + 2, st.grid, n_max, fps, start, goal, t_int, *args)
    elif label == "covert":
        params = CovertParams(horizon_s=max(n_max / fps - t_int, 60.0))
        intruder = covert_intruder(2, seed * 10 + 2, st.grid, n_max, fps, start, goal, t_int,
                                   guard, params)
    else:
        intruder = overt_intruder(2, seed * 10 + 2, st.grid, n_max, fps, start, goal, t_int)
    actors: list[Actor] = [guard, intruder]
    nid = 3
    for i in range(standing_guards):
        actors.append(standing_guard(nid, seed * 10 + 3 + 100 * i, st.grid, n_max, fps,
                                     t_guard + 1.0))
        nid += 1
    sides: dict = st.sides or {"a": (start, start), "b": (goal, goal)}
    for i in range(walkers):
        actors.append(walker(nid, seed * 10 + 4 + 100 * i, st.grid, n_max, fps, sides,
                             float(rng.uniform(t_guard, t_int + 15))))
        nid += 1
    for i in range(pairs):
        lead = walker(nid, seed * 10 + 6 + 100 * i, st.grid, n_max, fps, sides,
                      float(rng.uniform(t_guard, t_int + 15)))
        actors += [lead, companion(nid + 1, seed * 10 + 7 + 100 * i, st.grid, lead, fps)]
        nid += 2
    for i in range(standers):
        actors.append(stander(nid, seed * 10 + 8 + 100 * i, st.grid, n_max, fps, sides,
                              float(rng.uniform(4.0, 14.0))))
        nid += 1
    for i in range(lingerers):
        actors.append(lingerer(nid, seed * 10 + 9 + 100 * i, st.grid, n_max, fps, sides,
                               float(rng.uniform(t_guard, 15.0)), float(rng.uniform(40.0, 70.0))))
        nid += 1
    for i in range(robots):
        actors.append(robot_actor(nid, seed * 10 + 5 + 100 * i, st.grid, n_max, fps, t_guard))
        nid += 1
    n = n_max if duration_s else min(n_max, round((intruder.info["t_done"] + 2.5) * fps))
    return Scenario(st, actors, n, start, goal, rng)


def make_run(out_dir: Path, *, site: str = "arena", label: str, seed: int,
             duration_s: float | None = None, fps: float = 15.0, site_seed: int = 0,
             walkers: int = 0, standing_guards: int = 0, robots: int = 0,
             progress: Callable[[float], None] | None = None, render: bool = True,
             family: str = "plan", tape: Tape | None = None, floor_trousers: bool = False,
             pairs: int = 0, standers: int = 0, lingerers: int = 0,
             image_size: tuple[int, int] | None = None) -> Path:
    """Write one run folder: a patrolling guard and a ``label`` (covert | overt) intruder (the
    second entity to enter), optionally walkers, standing guards and robots. ``duration_s``
    None: the run ends 2.5 s after the intruder reaches the goal. ``render`` False writes the
    ground truth, map and run.json only (no videos, no truth_camera.csv): enough to score the
    true trajectories. ``tape``: a fluttering distractor (sim/render.py);
    ``floor_trousers``: every walker's trousers the floor's grey (a person split in two by the
    background); ``pairs``, ``standers``, ``lingerers``: see ``simulate``; ``image_size``
    (width, height): every camera's frames at that size (same view), None: the site's. Returns ``out_dir``."""
    if label not in LABELS:
        raise ExperimentError(f"label must be one of {LABELS}, got {label!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st, renderers = _site_and_renderers(site, site_seed, image_size)
    sc = simulate(st, label=label, seed=seed, duration_s=duration_s, fps=fps, walkers=walkers,
                  standing_guards=standing_guards, robots=robots, family=family, pairs=pairs,
                  standers=standers, lingerers=lingerers)
    actors, n, rng = sc.actors, sc.n_frames, sc.rng
    guard, intruder, start, goal = sc.guard, sc.intruder, sc.start, sc.goal
    gains = _lighting(rng, n, fps, len(renderers))
    noise_idx = rng.integers(0, 1 << 20, size=(len(renderers), n))

    save_map(st.grid, out / "map.yaml")
    markers = _marker_pixels(st)
    (out / "site.yaml").write_text(yaml.safe_dump(site_yaml(st, fps, markers), sort_keys=False))
    with open(out / "markers.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["camera", "u", "v", "x", "y"])
        for cam, rows in markers.items():
            for uv, xy in rows:
                w.writerow([cam, f"{uv[0]:.1f}", f"{uv[1]:.1f}", f"{xy[0]:.3f}", f"{xy[1]:.3f}"])

    if not render:
        renderers = []
    writers = []
    for r in renderers:
        vw = cv2.VideoWriter(str(out / f"{r.cam.name}.avi"), cv2.VideoWriter.fourcc(*"MJPG"),
                             fps, r.cam.image_size)
        if not vw.isOpened():
            raise OSError(f"cannot open a video writer for {out / (r.cam.name + '.avi')}")
        vw.set(cv2.VIDEOWRITER_PROP_QUALITY, 85)
        writers.append(vw)
    apps = [a.appearance for a in actors]
    if floor_trousers:
        apps = [replace(ap, trousers=FLOOR_GREY) if a.role == "walker" else ap
                for a, ap in zip(actors, apps, strict=True)]
    truth_rows: list[str] = ["t,frame,actor_id,role,x,y,heading,posture"]
    cam_rows: list[str] = ["t,frame,camera,actor_id,foot_u,foot_v,x0,y0,x1,y1,visible"]
    try:
        for k in range(n):
            tk = k / fps
            here = [i for i, a in enumerate(actors) if a.track.present[k]]
            states = np.array([[actors[i].track.x[k], actors[i].track.y[k],
                                actors[i].track.heading[k], actors[i].track.crouched[k],
                                actors[i].track.gait[k], actors[i].track.stride[k],
                                actors[i].shadow] for i in here]).reshape(-1, 7)
            for i in here:
                a = actors[i]
                truth_rows.append(f"{tk:.4f},{k},{a.id},{a.role},{a.track.x[k]:.4f},"
                                  f"{a.track.y[k]:.4f},{a.track.heading[k]:.4f},{a.posture(k)}")
            for c, (r, vw) in enumerate(zip(renderers, writers, strict=True)):
                img, tr = r.render(states, [apps[i] for i in here], gain=float(gains[c, k]),
                                   noise_index=int(noise_idx[c, k]), tape=tape, frame=k)
                vw.write(img)
                for j, i in enumerate(here):
                    f, b = tr.foot[j], tr.bbox[j]
                    cam_rows.append(
                        f"{tk:.4f},{k},{r.cam.name},{actors[i].id},{f[0]:.2f},{f[1]:.2f},"
                        f"{b[0]:.1f},{b[1]:.1f},{b[2]:.1f},{b[3]:.1f},{int(tr.visible[j])}")
            if progress and (k % 30 == 0 or k == n - 1):
                progress((k + 1) / n)
    finally:
        for vw in writers:
            vw.release()
    (out / "truth.csv").write_text("\n".join(truth_rows) + "\n")
    if render:
        (out / "truth_camera.csv").write_text("\n".join(cam_rows) + "\n")
    run = {
        "label": label, "intruder_id": intruder.id,
        "guard_ids": [a.id for a in actors if a.role == "guard"],
        "seed": int(seed), "start": [float(v) for v in start], "goal": [float(v) for v in goal],
        "fps": float(fps), "duration_s": n / fps, "site": st.name, "family": family,
    }
    (out / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    ex = exposure(st.grid, actors, n)
    ex["guard_pauses"] = guard.info["pauses"]
    ex["replans"] = intruder.info.get("replans", 0)
    (out / "exposure.json").write_text(json.dumps(ex, indent=2) + "\n")
    return out


def _one(args: tuple) -> str:
    out, site, label, seed, duration_s, site_seed, render, family = args
    make_run(Path(out), site=site, label=label, seed=seed, duration_s=duration_s,
             site_seed=site_seed, render=render, family=family)
    return str(out)


def make_experiment(out_dir: Path, runs: int = 16, site: str = "arena", seed: int = 0,
                    duration_s: float | None = None,
                    progress: Callable[[int, int, str], None] | None = None,
                    workers: int | None = None, render: bool = True, family: str = "plan"
                    ) -> list[Path]:
    """``runs`` run folders run01, run02, ... alternating covert/overt labels (covert first).
    Run i has seed ``seed * 1000 + i``, so another ``seed`` gives a held-out set (other
    start/goal pairs, guard beats and appearances); the site layout (office) comes from
    ``seed``. ``workers`` processes render in parallel (default: up to 2). ``family``: the
    behaviour family (FAMILIES)."""
    if runs < 1:
        raise ExperimentError(f"runs must be >= 1, got {runs}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(out / f"run{i + 1:02d}"), site, LABELS[i % 2], seed * 1000 + i + 1,
             duration_s, seed, render, family) for i in range(runs)]
    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1, runs)
    paths = []
    if n_workers <= 1:
        for i, job in enumerate(jobs):
            paths.append(Path(_one(job)))
            if progress:
                progress(i + 1, runs, job[0])
    else:
        with ProcessPoolExecutor(n_workers) as pool:
            for i, p in enumerate(pool.map(_one, jobs)):
                paths.append(Path(p))
                if progress:
                    progress(i + 1, runs, p)
    return paths


def print_progress(done: int, total: int, path: str) -> None:
    sys.stderr.write(f"\r[{100 * done // total:3d}%] {done}/{total} runs ({Path(path).name})")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def timed(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t

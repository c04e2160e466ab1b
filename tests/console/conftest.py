"""A replayed simulator run on a live site for the console tests: router, scorer and console
as real processes, the run's tracks.csv played back on the tracks key as fusion sends them."""

from __future__ import annotations

import csv
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import yaml

from darkpath.launcher import free_port

if TYPE_CHECKING:
    from darkpath.schemas.models import TrackSet

OPERATOR = ("op", "operator-pass-1")
VIEWER = ("vw", "viewer-pass-1")
RUN_SEED = 201  # outside the demo's and the e2e tests' seeds


@dataclass
class ReplayedRun:
    run_dir: Path
    site_file: Path
    console_port: int


@pytest.fixture(scope="session")
def replayed_run(tmp_path_factory: pytest.TempPathFactory) -> ReplayedRun:
    from darkpath.commands.console import add_user
    from darkpath.replay import replay_site
    from darkpath.schemas.config import load_site
    from darkpath.sim.experiment import make_run

    run = make_run(tmp_path_factory.mktemp("console") / "run", site="arena", label="covert", seed=RUN_SEED,
                   duration_s=20)
    replay_site(load_site(run / "site.yaml"), run)
    data = yaml.safe_load((run / "site.yaml").read_text())
    ep = f"tcp/127.0.0.1:{free_port()}"
    data["zenoh"] = {"connect": [ep], "router_listen": [ep]}
    # a low threshold so this short run raises an alert for the page to open
    data.setdefault("scorer", {}).update(threshold=0.3, min_track_s=3.0)
    data["robot"] = {"enabled": False}
    port = free_port()
    data["console"] = {"port": port, "retention_days": 1}
    site_file = run / "site.console.yaml"
    site_file.write_text(yaml.safe_dump(data, sort_keys=False))
    add_user(site_file, OPERATOR[0], "operator", OPERATOR[1])
    add_user(site_file, VIEWER[0], "viewer", VIEWER[1])
    return ReplayedRun(run, site_file, port)


def track_sets(tracks_csv: Path, site: str, loops: int = 1000) -> Iterator[tuple[float, TrackSet]]:
    """(time, TrackSet) of a replay's tracks.csv, looped with time and ids moving on (each loop
    is new people: ids + 1000 * loop)."""
    from darkpath.schemas.models import TrackSet

    rows: dict[float, list[tuple[int, float, float, str]]] = {}
    with tracks_csv.open() as fh:
        for r in csv.DictReader(fh):
            row = (int(r["track_id"]), float(r["x"]), float(r["y"]), r["role"])
            rows.setdefault(float(r["t"]), []).append(row)
    times = sorted(rows)
    span = times[-1] - times[0] + 1.0
    first: dict[int, float] = {}
    seq = 0
    last_xy: dict[int, tuple[float, float, float]] = {}
    for loop in range(loops):
        for t in times:
            tt = t + loop * span
            group = rows[t]
            ids = np.array([tid + 1000 * loop for tid, *_ in group], np.int64)
            mean = np.array([[x, y] for _, x, y, _ in group], float)
            vel = np.zeros_like(mean)
            for i, tid in enumerate(ids.tolist()):
                first.setdefault(tid, tt)
                prev = last_xy.get(tid)
                if prev is not None and tt > prev[0]:
                    vel[i] = (mean[i] - prev[1:]) / (tt - prev[0])
                last_xy[tid] = (tt, float(mean[i, 0]), float(mean[i, 1]))
            n = len(ids)
            yield tt, TrackSet(
                site=site, epoch=1, seq=seq, t=tt, ids=ids, status=np.ones(n, np.uint8), mean=mean,
                cov=np.tile(np.eye(2) * 0.02, (n, 1, 1)), spread=np.full(n, 0.15), velocity=vel,
                age=np.array([tt - first[i] for i in ids.tolist()]), hits=np.full(n, 10, np.int64),
                last_update=np.full(n, tt),
                friendly=np.array([1.0 if role == "guard" else 0.0 for *_, role in group]))
            seq += 1


class Feed:
    """Plays track sets on the site's tracks key at real-time pace, in a thread."""

    def __init__(self, site_file: Path, run_dir: Path) -> None:
        from darkpath.schemas.config import load_site

        self.site = load_site(site_file)
        self.run_dir = run_dir
        self.stop_event = threading.Event()
        self.sent = 0
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        from darkpath.bus.session import open_session
        from darkpath.schemas import keys
        from darkpath.schemas.codec import encode

        with open_session(self.site.zenoh) as session:
            pub = session.declare_publisher(keys.tracks(self.site.site))
            t0: float | None = None
            t0_wall = 0.0  # set with t0
            for t, ts in track_sets(self.run_dir / "tracks.csv", self.site.site):
                if self.stop_event.is_set():
                    break
                if t0 is None:
                    t0_wall, t0 = time.monotonic(), t
                delay = (t - t0) - (time.monotonic() - t0_wall)
                if delay > 0:
                    time.sleep(delay)
                pub.put(encode(ts))
                self.sent += 1
            pub.undeclare()

    def __enter__(self) -> Feed:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_event.set()
        self.thread.join(10)

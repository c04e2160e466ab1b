"""Benchmark: the operator's console rendering 50 tracks at 15 Hz: CPU of the browser and the
console server.

    .venv/bin/python bench/console.py [--tracks 50] [--seconds 20] [--write]

In one run, on 127.0.0.1: starts ``darkpath router`` and ``darkpath console`` (push_hz 15) as
processes on a 40 x 30 m site, opens the page in Debian's headless Chromium (selenium,
/usr/bin/chromedriver) logged in as an operator, then measures over ``--seconds``:
1. anchor: the page open and connected with no site traffic;
2. load: this process puts a TrackSet of ``--tracks`` walkers at the fusion rate (50 Hz) and a
   ScoreSet at 2 Hz; the console decodes every set and pushes 15 frames a second;
3. the same load with the page's trails switched off (what the trails cost).
CPU is utime + stime from /proc of the console process and of every Chromium process (the
browser, its renderer and GPU processes), as a fraction of one core; the page's own counters
give the frames it received and the canvas redraws. Prints the table and the load/idle ratio;
``--write`` appends it to bench/RESULTS.md with the date and load average.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.remote.webdriver import WebDriver  # noqa: E402

from darkpath.bus.session import open_session  # noqa: E402
from darkpath.commands.console import add_user  # noqa: E402
from darkpath.launcher import free_port  # noqa: E402
from darkpath.schemas import keys  # noqa: E402
from darkpath.schemas.codec import encode  # noqa: E402
from darkpath.schemas.config import load_site  # noqa: E402
from darkpath.schemas.models import ScoreSet, TrackScore, TrackSet  # noqa: E402
from darkpath.scorer.grid import rasterize_obstacles, save_map  # noqa: E402

PASSWORD = "bench-password"
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICKS


def descendants(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                ppid = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (FileNotFoundError, ProcessLookupError, IndexError):
                continue
            kids.setdefault(ppid, []).append(int(p.name))
    out, todo = [], [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.append(k)
            todo.append(k)
    return out


def make_site(folder: Path) -> Path:
    grid = rasterize_obstacles(
        (0, 40, 0, 30),
        0.1,
        [np.array([[10, 10], [14, 10], [14, 14], [10, 14]])],
        [(0, 0, 40, 0, 0.2), (40, 0, 40, 30, 0.2), (40, 30, 0, 30, 0.2), (0, 30, 0, 0, 0.2)],
    )
    save_map(grid, folder / "map.yaml")
    ep = f"tcp/127.0.0.1:{free_port()}"
    data = {
        "site": "bench",
        "zenoh": {"connect": [ep], "router_listen": [ep]},
        "map": {"path": "map.yaml"},
        "robot": {"enabled": False},
        "console": {"port": free_port(), "push_hz": 15.0},
    }
    path = folder / "site.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    add_user(path, "op", "operator", PASSWORD)
    return path


def walkers(n: int, t: float) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n)
    cx, cy, r, w = 20 + 12 * np.cos(k), 15 + 9 * np.sin(1.7 * k), 2 + k % 5, 0.2 + 0.05 * (k % 7)
    xy = np.column_stack([cx + r * np.cos(w * t + k), cy + r * np.sin(w * t + k)])
    v = np.column_stack([-r * w * np.sin(w * t + k), r * w * np.cos(w * t + k)])
    return xy, v


def track_set(n: int, seq: int, t: float) -> TrackSet:
    xy, v = walkers(n, t)
    return TrackSet(
        site="bench",
        epoch=1,
        seq=seq,
        t=t,
        ids=np.arange(1, n + 1),
        status=np.ones(n, np.uint8),
        mean=xy,
        cov=np.tile(np.eye(2) * 0.03, (n, 1, 1)),
        spread=np.full(n, 0.2),
        velocity=v,
        age=np.full(n, t),
        hits=np.full(n, 100),
        last_update=np.full(n, t),
        friendly=np.zeros(n),
    )


def score_set(n: int, seq: int, t: float) -> ScoreSet:
    return ScoreSet(
        site="bench",
        epoch=1,
        seq=seq,
        t=t,
        scores=[
            TrackScore(
                track_id=i + 1,
                role="guard" if i % 10 == 0 else "unknown",
                covert_score=(i % 10) / 10,
                verdict="overt",
                metrics={"mean_speed": 1.0},
            )
            for i in range(n)
        ],
    )


def open_page(url: str) -> tuple[WebDriver, int]:
    os.environ["SE_OFFLINE"] = "true"
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,800"):
        opts.add_argument(a)
    service = Service("/usr/bin/chromedriver")
    d = webdriver.Chrome(service=service, options=opts)
    d.get(url + "login")
    d.find_element(By.ID, "user").send_keys("op")
    d.find_element(By.ID, "password").send_keys(PASSWORD)
    d.find_element(By.ID, "login-button").click()
    end = time.monotonic() + 30
    while d.find_element(By.ID, "connection").text != "live":
        if time.monotonic() > end:
            raise RuntimeError("the page did not connect")
        time.sleep(0.2)
    return d, service.process.pid


def measure(pids: dict[str, list[int]], seconds: float, d: WebDriver,
            work: Callable[[float], None] | None = None) -> dict[str, float]:
    f0, r0 = d.execute_script("return [S.frames, S.draws]")
    c0 = {k: sum(cpu_s(p) for p in v) for k, v in pids.items()}
    t0 = time.monotonic()
    if work is None:
        time.sleep(seconds)
    else:
        work(t0 + seconds)
    dt = time.monotonic() - t0
    c1 = {k: sum(cpu_s(p) for p in v) for k, v in pids.items()}
    f1, r1 = d.execute_script("return [S.frames, S.draws]")
    out = {k: (c1[k] - c0[k]) / dt for k in pids}
    out.update(frames_hz=(f1 - f0) / dt, draws_hz=(r1 - r0) / dt)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        site_path = make_site(Path(tmp))
        site = load_site(site_path)
        py = [sys.executable, "-m", "darkpath"]
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        router = subprocess.Popen(
            [*py, "router", "--site", str(site_path), "--id", "main"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(1.0)
        console = subprocess.Popen(
            [*py, "console", "--site", str(site_path), "--id", "main"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        d = None
        try:
            url = ""
            assert console.stdout is not None
            for line in console.stdout:
                if line.startswith("console at "):
                    url = line.split()[-1]
                    break
            d, driver_pid = open_page(url)
            browser = [p for p in descendants(driver_pid)]
            pids = {"console": [console.pid], "browser": browser}
            idle = measure(pids, args.seconds, d)
            with open_session(site.zenoh) as zs:
                tracks_pub = zs.declare_publisher(keys.tracks("bench"))
                scores_pub = zs.declare_publisher(keys.scores("bench"))

                def work(until: float) -> None:
                    seq, t_start = 0, time.monotonic()
                    while time.monotonic() < until:
                        t = time.monotonic() - t_start
                        tracks_pub.put(encode(track_set(args.tracks, seq, t)))
                        if seq % 25 == 0:
                            scores_pub.put(encode(score_set(args.tracks, seq // 25, t)))
                        seq += 1
                        time.sleep(max(0.0, t_start + seq / 50.0 - time.monotonic()))

                load = measure(pids, args.seconds, d, work)
                shown = d.execute_script("return S.frame.tracks.length")
                d.find_element(By.ID, "show-trails").click()  # where the page's time goes
                no_trails = measure(pids, args.seconds, d, work)
        finally:
            if d is not None:
                d.quit()
            for p in (console, router):
                p.terminate()
                p.wait(10)
    rows = [("page idle (anchor)", idle), (f"{args.tracks} tracks, 50 Hz in, 15 Hz pushed", load),
            ("the same, trails off", no_trails)]
    lines = [
        "| case | console server | browser | both | frames/s received | redraws/s |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows:
        lines.append(
            f"| {name} | {100 * r['console']:.1f} % | {100 * r['browser']:.1f} % | "
            f"{100 * (r['console'] + r['browser']):.1f} % | {r['frames_hz']:.1f} | {r['draws_hz']:.1f} |"
        )
    ratio = (load["console"] + load["browser"]) / max(idle["console"] + idle["browser"], 1e-6)
    met = "met" if load["console"] + load["browser"] < 0.3 else "NOT met"
    lines.append(
        f"\nTracks on the page at the end: {shown}. Load / idle CPU: {ratio:.1f}x. Target: both < 30 % "
        f"of one core at {args.tracks} tracks, 15 Hz: {met}."
    )
    text = "\n".join(lines)
    print(text)
    if args.write:
        date = subprocess.run(["date", "-u"], capture_output=True, text=True).stdout.strip()
        uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        with (ROOT / "bench" / "RESULTS.md").open("a") as fh:
            fh.write(
                f"\n## Console: {args.tracks} tracks at 15 Hz (bench/console.py)\n\n"
                f"`.venv/bin/python bench/console.py --tracks {args.tracks} "
                f"--seconds {args.seconds:g} --write`, "
                f"{date}, `uptime`: {uptime}. CPU as a fraction of one core (utime + stime from /proc), "
                "headless Chromium 156 (Debian) with its renderer and GPU processes.\n\n" + text + "\n"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

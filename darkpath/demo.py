"""The demo: the paper's arena experiment, end to end, on this machine.

1. Generate the arena runs with the simulator (guard patrols; covert and overt intruders).
2. Run ``live`` of them through the real services as separate processes over Zenoh (router,
   one edge agent per camera, fusion, scorer, bridge), printing one line per second and writing
   a figure-3 snapshot at the moment of the alert (or mid-run when none).
3. Replay every run through the same cores in-process (deterministic, fast) for tracks.csv.
4. Score all runs: the verdict table and the equivalents of the paper's figures 4 and 5.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import yaml

from darkpath.bus.session import open_session
from darkpath.commands.secure import init_site
from darkpath.launcher import Launcher, free_port, site_children
from darkpath.monitor import SiteMonitor
from darkpath.schemas.config import load_site

ROOT = Path(__file__).resolve().parents[1]
DEMO_CALIBRATION = ROOT / "deploy" / "calibration" / "arena.json"


def say(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


@dataclass(frozen=True)
class DemoConsole:
    """`darkpath demo --console`: one web console (fixed port, one login, one history) over
    every run the demo plays."""

    port: int
    password: str
    events_db: Path
    user: str = "demo"

    @classmethod
    def create(cls, out: Path, port: int | None) -> DemoConsole:
        return cls(port or free_port(), secrets.token_urlsafe(9), out / "console.events.sqlite")

    def section(self) -> dict:
        from darkpath.console.accounts import hash_password

        return {"port": self.port, "events_db": str(self.events_db),
                "users": {self.user: {"role": "operator", "password_scrypt": hash_password(self.password)}}}

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"


def prepare_site(run_dir: Path, calibration: Path | None, speed: float, port: int | None,
                 console: DemoConsole | None = None, loop: bool = False) -> Path:
    """A copy of the run's site file for the demo: calibration, playback speed, free port,
    and the console's section when it serves."""
    data = yaml.safe_load((run_dir / "site.yaml").read_text())
    if console is not None:
        data["console"] = console.section()
    if calibration is not None:
        data.setdefault("scorer", {})["calibration"] = str(calibration)
    if port is not None:
        ep = f"tcp/127.0.0.1:{port}"
        data.setdefault("zenoh", {}).update(connect=[ep], router_listen=[ep])
    for cam in data.get("cameras", {}).values():
        cam.update(pace=True, speed=speed, loop=loop)
    out = run_dir / "site.demo.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    site = load_site(out, check_files=False)
    if not site.zenoh.secured:  # the demo runs as a site should: mutual TLS and the ACL
        init_site(site, [])
    return out


SERVICES_READY_S = 120.0


def _wait_live(site, want: set[str], timeout: float) -> bool:
    from darkpath.commands.status import live_services

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            live = {f"{r['service']}/{r['id']}" for r in live_services(site, 0.1)}
        except Exception:  # the router is not up yet
            live = set()
        if want <= live:
            return True
        time.sleep(0.5)
    return False


def live_run(run_dir: Path, site_path: Path, out_dir: Path, budget_s: float,
             echo: bool = True) -> tuple[dict, SiteMonitor]:
    """One run through the services over Zenoh (router, edges, fusion, scorer, bridge as
    processes); returns a summary and the monitor with everything it saw."""
    from darkpath.commands.snapshot import snapshot

    site = load_site(site_path)
    specs, missing = site_children(site, site_path, edges_exit_at_end=True)
    if missing:
        raise RuntimeError(f"services not built: {missing}")
    log = open(out_dir / f"{run_dir.name}.services.log", "w")  # noqa: SIM115
    # the central services first; cameras start once everything that listens to them is live
    # (a cold start compiles the numba kernels, and a video would play to nobody meanwhile)
    core = Launcher([s for s in specs if not s.name.startswith("edge:")], out=log)
    cams = Launcher([s for s in specs if s.name.startswith("edge:")], out=log)
    th_core = threading.Thread(target=core.run, daemon=True)
    th_core.start()
    want = {f"{c.spec.name}/main" for c in core.children}
    if not _wait_live(site, want, SERVICES_READY_S):
        core.stop()
        th_core.join(15)
        raise RuntimeError(f"services did not come up within {SERVICES_READY_S:.0f} s; see {log.name}")
    th = threading.Thread(target=cams.run, daemon=True)
    th.start()
    launcher = cams
    mon = SiteMonitor(site, tracks_csv=out_dir / f"{run_dir.name}.tracks_live.csv")
    snap = out_dir / f"{run_dir.name}_fig3.png"
    run_info = json.loads((run_dir / "run.json").read_text())
    speed = min(c.speed for c in site.cameras.values())
    duration = float(run_info.get("duration_s", 60.0)) / speed
    zcfg = site.zenoh.model_copy()
    zcfg.connect_timeout_ms = 20_000
    t0 = time.monotonic()
    snapped = False
    try:
        with open_session(zcfg) as session:
            mon.start(session)
            while time.monotonic() - t0 < budget_s:
                time.sleep(1.0)
                if echo:
                    say(f"{run_dir.name} {mon.line()}")
                raised = [a for a in mon.alerts if a.state == "raised"]
                elapsed = time.monotonic() - t0
                if not snapped and (raised or elapsed > 0.5 * duration + 5):
                    snapped = True
                    try:
                        snapshot(session, site, snap, timeout=2.0, scores_wait=0.6, report=lambda m: None)
                    except Exception as exc:  # a picture must never stop the run
                        say(f"{run_dir.name} snapshot failed: {exc}")
                    if echo:
                        say(f"{run_dir.name} figure 3 snapshot -> {snap}"
                            + (" (at the alert)" if raised else " (mid-run, no alert)"))
                if launcher.finished("edge:"):
                    time.sleep(1.5)
                    break
            mon.stop()
    finally:
        cams.stop()
        th.join(15)
        core.stop()
        th_core.join(15)
        log.close()
    alerted = sorted({a.track_id for a in mon.alerts if a.state == "raised"})
    summary = {"run": run_dir.name, "label": run_info.get("label"), "alerted_tracks": alerted,
               "goals_sent": len(mon.goals), "track_sets": mon.track_sets,
               "snapshot": str(snap) if snap.exists() else None}
    return summary, mon


def _replay_one(args: tuple[str, str]) -> tuple[str, float, int]:
    from darkpath.replay import replay_site

    run_dir, site_path = Path(args[0]), Path(args[1])
    r = replay_site(load_site(site_path), run_dir)
    return run_dir.name, r.wall_s, len(r.alerts)


def run_demo(out: Path, runs: int = 8, live: int = 2, speed: float = 2.0, seed: int = 0,
             duration_s: float | None = None, workers: int | None = None, console: bool = False,
             console_port: int | None = None) -> int:
    from darkpath.scorer.classifier import Calibration
    from darkpath.scorer.experiment import run_experiment
    from darkpath.sim.experiment import make_experiment

    t_start = time.monotonic()
    out = out.resolve()
    runs_dir = out / "runs"
    figures = out / "figures"
    if runs_dir.exists():
        shutil.rmtree(runs_dir)
    figures.mkdir(parents=True, exist_ok=True)
    say(f"1/4 generating {runs} arena runs (seed {seed}) in {runs_dir}")
    paths = make_experiment(runs_dir, runs=runs, site="arena", seed=seed, duration_s=duration_s,
                            progress=lambda d, n, p: say(f"  run {d}/{n} written: {Path(p).name}"))
    calibration = DEMO_CALIBRATION if DEMO_CALIBRATION.is_file() else None
    say("  calibration: " + (str(calibration) if calibration else "none (leave-one-out on these runs)"))
    live_dirs = _pick_live(paths, live)
    web = DemoConsole.create(out, console_port) if console else None
    if web is not None:
        say(f"  console: {web.url}  (user {web.user}, password {web.password})")
    summaries = []
    for i, run_dir in enumerate(live_dirs, 1):
        site_path = prepare_site(run_dir, calibration, speed, free_port(), web)
        say(f"2/4 live over Zenoh ({i}/{len(live_dirs)}): {run_dir.name} at {speed:g}x real time")
        summaries.append(live_run(run_dir, site_path, figures, budget_s=150.0)[0])
        say(f"  {run_dir.name}: alerted tracks {summaries[-1]['alerted_tracks'] or 'none'}, "
            f"{summaries[-1]['goals_sent']} robot goals")
    say(f"3/4 replaying all {len(paths)} runs through the same cores (deterministic)")
    jobs = [(str(p), str(prepare_site(p, calibration, 1.0, None))) for p in paths]
    n_workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    with ProcessPoolExecutor(n_workers) as pool:
        for name, wall, n_alerts in pool.map(_replay_one, jobs):
            say(f"  {name}: replayed in {wall:.1f} s, {n_alerts} alert events")
    say("4/4 scoring the runs (figures 4 and 5)")
    cal = Calibration.load(calibration) if calibration else None
    res = run_experiment(runs_dir, figures, cal, log=lambda s: None)
    print_table(res)
    (figures / "live_runs.json").write_text(json.dumps(summaries, indent=2))
    say(f"done in {time.monotonic() - t_start:.0f} s; figures and tables in {figures}")
    if web is None:
        say("to watch the runs in a browser: `darkpath demo --console` (or, on a site of your own, "
            "`darkpath console --site S --add-user NAME --role operator` then `darkpath up --site S`)")
        return 0
    return serve_looping(live_dirs[0] if live_dirs else paths[0], calibration, web, out)


def serve_looping(run_dir: Path, calibration: Path | None, web: DemoConsole, out: Path) -> int:
    """The console on one run played by the live services, looping, until Ctrl-C."""
    site_path = prepare_site(run_dir, calibration, 1.0, free_port(), web, loop=True)
    site = load_site(site_path)
    specs, missing = site_children(site, site_path)
    if missing:
        raise RuntimeError(f"services not built: {missing}")
    log_path = out / "figures" / "console_loop.services.log"
    with log_path.open("w") as log:
        cams = [s.name for s in specs if s.name.startswith("edge:")]
        want = {f"{s.name}/main" for s in specs if not s.name.startswith("edge:")}
        launcher = Launcher(specs, out=log, held=cams, ready=lambda: _wait_live(site, want, 0.1))
        say(f"console: {web.url}  user {web.user}  password {web.password}")
        say(f"  serving {run_dir.name} through the live services, looping; Ctrl-C to stop "
            f"(services log: {log_path})")
        launcher.run()
    say("console stopped")
    return 0


def _pick_live(paths: list[Path], live: int) -> list[Path]:
    by_label: dict[str, list[Path]] = {}
    for p in paths:
        label = json.loads((p / "run.json").read_text()).get("label", "?")
        by_label.setdefault(label, []).append(p)
    picked: list[Path] = []
    while len(picked) < min(live, len(paths)):
        for lst in by_label.values():
            if lst and len(picked) < live:
                picked.append(lst.pop(0))
    return picked


def print_table(res) -> None:
    print(f"{'run':8} {'label':7} {'sentry vis':>10} {'general vis':>11} {'score':>6}  verdict", flush=True)
    for r, s, p in zip(res.results, res.scores, res.predicted_covert, strict=True):
        sv = r.metrics.get("mean_sentry_proximity")
        gv = r.metrics.get("mean_general_visibility")
        ok = "ok" if (r.label == "covert") == bool(p) else "WRONG"
        print(f"{r.name:8} {r.label:7} {_f(sv):>10} {_f(gv):>11} {s:6.2f}  "
              f"{'covert' if p else 'overt':7} {ok}", flush=True)
    print(f"accuracy {res.accuracy:.3f}, ROC AUC {res.auc:.3f} ({res.threshold_source})", flush=True)
    for f in res.files:
        print(f"  wrote {f}", flush=True)


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


if __name__ == "__main__":
    sys.exit(run_demo(Path("demo-out")))

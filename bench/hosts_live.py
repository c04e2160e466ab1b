"""Benchmark: the same recorded run live across hosts, twice, beside `darkpath replay`.

    .venv/bin/python bench/hosts_live.py RUN_DIR [--repeats 2]

RUN_DIR is a simulator run (`darkpath sim experiment`: site.yaml, cam*.avi, truth.csv). Per
repeat (as root; tests/multihost/netns.py): a core namespace runs `darkpath router`, `darkpath
fusion` and `darkpath record`; camera host i runs `darkpath edge` on camera i from a site file
naming only that camera (and the map, for the hidden-foot test); every edge gets the same
`--start-at` a few seconds ahead (and `--speed`), started camera 1 first and camera 0 a second
later (start order must not matter). The recorded tracks and `darkpath replay`'s are scored
against truth.csv with `darkpath evaluate` (MOTA, IDF1).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from darkpath.commands.evaluate import evaluate_files  # noqa: E402
from tests.multihost.netns import Hosts, stop, unavailable  # noqa: E402

PY = [sys.executable, "-m", "darkpath"]
PORT = 7447
CORE_READY_S = 25.0  # router + fusion up (numba kernels load) before the shared start


def host_files(run: Path, net: Hosts, out: Path, speed: float) -> tuple[Path, list[Path]]:
    """The core's site file (no camera) and each camera host's (its camera only)."""
    data = yaml.safe_load((run / "site.yaml").read_text())
    ep = f"tcp/{net.core_ip}:{PORT}"
    cams = data.pop("cameras")
    site_map = {"path": str((run / data["map"]["path"]).resolve())}
    core = dict(data, zenoh={"connect": [ep], "router_listen": [ep]}, map=site_map,
                robot={"enabled": False})
    out.mkdir(parents=True, exist_ok=True)
    (out / "core.yaml").write_text(yaml.safe_dump(core, sort_keys=False))
    files = []
    for name, cam in cams.items():
        cam = dict(cam, source=str((run / cam["source"]).resolve()), pace=True, loop=False,
                   speed=speed)
        f = out / f"{name}.yaml"
        # the map too: without it an edge has no hidden-foot test (edge/occluders.py) and its
        # blobs differ from replay's
        f.write_text(yaml.safe_dump({"site": data["site"], "zenoh": {"connect": [ep]},
                                     "map": site_map, "cameras": {name: cam}}, sort_keys=False))
        files.append(f)
    return out / "core.yaml", files


def evaluate(truth: Path, tracks: Path) -> dict[str, float]:
    got = evaluate_files(truth, tracks)["all"]
    return {"mota": float(got["mota"]), "idf1": float(got["idf1"])}


def live(run: Path, net: Hosts, out: Path, duration: float, speed: float,
         one_host: bool = False) -> Path:
    """One live run (``one_host``: the edges in the core namespace too); returns the recorded
    tracks CSV."""
    core, cams = host_files(run, net, out, speed)
    duration /= speed
    procs: list[subprocess.Popen[bytes]] = []
    tracks = out / "tracks_live.csv"
    try:
        for name in ("router", "fusion"):
            procs.append(net.popen(net.core, [*PY, name, "--site", str(core), "--id", "main"],
                                   out / f"{name}.log"))
            time.sleep(2.0)
        start_at = time.time() + CORE_READY_S
        procs.append(net.popen(net.core, [*PY, "record", "--site", str(core), "--out", str(tracks)],
                               out / "record.log"))  # until the edges are done (a lag included)
        for i in reversed(range(len(cams))):
            argv = [*PY, "edge", "--site", str(cams[i]), "--camera", f"cam{i}", "--exit-at-end",
                    "--start-at", str(start_at)]
            procs.append(net.popen(net.core if one_host else net.cams[i], argv, out / f"cam{i}.log"))
            time.sleep(1.0)
        for p in procs[3:]:
            p.wait(CORE_READY_S + duration + 60)
        with open(out / "status.json", "wb") as fh:  # what each service counted, for the record
            subprocess.run(["ip", "netns", "exec", net.core, *PY, "status", "--site", str(core),
                            "--json"], stdout=fh, stderr=subprocess.STDOUT, timeout=60, cwd=ROOT)
        procs[2].send_signal(signal.SIGTERM)
        procs[2].wait(30)
        return tracks
    finally:
        stop(procs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--one-host", action="store_true",
                    help="also one live run with the edges on the core host (the anchor)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="paced playback speed (0.5: half real time, for a loaded machine)")
    args = ap.parse_args()
    reason = unavailable()
    if reason:
        print(f"cannot run: {reason}")
        return 2
    run = args.run.resolve()
    duration = float(json.loads((run / "run.json").read_text())["duration_s"])
    n_cams = len(yaml.safe_load((run / "site.yaml").read_text())["cameras"])
    tmp = Path(tempfile.mkdtemp(prefix="dp-hosts-live-"))
    rows = []
    for k in range(args.repeats):
        net = Hosts(n_cams).up()
        try:
            tracks = live(run, net, tmp / f"live{k}", duration, args.speed)
        finally:
            net.down()
        rows.append((f"live across hosts #{k + 1}", evaluate(run / "truth.csv", tracks)))
    if args.one_host:
        net = Hosts(n_cams).up()
        try:
            tracks = live(run, net, tmp / "live_one_host", duration, args.speed, one_host=True)
        finally:
            net.down()
        rows.append(("live, one host", evaluate(run / "truth.csv", tracks)))
    done = subprocess.run([*PY, "replay", "--site", str(run / "site.yaml"), "--out", str(tmp / "replay")],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    if done.returncode != 0:
        raise RuntimeError(done.stdout + done.stderr)
    rows.append(("darkpath replay", evaluate(run / "truth.csv", tmp / "replay" / "tracks.csv")))
    skipped = []
    for log in sorted(tmp.glob("live*/cam*.log")):
        ended = [ln for ln in log.read_text().splitlines() if "source ended after" in ln]
        skipped.append(f"{log.parent.name}/{log.stem}: {ended[-1].split('after ')[-1] if ended else '?'}")
    print(f"run {run} ({n_cams} cameras, {duration:g} s, speed {args.speed:g}); files in {tmp}")
    print("frames each edge processed (of", int(duration * 15), "):", "; ".join(skipped))
    print("| how | MOTA | IDF1 |")
    print("|---|---|---|")
    for label, m in rows:
        print(f"| {label} | {m['mota']:.3f} | {m['idf1']:.3f} |")
    ref = rows[-1][1]
    spread = max(abs(m[k] - ref[k]) for _, m in rows for k in ("mota", "idf1"))
    lives = [m for label, m in rows if label.startswith("live across")]
    between = max(abs(a[k] - b[k]) for a in lives for b in lives for k in ("mota", "idf1"))
    print(f"largest difference: between live runs {between:.3f}, live vs replay {spread:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""kill -9 of the scorer over a real Zenoh session: its open alert is not raised again, its
intercept targets keep going, and it is cleared once its track ends."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import zenoh

from darkpath.bus.session import open_session
from darkpath.schemas import keys
from darkpath.schemas.codec import decode, encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import Alert, InterceptTarget
from darkpath.scorer.classifier import PAPER_FEATURES, Calibration
from tests.services.procs import Proc, live_names, services, wait_for
from tests.services.test_scorer_bridge_services import Collector, site_with, track_set


def test_open_alert_survives_scorer_kill9(tmp_path: Path) -> None:
    cal = Calibration(PAPER_FEATURES, (0.1, 0.5), (0.1, 0.2), (-3.0, 0.0), 0.0, 0.5)
    cal_file = cal.save(tmp_path / "site" / "cal.json")
    site_file = site_with(tmp_path, scorer={"min_track_s": 1.0, "publish_hz": 5.0,
                                            "calibration": str(cal_file)})
    site = load_site(site_file)
    s = site.site
    got = Collector()
    argv = ["scorer", "--site", str(site_file), "--id", "main"]
    t = [100.0]
    seq = [0]

    def feed(z: zenoh.Session, n: int, ids: tuple[int, ...] = (1, 2), dt: float = 0.1) -> None:
        for _ in range(n):
            t[0] += dt
            seq[0] += 1
            k = seq[0] % 40
            rows = {1: [0.5 + 0.1 * k, 0.5], 2: [1.5, 2.5]}  # a guard walking; the hider behind the block
            vel = {1: [1.0, 0.0], 2: [0.0, 0.0]}
            fr = {1: 0.9, 2: 0.0}
            ts = track_set(s, seq[0], t[0], list(ids), np.array([rows[i] for i in ids]),
                           np.array([vel[i] for i in ids]), [fr[i] for i in ids])
            z.put(keys.tracks(s), encode(ts))
            time.sleep(0.05)

    with services(site_file, ("scorer/main", argv)) as procs, open_session(site.zenoh) as z:
        def collect(what: str, cls: type):
            return lambda x: got.add(what, decode(x.payload.to_bytes(), cls))

        subs = [z.declare_subscriber(keys.alerts(s), collect("alerts", Alert)),
                z.declare_subscriber(keys.intercept(s), collect("intercept", InterceptTarget))]
        time.sleep(0.3)
        feed(z, 40)
        assert wait_for(lambda: any(a.state == "raised" for a in got.items["alerts"]), 20)
        assert site.state_dir is not None
        state_file = site.state_dir / "scorer-main.alerts.json"
        assert state_file.exists()
        # kill -9, then a new scorer
        procs["scorer/main"].p.kill()
        procs["scorer/main"].p.wait(10)
        assert wait_for(lambda: "scorer/main" not in live_names(site_file), 20, 0.2)
        procs["scorer/main"] = Proc(["darkpath", *argv])
        assert wait_for(lambda: "scorer/main" in live_names(site_file), 60, 0.2), procs["scorer/main"].output
        time.sleep(0.5)
        with got.lock:
            n_alerts, n_targets = len(got.items["alerts"]), len(got.items["intercept"])
        # the hider stays hidden: the restarted scorer knows he is alerted, keeps his targets
        feed(z, 40)
        assert wait_for(lambda: sum(tg.track_id == 2 for tg in got.items["intercept"][n_targets:]) >= 3, 10)
        with got.lock:
            assert got.items["alerts"][n_alerts:] == [], "no second raise after the restart"
        # the hider's track ends: cleared once the track timeout passes
        feed(z, 8, ids=(1,), dt=2.0)
        assert wait_for(lambda: any(a.state == "cleared" and a.track_id == 2
                                    for a in got.items["alerts"][n_alerts:]), 10), procs["scorer/main"].output
        for sub in subs:
            sub.undeclare()
        assert procs["scorer/main"].p.poll() is None
    with got.lock:
        alerts = list(got.items["alerts"])
    assert [(a.state, a.track_id) for a in alerts] == [("raised", 2), ("cleared", 2)]
    assert "track lost" in alerts[-1].message and np.isfinite(alerts[-1].position).all()

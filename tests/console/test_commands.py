"""`darkpath console --add-user/--remove-user`, `darkpath events`, and the demo's console wiring."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import pytest

from darkpath.cli import main
from darkpath.console.accounts import authenticate
from darkpath.console.events import EventStore
from darkpath.schemas.config import load_site
from tests.conftest import write_minimal_site
from tests.console.conftest import ReplayedRun


def test_add_and_remove_users(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              capsys: pytest.CaptureFixture[str]) -> None:
    site = write_minimal_site(tmp_path, 7447)
    site.write_text("# hand-kept\n" + site.read_text())
    assert main(["console", "--site", str(site)]) == 2
    assert "no console users" in capsys.readouterr().err
    monkeypatch.setattr("sys.stdin", io.StringIO("a-long-password\n"))
    assert main(["console", "--site", str(site), "--add-user", "alice", "--role", "viewer",
                 "--password-stdin"]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["console", "--site", str(site), "--add-user", "bob", "--role", "operator",
                 "--password-stdin"]) == 2
    assert "at least 8" in capsys.readouterr().err
    monkeypatch.setattr("sys.stdin", io.StringIO("a-long-password\n"))
    assert main(["console", "--site", str(site), "--add-user", "bad/name", "--role", "operator",
                 "--password-stdin"]) == 2
    assert site.read_text().startswith("# hand-kept\n")
    users = load_site(site).console.users
    assert set(users) == {"alice"} and users["alice"].role == "viewer"
    assert "a-long-password" not in site.read_text()
    assert authenticate(users, "alice", "a-long-password") is not None
    assert main(["console", "--site", str(site), "--remove-user", "alice"]) == 0
    assert load_site(site).console.users == {}
    assert main(["console", "--site", str(site), "--remove-user", "alice"]) == 2


def test_events_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    site = write_minimal_site(tmp_path, 7447)
    assert main(["events", "--site", str(site)]) == 2
    assert "no event history yet" in capsys.readouterr().err
    db = load_site(site).console.events_db
    assert db is not None
    store = EventStore(db, 86400)
    store.add("t", "alert_raised", {"score": 0.9}, 4, wall=time.time() - 7200)
    store.add("t", "role", {"role": "guard", "user": "op"}, 4)
    store.close()
    assert main(["events", "--site", str(site), "--since", "1h", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["kind"] for r in rows] == ["role"] and rows[0]["body"]["user"] == "op"
    assert main(["events", "--site", str(site)]) == 0
    out = capsys.readouterr().out
    assert "alert_raised track 4" in out and "2 events" in out
    assert main(["events", "--site", str(site), "--since", "last tuesday"]) == 2
    assert "use 30m, 2h" in capsys.readouterr().err


def test_demo_serves_the_console_with_every_service(replayed_run: ReplayedRun, tmp_path: Path) -> None:
    from darkpath.demo import DemoConsole, prepare_site
    from darkpath.launcher import site_children

    web = DemoConsole.create(tmp_path, None)
    path = prepare_site(replayed_run.run_dir, None, 1.0, 7447, web, loop=True)
    site = load_site(path)
    assert site.console.port == web.port and site.console.events_db == web.events_db
    assert authenticate(site.console.users, web.user, web.password) is not None
    assert all(c.loop for c in site.cameras.values())
    specs, _ = site_children(site, path)
    assert "console" in [s.name for s in specs]
    plain = load_site(prepare_site(replayed_run.run_dir, None, 1.0, 7447))
    assert not plain.console.users and "console" not in [s.name for s in site_children(plain, path)[0]]

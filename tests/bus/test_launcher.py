"""The launcher behind `darkpath up`: held children (cameras) start once what they feed is
live, or after a bounded wait."""

from __future__ import annotations

import io
import sys
import threading
import time

from darkpath.launcher import ChildSpec, Launcher


def _writer(path) -> ChildSpec:
    """A child that records when it started and then idles."""
    code = f"import time; open({str(path)!r}, 'w').write(repr(time.time())); time.sleep(30)"
    return ChildSpec(path.stem, [sys.executable, "-c", code])


def _run(launcher: Launcher, seconds: float) -> str:
    th = threading.Thread(target=launcher.run, args=(seconds,), daemon=True)
    th.start()
    th.join(seconds + 10)
    assert not th.is_alive()
    assert isinstance(launcher.out, io.StringIO)
    return launcher.out.getvalue()


def test_held_children_start_when_ready(tmp_path) -> None:
    core, cam = tmp_path / "core.txt", tmp_path / "cam.txt"

    def ready() -> bool:  # "live": the core child has been up for a second
        text = core.read_text() if core.exists() else ""
        return bool(text) and time.time() - float(text) > 1.0

    out = io.StringIO()
    launcher = Launcher([_writer(core), _writer(cam)], out=out, held=["cam"], ready=ready,
                        hold_max_s=30.0)
    log = _run(launcher, 6.0)
    assert core.exists() and cam.exists(), log
    assert float(cam.read_text()) - float(core.read_text()) >= 1.0  # held until ready
    assert "services live after" in log


def test_held_children_start_anyway_after_the_bound(tmp_path) -> None:
    cam = tmp_path / "cam.txt"
    out = io.StringIO()
    launcher = Launcher([_writer(cam)], out=out, held=["cam"], ready=lambda: False,
                        hold_max_s=1.0)
    log = _run(launcher, 3.5)
    assert cam.exists(), log
    assert "not live after" in log

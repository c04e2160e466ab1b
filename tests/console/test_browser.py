"""The console in a real headless Chromium (Debian's chromium + chromium-driver, driven by
selenium): log in, tracks of a replayed run move, open an alert, set a role and see the scorer
take it, see a service restart reported; a wrong password is refused; without login the page
shows nothing of the site. Screenshots go to test-output/console/ (and are looked at)."""

from __future__ import annotations

import os
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import pytest

from tests.conftest import ROOT
from tests.console.conftest import OPERATOR, VIEWER, Feed, ReplayedRun
from tests.services.procs import Proc, live_names, services, wait_for

if TYPE_CHECKING:
    from selenium.webdriver.remote.webdriver import WebDriver
    from selenium.webdriver.remote.webelement import WebElement

T = TypeVar("T")

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
SHOTS = ROOT / "test-output" / "console"
WAIT_S = 60.0


def _browser_or_skip() -> None:
    if CHROMIUM.is_file() and CHROMEDRIVER.is_file():
        return
    msg = f"{CHROMIUM} and {CHROMEDRIVER} are needed (apt-get install chromium chromium-driver; .ci/run does)"
    if os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


@pytest.fixture()
def driver() -> Iterator[WebDriver]:
    _browser_or_skip()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    os.environ["SE_OFFLINE"] = "true"  # selenium must never fetch a browser or a driver
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
              "--window-size=1280,800", "--disable-extensions"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    d.set_page_load_timeout(30)
    SHOTS.mkdir(parents=True, exist_ok=True)
    try:
        yield d
    finally:
        d.quit()


def _until(pred: Callable[[], T], timeout: float = WAIT_S, what: str = "") -> T:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            v = pred()
        except Exception:  # the page is still changing under us
            v = None
        if v:
            return v
        time.sleep(0.25)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def _login(d: WebDriver, url: str, user: str, password: str) -> None:
    from selenium.webdriver.common.by import By

    d.get(url)
    d.find_element(By.ID, "user").send_keys(user)
    d.find_element(By.ID, "password").send_keys(password)
    d.find_element(By.ID, "login-button").click()


def _tracks(d: WebDriver) -> dict[int, tuple[float, float, str]]:
    from selenium.webdriver.common.by import By

    def attr(li: WebElement, name: str) -> str:
        v = li.get_attribute(name)
        assert v is not None, f"a track's <li> without {name}"
        return v

    out = {}
    for li in d.find_elements(By.CSS_SELECTOR, "#tracks li"):
        out[int(attr(li, "data-track-id"))] = (float(attr(li, "data-x")), float(attr(li, "data-y")),
                                               attr(li, "data-role"))
    return out


def test_console_in_a_browser(replayed_run: ReplayedRun, driver: WebDriver) -> None:
    from selenium.webdriver.common.by import By

    d = driver
    sf = str(replayed_run.site_file)
    url = f"http://127.0.0.1:{replayed_run.console_port}/"
    with services(replayed_run.site_file,
                  ("scorer/main", ["scorer", "--site", sf, "--id", "main"]),
                  ("console/main", ["console", "--site", sf, "--id", "main"]),
                  timeout=120.0) as procs, Feed(replayed_run.site_file, replayed_run.run_dir) as feed:
        # no site data without login: the page redirects, the API refuses
        d.get(url)
        assert d.current_url.endswith("/login")
        assert "arena" not in d.page_source and "tracks" not in d.page_source
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(url + "api/site", timeout=10)
        assert err.value.code == 401
        # a wrong password is refused
        _login(d, url + "login", OPERATOR[0], "not-the-password")
        # the answer comes after the scrypt check: wait for the page, do not race the click
        refused = _until(lambda: d.find_element(By.ID, "login-error").text, what="the login error")
        assert "Wrong user name or password" in refused
        d.save_screenshot(str(SHOTS / "1_wrong_password.png"))
        # log in; the replayed run's tracks move
        _login(d, url + "login", *OPERATOR)
        _until(lambda: d.find_element(By.ID, "connection").text == "live", what="the WebSocket")
        first = _until(lambda: _tracks(d), what="tracks on the page")
        time.sleep(2.0)
        later = _until(lambda: _tracks(d), what="tracks on the page")
        moved = [tid for tid in set(first) & set(later)
                 if abs(first[tid][0] - later[tid][0]) + abs(first[tid][1] - later[tid][1]) > 0.05]
        assert moved, (first, later)
        assert feed.sent > 0
        d.save_screenshot(str(SHOTS / "2_live_tracks.png"))
        # an alert raised by the scorer opens with its evidence and replays the track
        alert = _until(lambda: d.find_element(By.CSS_SELECTOR, "#alerts li.raised"), 90.0, "an alert")
        alert.click()
        rows = d.find_elements(By.CSS_SELECTOR, "#evidence tr")
        assert any("sentry" in r.text for r in rows), [r.text for r in rows]
        figure = d.find_element(By.ID, "figure-link").get_attribute("href")
        assert figure is not None
        d.find_element(By.ID, "replay").click()
        time.sleep(1.0)
        d.save_screenshot(str(SHOTS / "3_alert_evidence_replay.png"))
        d.get(figure)  # figure 3 of the alert's moment, kept with the event

        def figure_shown() -> bool:
            if d.execute_script("return document.images.length && document.images[0].naturalWidth"):
                return True
            d.refresh()
            return False

        _until(figure_shown, 30.0, "the alert's figure 3")
        d.save_screenshot(str(SHOTS / "3b_alert_figure3.png"))
        d.back()
        _until(lambda: d.find_element(By.ID, "connection").text == "live", what="the WebSocket again")
        # set a role: the scorer takes it (the role comes back in its scores)
        # on a loaded machine the chosen track may end before the scorer's next scores: then
        # another live track is tried (at most three), each given WAIT_S / 2
        tried = []
        for _ in range(3):
            tid, (_, _, role) = next(iter(_tracks(d).items()))
            want = "intruder" if role != "intruder" else "guard"
            d.find_element(By.CSS_SELECTOR, f"#tracks li[data-track-id='{tid}']").click()
            d.find_element(By.CSS_SELECTOR, f"#role-buttons button[data-role='{want}']").click()
            def shown(tid: int = tid, want: str = want) -> bool:
                return _tracks(d).get(tid, (0, 0, ""))[2] == want

            try:
                _until(shown, WAIT_S / 2, f"track {tid} shown as {want}")
                break
            except AssertionError:
                tried.append((tid, d.find_element(By.ID, "message").text, tid in _tracks(d)))
        else:
            raise AssertionError(f"no role was taken: (track, message, still shown) {tried}")
        assert f"set to {want}" in d.find_element(By.ID, "message").text
        d.save_screenshot(str(SHOTS / "4_role_set.png"))
        # a service restart is reported on the page
        procs["scorer/main"].stop()
        _until(lambda: "went away" in d.find_element(By.ID, "notices").text, what="the scorer going away")
        procs["scorer/main"] = Proc(["darkpath", "scorer", "--site", sf, "--id", "main"])
        assert wait_for(lambda: "scorer/main" in live_names(replayed_run.site_file), 120.0, 0.5)
        _until(lambda: "scorer/main is back" in d.find_element(By.ID, "notices").text,
               what="the restart notice")
        d.save_screenshot(str(SHOTS / "5_service_restart.png"))
        # the history on the page, by time: everything since a minute before the test
        d.execute_script("document.getElementById('events').closest('details').open = true")
        since = time.strftime("%Y-%m-%dT%H:%M", time.localtime(time.time() - 3600))
        d.execute_script(f"document.getElementById('events-since').value = '{since}'")
        d.find_element(By.ID, "events-load").click()
        history = _until(lambda: d.find_element(By.ID, "events").text, what="the event history")
        assert "alert_raised" in history and "role" in history and "[figure 3]" in history
        d.save_screenshot(str(SHOTS / "5b_history.png"))
        # a viewer sees the site but cannot set roles
        d.find_element(By.ID, "logout").click()
        _login(d, url + "login", *VIEWER)
        _until(lambda: d.find_element(By.ID, "connection").text == "live", what="the viewer's page")
        assert "(viewer)" in d.find_element(By.ID, "who").text
        assert all(not b.is_enabled() for b in d.find_elements(By.CSS_SELECTOR, "#role-buttons button"))
        # a phone-sized screen: the map on top, the lists below it, nothing wider than the screen
        d.set_window_size(390, 844)
        time.sleep(1.0)
        assert d.execute_script("return document.documentElement.scrollWidth") <= 400
        assert d.find_element(By.ID, "map").size["width"] >= 300
        d.save_screenshot(str(SHOTS / "6_phone.png"))
        # and the history holds it all
        from darkpath.console.events import EventStore
        from darkpath.schemas.config import load_site

        db = load_site(replayed_run.site_file).console.events_db
        assert db is not None
        kinds = {e.kind for e in EventStore(db, 86400, readonly=True).query(limit=1000)}
        assert {"alert_raised", "role", "service", "refused"} <= kinds, kinds

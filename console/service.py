"""`darkpath console`: the operator's web page over a site's Zenoh traffic.

A :class:`~darkpath.bus.service.Service` (its Zenoh session from the site's ``zenoh`` section,
like every other service) that also runs an aiohttp web server: one page, a WebSocket pushing
the view model (console/view.py) at ``console.push_hz``, images of the map, the visibility heat
map and the cameras, the event history (console/events.py) and a Prometheus ``/metrics``.

Every route but the login page needs a logged-in session (cookie) or, for ``/metrics``, HTTP
basic credentials of a console user. Viewers look; operators may also set a track's role,
which goes out on ``darkpath/<site>/roles`` as a RoleAssignment.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import functools
import json
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh
from aiohttp import WSMsgType, web
from aiohttp.typedefs import Handler

from darkpath.bus.bridge import Bridge
from darkpath.bus.service import Service
from darkpath.console import protocol
from darkpath.console.accounts import authenticate
from darkpath.console.events import EventStore
from darkpath.console.metrics import prometheus_text
from darkpath.console.render import frame_jpeg, map_png, visibility_png
from darkpath.console.view import SiteView
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, M, decode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import (
    Alert,
    EdgeFrame,
    InterceptTarget,
    RobotPose,
    RoleAssignment,
    ScoreSet,
    ServiceStatus,
    TrackSet,
    VisibilityMapReply,
)
from darkpath.scorer.grid import load_map

STATIC = Path(__file__).resolve().parent / "static"
COOKIE = "darkpath_console"
QUERY_TIMEOUT_S = 2.0
GOAL_EVENT_EVERY_S = 10.0
MAX_CLIENTS = 64
WS_HARD_LIMIT = 1 << 20
LOGIN_ATTEMPTS = 10  # wrong logins from one address within LOGIN_WINDOW_S before it must wait
LOGIN_WINDOW_S = 60.0


@dataclass
class Login:
    user: str
    role: str
    expires: float


class ConsoleService(Service):
    name = "console"
    identity = "operator"  # it reads everything and puts the roles its operators set (bus/acl.py)

    def __init__(self, site: SiteConfig, instance: str | None = None,
                 on_ready: Callable[[str], object] | None = None) -> None:
        super().__init__(site, instance)
        self.cfg = site.console
        self.view = SiteView(site.site)
        self.grid = load_map(site.require_map("the console").path)
        self.logins: dict[str, Login] = {}
        self.clients: dict[web.WebSocketResponse, Login] = {}
        self.on_ready = on_ready
        self.url: str | None = None
        self._pushed_seq: tuple[int, int] | None = None
        self._verdicts: dict[int, str] = {}
        self._goal_events: dict[int, float] = {}
        self._vis_png: bytes | None = None
        self._runner: web.AppRunner | None = None
        self._sends: set[asyncio.Future[None]] = set()
        self._figure_busy = False
        self._busy: set[web.WebSocketResponse] = set()
        self._failed_logins: dict[str, list[float]] = {}
        assert self.cfg.events_db is not None
        self.events = EventStore(self.cfg.events_db, self.cfg.retention_days * 86400.0)

    # -- Zenoh ------------------------------------------------------------------------------
    async def setup(self) -> None:
        s = self.site.site
        self.roles_pub = self.publisher(keys.roles(s))
        self.subscribe(keys.tracks(s), self.on_tracks, maxlen=256)
        self.subscribe(keys.scores(s), self.on_messages)
        self.subscribe(keys.alerts(s), self.on_messages)
        self.subscribe(keys.intercept(s), self.on_messages)
        self.subscribe(keys.robot_pose(s), self.on_messages)
        self.subscribe(keys.all_status(s), self.on_messages)
        assert self.session is not None and self.loop is not None
        alive: Bridge[zenoh.Sample] = Bridge(self.loop, 1024)
        self._declared.append(self.session.liveliness().declare_subscriber(keys.all_alive(s), alive,
                                                                           history=True))
        self._bridges.append(alive)
        self._tasks.append(asyncio.ensure_future(self._pump(alive, self.on_alive)))

    def on_tracks(self, samples: list[zenoh.Sample]) -> None:
        for sample in samples:  # each set may carry past rows of newly confirmed tracks
            ts = self.decode_sample(sample, TrackSet)
            if ts is not None:
                self.view.on_tracks(ts)

    def on_messages(self, samples: list[zenoh.Sample]) -> None:
        for sample in samples:
            key = str(sample.key_expr)
            kind = key.split("/")[2]
            if kind == "scores":
                sc = self.decode_sample(sample, ScoreSet)
                if sc is not None:
                    self.view.on_scores(sc)
                    self._record_verdicts(sc)
            elif kind == "alerts":
                a = self.decode_sample(sample, Alert)
                if a is not None:
                    row = self.view.on_alert(a)
                    row["event_id"] = self.record(f"alert_{a.state}", row, a.track_id,
                                                  snapshot=self.view.snapshot())
                    if a.state == "raised" and row["event_id"] is not None:
                        self.figure_3(row["event_id"])
                    self.broadcast({"type": "alert", "alert": row})
            elif kind == "intercept":
                it = self.decode_sample(sample, InterceptTarget)
                if it is not None:
                    self.view.on_intercept(it)
                    last = self._goal_events.get(it.track_id, -1e18)
                    if time.time() - last > GOAL_EVENT_EVERY_S:
                        self._goal_events[it.track_id] = time.time()
                        self.record("goal", {"track_id": it.track_id, "x": it.x, "y": it.y,
                                             "t_target": it.t_target, "score": it.covert_score}, it.track_id)
            elif kind == "robot":
                pose = self.decode_sample(sample, RobotPose)
                if pose is not None:
                    self.view.on_robot(pose)
            elif kind == "status":
                st = self.decode_sample(sample, ServiceStatus)
                if st is not None:
                    before = len(self.view.notices)
                    self.view.on_status(st)
                    self._notices_since(before)

    def on_alive(self, samples: list[zenoh.Sample]) -> None:
        for sample in samples:
            parsed = keys.service_of_key(str(sample.key_expr))
            if parsed is None:
                continue
            before = len(self.view.notices)
            self.view.on_alive(*parsed, alive=sample.kind == zenoh.SampleKind.PUT)
            self._notices_since(before)

    def _notices_since(self, before: int) -> None:
        new = len(self.view.notices) - before
        for row in list(self.view.notices)[:max(new, 0)]:
            self.record("service", row)
            self.broadcast({"type": "notice", "notice": row})

    def _record_verdicts(self, sc: ScoreSet) -> None:
        for s in sc.scores:
            if s.verdict != "unknown" and self._verdicts.get(s.track_id) != s.verdict:
                self._verdicts[s.track_id] = s.verdict
                self.record("verdict", {"track_id": s.track_id, "verdict": s.verdict,
                                        "score": s.covert_score, "role": s.role}, s.track_id)

    def record(self, kind: str, body: dict[str, Any], track_id: int | None = None,
               snapshot: dict[str, Any] | None = None) -> int | None:
        try:
            event_id = self.events.add(self.site.site, kind, body, track_id, snapshot)
            self.count("events_written")
            return event_id
        except Exception as exc:  # the history must never take the page down
            self.count("events_failed")
            self.log.warning("event history write failed: %s", exc)
            return None

    def figure_path(self, event_id: int) -> Path:
        assert self.cfg.events_db is not None
        return self.cfg.events_db.parent / f"{self.cfg.events_db.stem}.figures" / f"{int(event_id)}.png"

    def figure_3(self, event_id: int) -> None:
        """The paper's figure 3 of the moment (darkpath snapshot), drawn off the loop, one at a time."""
        if self._figure_busy or self.session is None:
            self.count("figures_skipped")
            return
        self._figure_busy = True
        out = self.figure_path(event_id)
        session, site, keep_s = self.session, self.site, self.cfg.retention_days * 86400.0
        seen, grid = self.view.track_view(), self.grid
        when = self.view.tracks.t if self.view.tracks is not None else None

        def draw() -> None:
            from darkpath.commands.snapshot import gather
            from darkpath.snapshot import render_snapshot

            out.parent.mkdir(parents=True, exist_ok=True)
            for old in out.parent.glob("*.png"):  # the figures follow the history's retention
                if time.time() - old.stat().st_mtime > keep_s:
                    old.unlink(missing_ok=True)
            got = gather(session, site, timeout=2.0, scores_wait=0.6)
            # the tracks fusion answers with (particles included), else those the console saw
            tracks = got.tracks if "tracks" in got.answered else seen
            title = f"site {site.site}" + (f"  tracks t={when:.2f}s" if when is not None else "") \
                + f"  ({time.strftime('%Y-%m-%d %H:%M:%S')})"
            render_snapshot(out, got.frames, grid, tracks, fov_deg=site.scorer.fov_deg,
                            max_range=site.scorer.max_range_m, title=title)

        def done(fut: asyncio.Future[None]) -> None:
            self._figure_busy = False
            if fut.exception() is not None:
                self.count("figures_failed")
                self.log.warning("figure 3 for event %d failed: %s", event_id, fut.exception())
            else:
                self.count("figures")

        task = asyncio.ensure_future(asyncio.to_thread(draw))
        self._sends.add(task)
        task.add_done_callback(self._sends.discard)
        task.add_done_callback(done)

    def set_role(self, login: Login, msg: protocol.SetRole) -> str:
        """Put the RoleAssignment on the bus, or raise ProtocolError saying why not."""
        if login.role != "operator":
            raise protocol.ProtocolError(f"{login.user} is a viewer: viewers can only look")
        if not self.view.has_track(msg.track_id):
            raise protocol.ProtocolError(f"track {msg.track_id} does not exist (not in the latest track set)")
        ra = RoleAssignment(site=self.site.site, track_id=msg.track_id, role=msg.role,
                            t=self.view.tracks.t if self.view.tracks is not None else 0.0)
        self.put("", ra, self.roles_pub)
        self.record("role", {"track_id": msg.track_id, "role": msg.role, "user": login.user}, msg.track_id)
        self.log.info("%s set track %d to %s", login.user, msg.track_id, msg.role)
        return f"track {msg.track_id} set to {'clear' if msg.role == 'unknown' else msg.role}"

    async def query_one(self, key: str, cls: type[M]) -> M | None:
        assert self.session is not None
        session = self.session

        def get() -> M | None:
            for reply in session.get(key, timeout=QUERY_TIMEOUT_S):
                if reply.ok is not None:
                    return decode(reply.ok.payload.to_bytes(), cls)
            return None

        return await asyncio.to_thread(get)

    # -- web --------------------------------------------------------------------------------
    def login_of(self, request: web.Request) -> Login | None:
        token = request.cookies.get(COOKIE)
        if not token:
            return None
        login = self.logins.get(token)
        if login is None:
            return None
        if login.expires < time.time():
            self.logins.pop(token, None)
            return None
        return login

    def basic_login(self, request: web.Request) -> Login | None:
        header = request.headers.get("Authorization", "")
        if not header.startswith("Basic "):
            return None
        try:
            user, _, password = base64.b64decode(header[6:]).decode().partition(":")
        except (ValueError, UnicodeDecodeError):
            return None
        u = authenticate(self.cfg.users, user, password)
        return None if u is None else Login(user, u.role, time.time() + 60)

    @web.middleware
    async def require_login(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        if request.path in ("/login", "/static/style.css"):
            return await handler(request)
        login = self.login_of(request)
        if login is None and request.path == "/metrics":
            login = await asyncio.to_thread(self.basic_login, request)
            if login is None:
                raise web.HTTPUnauthorized(headers={"WWW-Authenticate": 'Basic realm="darkpath console"'})
        if login is None:
            if request.path == "/":
                raise web.HTTPFound("/login")
            raise web.HTTPUnauthorized(text="log in first")
        request["login"] = login
        resp = await handler(request)
        return resp

    @staticmethod
    @web.middleware
    async def headers(request: web.Request, handler: Handler) -> web.StreamResponse:
        resp = await handler(request)
        resp.headers.setdefault("X-Frame-Options", "DENY")
        resp.headers.setdefault("X-Content-Type-Options", "nosniff")
        resp.headers.setdefault("Referrer-Policy", "no-referrer")
        resp.headers.setdefault("Content-Security-Policy",
                                "default-src 'self'; img-src 'self' data: blob:; connect-src 'self'")
        resp.headers.setdefault("Cache-Control", "no-store")
        return resp

    def app(self) -> web.Application:
        app = web.Application(middlewares=[self.headers, self.require_login], client_max_size=16 * 1024)
        app.router.add_get("/login", self.get_login)
        app.router.add_post("/login", self.post_login)
        app.router.add_post("/logout", self.post_logout)
        app.router.add_get("/", self.get_page)
        app.router.add_get("/ws", self.websocket)
        app.router.add_get("/metrics", self.get_metrics)
        app.router.add_get("/api/site", self.get_site)
        app.router.add_get("/api/map.png", self.get_map)
        app.router.add_get("/api/visibility.png", self.get_visibility)
        app.router.add_get("/api/camera/{camera}.jpg", self.get_camera)
        app.router.add_get("/api/events", self.get_events)
        app.router.add_get("/api/events/{id}/snapshot", self.get_event_snapshot)
        app.router.add_get("/api/events/{id}/figure.png", self.get_event_figure)
        app.router.add_static("/static", STATIC, show_index=False)
        return app

    async def get_login(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "login.html")

    async def post_login(self, request: web.Request) -> web.StreamResponse:
        peer = request.remote or "?"
        now = time.time()
        recent = [t for t in self._failed_logins.get(peer, []) if now - t < LOGIN_WINDOW_S]
        self._failed_logins[peer] = recent
        if len(recent) >= LOGIN_ATTEMPTS:
            self.count("logins_throttled")
            raise web.HTTPTooManyRequests(text=f"{len(recent)} wrong logins from {peer}: wait a minute")
        form = await request.post()
        user, password = str(form.get("user", ""))[:64], str(form.get("password", ""))[:256]
        account = await asyncio.to_thread(authenticate, self.cfg.users, user, password)
        if account is None:
            self._failed_logins[peer].append(now)
            self.count("logins_refused")
            self.record("refused", {"what": "login", "user": user, "peer": request.remote})
            page = (STATIC / "login.html").read_text().replace(
                "<!--error-->", '<p class="error" id="login-error">Wrong user name or password.</p>')
            return web.Response(text=page, status=401, content_type="text/html")
        token = secrets.token_urlsafe(32)
        self.logins[token] = Login(user, account.role, time.time() + self.cfg.session_hours * 3600)
        self.count("logins")
        resp = web.HTTPFound("/")
        resp.set_cookie(COOKIE, token, httponly=True, samesite="Strict", secure=request.secure,
                        max_age=int(self.cfg.session_hours * 3600))
        return resp

    async def post_logout(self, request: web.Request) -> web.StreamResponse:
        self.logins.pop(request.cookies.get(COOKIE, ""), None)
        resp = web.HTTPFound("/login")
        resp.del_cookie(COOKIE)
        return resp

    async def get_page(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def get_site(self, request: web.Request) -> web.StreamResponse:
        g, sc = self.grid, self.site.scorer
        login: Login = request["login"]
        return web.json_response({
            "site": self.site.site, "user": login.user, "role": login.role,
            "map": {"resolution": g.resolution, "origin": list(g.origin),
                    "rows": g.shape[0], "cols": g.shape[1]},
            "fov_deg": sc.fov_deg, "fov_range_m": sc.max_range_m or sc.proximity_d_max_m,
            "cameras": list(self.site.cameras), "push_hz": self.cfg.push_hz,
        })

    async def get_map(self, request: web.Request) -> web.StreamResponse:
        return web.Response(body=map_png(self.grid), content_type="image/png")

    async def get_visibility(self, request: web.Request) -> web.StreamResponse:
        if self._vis_png is None:
            try:
                reply = await self.query_one(keys.visibility_map(self.site.site), VisibilityMapReply)
            except DecodeError as exc:
                raise web.HTTPBadGateway(text=f"the scorer's visibility map is invalid: {exc}") from None
            if reply is None:
                raise web.HTTPServiceUnavailable(text="no scorer answered for the visibility map")
            self._vis_png = visibility_png(reply.visibility, reply.max_value)
        return web.Response(body=self._vis_png, content_type="image/png")

    async def get_camera(self, request: web.Request) -> web.StreamResponse:
        cam = request.match_info["camera"]
        if cam not in self.site.cameras:
            raise web.HTTPNotFound(text=f"no camera {cam!r} on this site")
        try:
            frame = await self.query_one(keys.edge_frame(self.site.site, cam) + "?mask=1", EdgeFrame)
        except DecodeError as exc:
            raise web.HTTPBadGateway(text=f"camera {cam}: invalid frame: {exc}") from None
        if frame is None:
            raise web.HTTPServiceUnavailable(text=f"camera {cam}: no edge answered")
        try:
            body = await asyncio.to_thread(frame_jpeg, frame)
        except ValueError as exc:
            raise web.HTTPBadGateway(text=str(exc)) from None
        return web.Response(body=body, content_type="image/jpeg")

    async def get_events(self, request: web.Request) -> web.StreamResponse:
        q = request.query
        try:
            msg = protocol.parse(json.dumps({"type": "events", "since": _opt_float(q.get("since")),
                                             "until": _opt_float(q.get("until")),
                                             "limit": int(q.get("limit", 200))}), 1024)
        except (ValueError, protocol.ProtocolError) as exc:
            raise web.HTTPBadRequest(text=str(exc)) from None
        assert isinstance(msg, protocol.EventsQuery)
        rows = [e.row() for e in self.events.query(msg.since, msg.until, msg.limit)]
        return web.json_response(rows)

    async def get_event_snapshot(self, request: web.Request) -> web.StreamResponse:
        try:
            event_id = int(request.match_info["id"])
        except ValueError:
            raise web.HTTPBadRequest(text="event id must be an integer") from None
        snap = self.events.snapshot(event_id)
        if snap is None:
            raise web.HTTPNotFound(text=f"event {event_id} has no snapshot")
        return web.json_response(snap)

    async def get_event_figure(self, request: web.Request) -> web.StreamResponse:
        try:
            path = self.figure_path(int(request.match_info["id"]))
        except ValueError:
            raise web.HTTPBadRequest(text="event id must be an integer") from None
        if not path.is_file():
            raise web.HTTPNotFound(text="no figure for that event (only raised alerts have one)")
        return web.FileResponse(path)

    async def get_metrics(self, request: web.Request) -> web.StreamResponse:
        own = (self.name, self.instance)
        rows = [(s.status, s.alive) for k, s in self.view.services.items()
                if s.status is not None and k != own]
        rows.append((self.status_message(), True))
        return web.Response(text=prometheus_text(rows), content_type="text/plain", charset="utf-8",
                            headers={"X-Prometheus-Format": "0.0.4"})

    async def websocket(self, request: web.Request) -> web.StreamResponse:
        login: Login = request["login"]
        origin = request.headers.get("Origin")
        if origin is not None and origin.split("://", 1)[-1] != request.host:
            raise web.HTTPForbidden(text="WebSocket from another origin")
        if len(self.clients) >= MAX_CLIENTS:
            raise web.HTTPServiceUnavailable(text="too many pages open")
        # past WS_HARD_LIMIT the connection is closed (1009); up to it a message over
        # console.max_message_bytes is answered with an error and the page stays connected
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=WS_HARD_LIMIT)
        await ws.prepare(request)
        self.clients[ws] = login
        self.count("pages_opened")
        try:
            await ws.send_str(json.dumps({**self.view.snapshot(), "user": login.user, "role": login.role}))
            async for msg in ws:
                if msg.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                    await self.answer(ws, login, msg.data)
                elif msg.type == WSMsgType.ERROR:
                    self.count("ws_refused")
                    self.log.info("WebSocket of %s closed on an error: %s", login.user, ws.exception())
        finally:
            self.clients.pop(ws, None)
        return ws

    async def answer(self, ws: web.WebSocketResponse, login: Login, raw: str | bytes) -> None:
        reply: dict[str, Any]
        try:
            msg = protocol.parse(raw, self.cfg.max_message_bytes)
            if isinstance(msg, protocol.SetRole):
                reply = {"type": "ok", "what": "set_role", "text": self.set_role(login, msg)}
            else:
                rows = [e.row() for e in self.events.query(msg.since, msg.until, msg.limit)]
                reply = {"type": "events", "events": rows}
        except protocol.ProtocolError as exc:
            self.count("ws_refused")
            reply = {"type": "error", "text": str(exc)}
        await ws.send_str(json.dumps(reply))

    def broadcast(self, message: dict[str, Any], skippable: bool = False) -> None:
        """Send to every page; a ``skippable`` message (a frame) skips a page still busy with its
        previous one, so a slow phone gets fewer frames instead of a growing queue."""
        if not self.clients:
            return
        text = json.dumps(message)
        for ws in list(self.clients):
            if ws.closed:
                continue
            if skippable and ws in self._busy:
                self.count("frames_skipped")
                continue
            self._busy.add(ws)
            task = asyncio.ensure_future(_send(ws, text))
            self._sends.add(task)
            task.add_done_callback(self._sends.discard)
            task.add_done_callback(functools.partial(self._sent, ws))

    def _sent(self, ws: web.WebSocketResponse, _task: asyncio.Future[None]) -> None:
        self._busy.discard(ws)

    async def push_loop(self) -> None:
        assert self.stopping is not None
        period = 1.0 / self.cfg.push_hz
        last_services = 0.0
        while not self.stopping.is_set():
            await asyncio.sleep(period)
            ts = self.view.tracks
            seq = None if ts is None else (ts.epoch, ts.seq)
            now = time.monotonic()
            if seq == self._pushed_seq and now - last_services < 1.0:
                continue
            self._pushed_seq, last_services = seq, now
            self.broadcast(self.view.frame(), skippable=True)

    async def main(self) -> None:
        assert self.stopping is not None
        self._runner = web.AppRunner(self.app(), access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.cfg.listen, self.cfg.port)
        await site.start()
        port = self._runner.addresses[0][1]
        host = "127.0.0.1" if self.cfg.listen in ("0.0.0.0", "") else self.cfg.listen
        self.url = f"http://{host}:{port}/"
        self.log.info("console at %s (%d users)", self.url, len(self.cfg.users))
        if self.on_ready is not None:
            self.on_ready(self.url)
        push = asyncio.ensure_future(self.push_loop())
        try:
            await self.stopping.wait()
        finally:
            push.cancel()
            for ws in list(self.clients):
                with contextlib.suppress(Exception):
                    await ws.close()
            await self._runner.cleanup()
            self.events.close()

    def status_info(self) -> dict[str, float | int | str | None]:
        return {"pages": len(self.clients), "tracks": len(self.view.track_rows()),
                "alerts": sum(1 for a in self.view.alerts if a["state"] == "raised")}


async def _send(ws: web.WebSocketResponse, text: str) -> None:
    with contextlib.suppress(ConnectionError, RuntimeError):
        await ws.send_str(text)


def _opt_float(v: str | None) -> float | None:
    return float(v) if v else None  # None or "": no bound

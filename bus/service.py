"""The runtime every darkpath service shares.

A :class:`Service` owns one Zenoh session, a liveliness token
(``darkpath/<site>/alive/<service>/<id>``), a periodic :class:`ServiceStatus` on
``darkpath/<site>/status/<service>/<id>``, counters, and clean shutdown on SIGINT/SIGTERM.
Subclasses declare their subscriptions and queryables in :meth:`setup` and do their work in
:meth:`main`; everything of theirs runs on the asyncio loop (uvloop), never on Zenoh's thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import secrets
import signal
import socket
import time
from collections import defaultdict
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

import zenoh

from darkpath.bus.bridge import Bridge
from darkpath.bus.session import open_session
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode, encode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import Message, ServiceStatus

M = TypeVar("M", bound=Message)
MSGPACK = zenoh.Encoding("application/msgpack")
CLOSE_TIMEOUT_S = 1.5
INTAKE_BYTES = 16 * 2**20  # per subscription, shared fairly among the keys it matches
HANDLER_BUDGET_S = 0.005  # handler work per loop turn before cycles and status get the loop
MAX_CHUNK = 1024
CONNECTION_POLL_S = 0.1
EPOCH_BITS = 62


def new_epoch() -> int:
    """A session epoch: random, positive, 62 bits (0 means unknown on the wire)."""
    return secrets.randbelow(2**EPOCH_BITS - 1) + 1


def connection_state(session: zenoh.Session, mode: str) -> str:
    """``connected`` while the session has a router (a peer: any peer), else ``disconnected``;
    a router is ``listening``."""
    if mode == "router":
        return "listening"
    linked = session.info.peers_zid() if mode == "peer" else session.info.routers_zid()
    return "connected" if list(linked) else "disconnected"


def default_instance() -> str:
    host = socket.gethostname().split(".")[0]
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in host) or "host"
    return f"{safe}-{os.getpid()}"


class Service:
    """Base class of the edge, fusion, scorer and bridge services."""

    name = "service"
    identity = "core"  # the certificate this service presents on a secured site (bus/acl.py)

    def __init__(self, site: SiteConfig, instance: str | None = None, status_period_s: float = 1.0):
        self.site = site
        self.instance = keys.check_name(instance or default_instance(), "id")
        self.status_period_s = status_period_s
        self.log = logging.getLogger(f"darkpath.{self.name}.{self.instance}")
        self.counters: dict[str, int] = defaultdict(int)
        self._rate_counts: dict[str, int] = defaultdict(int)
        self.rates: dict[str, float] = {}
        self.state = "starting"
        self.session: zenoh.Session | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.stopping: asyncio.Event | None = None
        self._declared: list[Any] = []
        self._bridges: list[Bridge[Any]] = []
        self._warned_sources: set[str] = set()
        self._started = time.monotonic()
        self._tasks: list[asyncio.Task[Any]] = []
        self.epoch = new_epoch()
        self.connection = "connecting"
        self.connection_since = time.time()
        self._mode: str = site.zenoh.mode

    # -- hooks for subclasses -------------------------------------------------------------
    async def setup(self) -> None:
        """Declare subscriptions and queryables."""

    async def main(self) -> None:
        """The service's work; return (or wait on ``self.stopping``) to end."""
        assert self.stopping is not None
        await self.stopping.wait()

    def status_info(self) -> dict[str, float | int | str | None]:
        return {}

    def session_overrides(self) -> dict[str, object]:
        """Changes to the site's Zenoh settings for this service (the router listens)."""
        return {}

    async def teardown(self) -> None:
        """Called before the session closes."""

    def on_connection(self, state: str) -> None:
        """Called on the loop when the connection state changes (the edge sends its backlog)."""

    # -- helpers --------------------------------------------------------------------------
    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n
        self._rate_counts[name] += n

    def put(self, key: str, message: Message, publisher: zenoh.Publisher | None = None) -> None:
        payload = encode(message)
        if publisher is not None:
            publisher.put(payload)
        else:
            assert self.session is not None
            self.session.put(key, payload, encoding=MSGPACK)
        self.count(f"out.{message.kind}")

    def publisher(self, key: str, drop: bool = False) -> zenoh.Publisher:
        """A msgpack publisher; ``drop`` trades completeness for latency under back-pressure."""
        assert self.session is not None
        cc = zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK
        pub = self.session.declare_publisher(key, encoding=MSGPACK, congestion_control=cc)
        self._declared.append(pub)
        return pub

    def decode_sample(self, sample: zenoh.Sample, expect: type[M]) -> M | None:
        """Decode or count-and-drop (logged once per source key)."""
        key = str(sample.key_expr)
        try:
            msg = decode(sample.payload.to_bytes(), expect)
        except DecodeError as exc:
            self.count("invalid")
            if key not in self._warned_sources:
                self._warned_sources.add(key)
                self.log.warning("dropping invalid message from %s: %s", key, exc)
            return None
        self.count(f"in.{expect.kind}")
        return msg

    def subscribe(
        self, key: str, on_batch: Callable[[list[zenoh.Sample]], Awaitable[None] | None],
        maxlen: int = 8192, max_bytes: int = INTAKE_BYTES,
    ) -> Bridge[zenoh.Sample]:
        """Samples on ``key`` delivered to ``on_batch`` on the loop, a few ms of work at a time;
        at most ``max_bytes`` held, each key that matches ``key`` its fair share of them."""
        assert self.session is not None and self.loop is not None
        bridge: Bridge[zenoh.Sample] = Bridge(
            self.loop, maxlen, key=lambda s: str(s.key_expr), size=lambda s: len(s.payload),
            max_bytes=max_bytes)
        self._declared.append(self.session.declare_subscriber(key, bridge))
        self._bridges.append(bridge)
        self._tasks.append(asyncio.ensure_future(self._pump(bridge, on_batch)))
        return bridge

    def queryable(
        self, key: str, answer: Callable[[zenoh.Query], None], maxlen: int = 256
    ) -> Bridge[zenoh.Query]:
        """Queries on ``key`` answered by ``answer`` on the loop; each query is dropped after."""
        assert self.session is not None and self.loop is not None
        bridge: Bridge[zenoh.Query] = Bridge(self.loop, maxlen, key=lambda q: str(q.key_expr))
        self._declared.append(self.session.declare_queryable(key, bridge))
        self._bridges.append(bridge)

        def answer_and_drop(batch: list[zenoh.Query]) -> None:
            for q in batch:
                try:
                    answer(q)
                    self.count("queries")
                except Exception as exc:
                    self.count("query_errors")
                    self.log.warning("query %s failed: %s", q.selector, exc)
                    with contextlib.suppress(Exception):
                        q.reply_err(str(exc).encode())
                finally:
                    q.drop()

        self._tasks.append(asyncio.ensure_future(self._pump(bridge, answer_and_drop)))
        return bridge

    async def _pump(self, bridge: Bridge[Any], handler: Callable[[list[Any]], Any]) -> None:
        """Hand ``bridge``'s items to ``handler`` in chunks sized to HANDLER_BUDGET_S of work,
        yielding the loop between chunks."""
        assert self.stopping is not None
        chunk = 16
        while not self.stopping.is_set():
            batch = await bridge.get_batch(timeout=0.2, max_items=chunk)
            if not batch:
                continue
            t0 = time.perf_counter()
            try:
                result = handler(batch)
                if asyncio.iscoroutine(result):
                    await result
            except Exception:
                self.count("handler_errors")
                self.log.exception("handler failed on a batch of %d", len(batch))
            dt = time.perf_counter() - t0
            if dt > HANDLER_BUDGET_S:
                chunk = max(1, chunk // 2)
            elif dt < HANDLER_BUDGET_S / 2 and len(batch) == chunk:
                chunk = min(MAX_CHUNK, chunk * 2)
            await asyncio.sleep(0)

    def status_message(self) -> ServiceStatus:
        counters = dict(self.counters)
        counters["bridge_dropped"] = sum(b.dropped for b in self._bridges)
        for b in self._bridges:
            for key, n in list(b.dropped_by_key.items()):
                counters[f"dropped:{key}"] = n
        return ServiceStatus(
            site=self.site.site, service=self.name, instance=self.instance, t=time.time(),
            uptime_s=time.monotonic() - self._started, state=self.state,
            rates=dict(self.rates), counters=counters, info=self.status_info(),
            epoch=self.epoch, connection=self.connection, connection_since=self.connection_since,
        )

    def _check_connection(self) -> None:
        """Note a change of the connection state: logged and counted once per change."""
        assert self.session is not None
        state = connection_state(self.session, self._mode)
        if state == self.connection:
            return
        now = time.time()
        held = now - self.connection_since
        was, self.connection, self.connection_since = self.connection, state, now
        self.count(f"connection.{state}")
        if state == "disconnected":
            self.log.warning("lost the router (%s for %.1f s before)", was, held)
        else:
            self.log.info("%s (%s for %.1f s before)", state, was, held)
        self.on_connection(state)

    async def _connection_loop(self) -> None:
        assert self.stopping is not None
        while not self.stopping.is_set():
            try:
                self._check_connection()
            except Exception as exc:  # the watch must never take the service down
                self.log.warning("connection check failed: %s", exc)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stopping.wait(), CONNECTION_POLL_S)

    async def _status_loop(self) -> None:
        assert self.stopping is not None
        key = keys.status(self.site.site, self.name, self.instance)
        pub = self.publisher(key)
        last = time.monotonic()
        while not self.stopping.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stopping.wait(), self.status_period_s)
            now = time.monotonic()
            dt = max(now - last, 1e-6)
            self.rates = {k: v / dt for k, v in self._rate_counts.items()}
            self._rate_counts.clear()
            last = now
            try:
                pub.put(encode(self.status_message()))
            except Exception as exc:  # a status must never take the service down
                self.log.warning("status publish failed: %s", exc)

    def request_stop(self) -> None:
        if self.stopping is not None and self.loop is not None:
            self.loop.call_soon_threadsafe(self.stopping.set)

    # -- lifecycle ------------------------------------------------------------------------
    async def run_async(self) -> int:
        self.loop = asyncio.get_running_loop()
        self.stopping = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                self.loop.add_signal_handler(sig, self.stopping.set)
        overrides = {"identity": self.identity, **self.session_overrides()}
        self._mode = str(overrides.get("mode", self.site.zenoh.mode))
        self.log.info("opening Zenoh session to %s as %s", self.site.zenoh.connect, self.identity)
        self.session = await asyncio.to_thread(open_session, self.site.zenoh, **overrides)
        token: zenoh.LivelinessToken | None = None
        code = 0
        try:
            await self.setup()
            # alive means ready: subscriptions and queryables are declared
            token = self.session.liveliness().declare_token(
                keys.alive(self.site.site, self.name, self.instance)
            )
            self.state = "running" if self.state == "starting" else self.state
            self._check_connection()
            self._tasks.append(asyncio.ensure_future(self._connection_loop()))
            self._tasks.append(asyncio.ensure_future(self._status_loop()))
            main = asyncio.ensure_future(self.main())
            stop = asyncio.ensure_future(self.stopping.wait())
            done, _ = await asyncio.wait({main, stop}, return_when=asyncio.FIRST_COMPLETED)
            if main in done and main.exception() is not None:
                self.log.error("service failed: %r", main.exception())
                code = 1
            self.stopping.set()
            for t in (main, stop):
                t.cancel()
        finally:
            self.state = "stopping"
            self.stopping.set()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.teardown(), 0.5)
            for t in self._tasks:
                t.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)
            await self._close(token)
        return code

    async def _close(self, token: zenoh.LivelinessToken | None) -> None:
        def close() -> None:
            if token is not None:
                with contextlib.suppress(Exception):
                    token.undeclare()
            for d in reversed(self._declared):
                with contextlib.suppress(Exception):
                    d.undeclare()
            assert self.session is not None
            self.session.close()

        try:
            await asyncio.wait_for(asyncio.to_thread(close), CLOSE_TIMEOUT_S)
        except TimeoutError:
            self.log.warning("Zenoh session did not close within %.1f s", CLOSE_TIMEOUT_S)
        self.log.info("stopped")

    def run(self) -> int:
        """Run on uvloop until SIGINT/SIGTERM; returns the exit code."""
        import uvloop

        return uvloop.run(self.run_async())

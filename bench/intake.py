"""bench/intake: the cost of bounded, fair intake (bus/bridge.py) against a plain queue.

    python bench/intake.py [--items 200000]

Items go in from one thread and are drained on an asyncio loop, as Zenoh's callback thread
feeds a service. The anchor is ``queue.SimpleQueue`` (C, unbounded, no keys, no bytes); the
Bridge keeps per-key buffers, a byte budget with fair shares, and drains round-robin. Two
cases: four quiet keys, and one key flooding beside three quiet ones (the flood is dropped
from, the quiet keys lose nothing). Prints items/s and the ratio; both run interleaved in one
process so load from other processes hits both alike.
"""

from __future__ import annotations

import argparse
import asyncio
import queue
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from darkpath.bus.bridge import Bridge  # noqa: E402

SIZE = 400  # bytes of a typical blob batch


def keys_for(n: int, flood: bool) -> list[str]:
    if not flood:
        return [f"cam{i % 4}" for i in range(n)]
    return ["flood" if i % 10 else f"cam{(i // 10) % 3}" for i in range(n)]


def run_anchor(items: list[str]) -> float:
    q: queue.SimpleQueue[str] = queue.SimpleQueue()
    t0 = time.perf_counter()

    def feed() -> None:
        for k in items:
            q.put(k)

    th = threading.Thread(target=feed)
    th.start()
    got = 0
    while got < len(items):
        q.get()
        got += 1
    th.join()
    return len(items) / (time.perf_counter() - t0)


def run_bridge(items: list[str]) -> tuple[float, dict[str, int]]:
    async def main() -> tuple[float, dict[str, int]]:
        loop = asyncio.get_running_loop()
        bridge: Bridge[str] = Bridge(loop, maxlen=len(items), key=lambda k: k, size=lambda _k: SIZE,
                                     max_bytes=16 * 2**20)
        t0 = time.perf_counter()

        def feed() -> None:
            for k in items:
                bridge(k)

        th = threading.Thread(target=feed)
        th.start()
        got = 0
        while got + bridge.dropped < len(items):
            got += len(await bridge.get_batch(timeout=0.5, max_items=256))
        th.join()
        return len(items) / (time.perf_counter() - t0), dict(bridge.dropped_by_key)

    return asyncio.run(main())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--items", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    for flood in (False, True):
        items = keys_for(args.items, flood)
        anchor: list[float] = []
        ours: list[float] = []
        drops: dict[str, int] = {}
        for _ in range(args.repeats):
            anchor.append(run_anchor(items))
            rate, drops = run_bridge(items)
            ours.append(rate)
        a, b = max(anchor), max(ours)
        name = "one key flooding, three quiet" if flood else "four quiet keys"
        print(f"{name}: SimpleQueue {a:,.0f} items/s, Bridge {b:,.0f} items/s, "
              f"ratio {b / a:.2f}; drops {drops or 'none'}")


if __name__ == "__main__":
    main()

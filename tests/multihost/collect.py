"""What the core host sees, as JSON lines: ``python -m tests.multihost.collect SITE OUT
[--no-blobs]`` (without the blob batches the fusion is their only subscriber, as on a site).

Lines: blob batches ``{"k": "b", "w": wall, "cam", "e": epoch, "s": seq, "t"}``, track sets
``{"k": "t", "w", "t", "x": [x of each confirmed track]}`` and statuses ``{"k": "s", "w",
"svc", "id", "conn", "since", "epoch", "counters"}``. Runs until SIGTERM."""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

import numpy as np
import zenoh

from darkpath.bus.session import open_session
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import BlobBatch, ServiceStatus, TrackSet


def main(site_path: str, out_path: str, blobs: bool = True) -> int:
    site = load_site(site_path, cameras=())
    lock = threading.Lock()
    out = open(out_path, "a", buffering=1)  # noqa: SIM115 - closed at the end of main

    def write(row: dict[str, object]) -> None:
        with lock:
            out.write(json.dumps(row) + "\n")

    def on_blobs(s: zenoh.Sample) -> None:
        try:
            b = decode(s.payload.to_bytes(), BlobBatch)
        except DecodeError:
            return
        write({"k": "b", "w": time.time(), "cam": b.camera, "e": b.epoch, "s": b.seq, "t": b.t})

    def on_tracks(s: zenoh.Sample) -> None:
        try:
            ts = decode(s.payload.to_bytes(), TrackSet)
        except DecodeError:
            return
        xs = np.asarray(ts.mean)[np.asarray(ts.status) == 1, 0].tolist() if len(ts) else []
        write({"k": "t", "w": time.time(), "t": ts.t, "x": xs})

    def on_status(s: zenoh.Sample) -> None:
        try:
            st = decode(s.payload.to_bytes(), ServiceStatus)
        except DecodeError:
            return
        write({"k": "s", "w": time.time(), "svc": st.service, "id": st.instance,
               "conn": st.connection, "since": st.connection_since, "epoch": st.epoch,
               "counters": st.counters, "info": st.info})

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(site.zenoh) as session:
        subs = [session.declare_subscriber(keys.tracks(site.site), on_tracks),
                session.declare_subscriber(keys.all_status(site.site), on_status)]
        if blobs:
            subs.append(session.declare_subscriber(keys.all_blobs(site.site), on_blobs))
        write({"k": "ready", "w": time.time()})
        stop.wait()
        for sub in subs:
            sub.undeclare()
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], "--no-blobs" not in sys.argv[3:]))

"""A minimal service for the bus tests: every BlobBatch in becomes a TrackSet out (same seq)."""

from __future__ import annotations

import sys

import zenoh

from darkpath.bus.service import Service
from darkpath.schemas import keys
from darkpath.schemas.config import load_site
from darkpath.schemas.models import BlobBatch, TrackSet


class EchoService(Service):
    name = "echo"

    async def setup(self) -> None:
        self.out = self.publisher(keys.tracks(self.site.site))
        self.subscribe(keys.all_blobs(self.site.site), self.on_blobs)

    def on_blobs(self, samples: list[zenoh.Sample]) -> None:
        for s in samples:
            batch = self.decode_sample(s, BlobBatch)
            if batch is not None:
                self.put("", TrackSet(site=self.site.site, seq=batch.seq, t=batch.t), self.out)


if __name__ == "__main__":
    from darkpath.common import setup_logging

    setup_logging()
    logging_site = load_site(sys.argv[1])
    raise SystemExit(EchoService(logging_site, sys.argv[2] if len(sys.argv) > 2 else "e1").run())

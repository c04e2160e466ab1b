"""Track ids that stay unique across fusion restarts: ids are reserved in blocks on disk.

The file holds the first id not yet reserved; a fusion (re)start takes ids from there and
reserves the next block before using it, so even a process killed without warning never hands
out an id twice. Ids skipped by a restart are simply never used.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

BLOCK = 1000


class IdReservation:
    def __init__(self, path: Path, block: int = BLOCK) -> None:
        self.path = path
        self.block = block
        self.failed = False
        self.reserved = self._read()

    def _read(self) -> int:
        with contextlib.suppress(OSError, ValueError, TypeError, KeyError):
            value = int(json.loads(self.path.read_text())["reserved"])
            if value >= 1:
                return value
        return 1

    def _write(self, reserved: int) -> None:
        """Persist the reservation; an unwritable folder is logged once, never fatal (ids then
        stay unique within this run only)."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"reserved": reserved}))
            os.replace(tmp, self.path)
        except OSError as exc:
            if not self.failed:
                log.warning("cannot keep track ids in %s (%s): a restart may reuse ids", self.path, exc)
            self.failed = True
        self.reserved = reserved

    def start(self) -> int:
        """The first id this run may use (its block is reserved before it is returned)."""
        first = self.reserved
        self._write(first + self.block)
        return first

    def ensure(self, next_id: int) -> None:
        """Reserve ahead once ``next_id`` nears the end of the reserved block."""
        if next_id + self.block // 10 >= self.reserved:
            self._write(next_id + self.block)

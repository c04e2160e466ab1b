"""Open alerts kept across a scorer restart (kill -9 included).

Every raise and clear rewrites a small JSON file (temp file + os.replace, so a crash leaves the
old or the new file, never half of one): track id -> raised time, score, position. At start the
scorer loads it and re-attaches each open alert to its track when that id appears again (track
ids are unique within a site's run, fusion/ids.py), so the person is not alerted again as new,
is cleared the usual way when the track ends, and keeps its intercept targets. An open alert
whose track is not seen for ``ttl_s`` (the scorer's track timeout) after the restart is given
back by :meth:`OpenAlerts.expire` to be published as cleared. At most ``max_alerts`` are kept
(the oldest raised go first); a corrupt or unreadable file is counted and ignored.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

MAX_OPEN_ALERTS = 256


@dataclass(frozen=True)
class OpenAlert:
    t: float  # raised at (track-set time)
    score: float
    position: tuple[float, float]


@dataclass
class OpenAlerts:
    ttl_s: float
    path: Path | None = None
    max_alerts: int = MAX_OPEN_ALERTS
    alerts: dict[int, OpenAlert] = field(default_factory=dict)
    last_seen: dict[int, float] = field(default_factory=dict)
    bad_file: int = 0
    dropped: int = 0
    expired: int = 0
    save_failures: int = 0

    def __post_init__(self) -> None:
        if self.path is None or not self.path.exists():
            return
        try:
            saved = json.loads(self.path.read_text())
            alerts = {}
            for k, v in saved.items():
                pos = (float(v["position"][0]), float(v["position"][1]))
                alerts[int(k)] = OpenAlert(float(v["t"]), float(v["score"]), pos)
        except (OSError, ValueError, TypeError, AttributeError, KeyError, IndexError):
            self.bad_file += 1
            return
        self.alerts = alerts
        self._bound()

    def raised(self, track_id: int, t: float, score: float, position: tuple[float, float]) -> None:
        pos = (float(position[0]), float(position[1]))
        self.alerts[int(track_id)] = OpenAlert(float(t), float(score), pos)
        self._bound()
        self._save()

    def cleared(self, track_id: int) -> None:
        self.last_seen.pop(int(track_id), None)
        if self.alerts.pop(int(track_id), None) is not None:
            self._save()

    def expire(self, live: set[int], t: float) -> list[tuple[int, OpenAlert]]:
        """Forget the open alerts whose track has not been live for ``ttl_s`` (the wait starts
        at the first check, i.e. after a restart); returns them, to publish as cleared."""
        gone = []
        for tid in list(self.alerts):
            if tid in live or tid not in self.last_seen:
                self.last_seen[tid] = t
            elif t - self.last_seen[tid] > self.ttl_s:
                gone.append(tid)
        out = [(tid, self.alerts.pop(tid)) for tid in gone]
        for tid in gone:
            del self.last_seen[tid]
        self.expired += len(gone)
        if gone:
            self._save()
        return out

    def _bound(self) -> None:
        if len(self.alerts) <= self.max_alerts:
            return
        keep = sorted(self.alerts, key=lambda k: self.alerts[k].t)[-self.max_alerts:]
        self.dropped += len(self.alerts) - len(keep)
        self.alerts = {k: self.alerts[k] for k in sorted(keep)}

    def _save(self) -> None:
        if self.path is None:
            return
        data = {str(k): {"t": a.t, "score": a.score, "position": list(a.position)}
                for k, a in self.alerts.items()}
        try:  # an unwritable folder costs the restart, never the alert
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data))
            os.replace(tmp, self.path)
        except OSError:
            self.save_failures += 1

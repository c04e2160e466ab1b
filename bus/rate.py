"""Per-key message rates held to a ceiling: a token bucket for each sender key."""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_KEYS = 1024  # beyond this many keys, new keys are refused (an attacker inventing keys)


@dataclass
class RateGate:
    """At most ``rate_hz`` messages a second per key, in bursts of up to ``burst``."""

    rate_hz: float
    burst: float
    _tokens: dict[str, float] = field(default_factory=dict)
    _last: dict[str, float] = field(default_factory=dict)

    def admit(self, key: str, now: float) -> bool:
        if key not in self._tokens:
            if len(self._tokens) >= MAX_KEYS:
                return False
            self._tokens[key], self._last[key] = self.burst, now
        tokens = min(self.burst, self._tokens[key] + (now - self._last[key]) * self.rate_hz)
        self._last[key] = now
        if tokens < 1.0:
            self._tokens[key] = tokens
            return False
        self._tokens[key] = tokens - 1.0
        return True

"""Which intercept targets become robot goals, and when: the bridge's pure core."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from darkpath.bus.bounds import SiteBounds, TimeWindow
from darkpath.schemas.models import InterceptTarget

MAX_LOOKAHEAD_S = 60.0  # an intercept predicted further ahead than this is not a goal
MAX_RATE = 10.0  # the site's clock runs at most this much faster than real time (file playback)


@dataclass(frozen=True)
class Goal:
    t: float
    x: float
    y: float
    yaw: float
    track_id: int


def target_problem(target: InterceptTarget, bounds: SiteBounds) -> str | None:
    """Why ``target`` must not become a goal (None: it may). Fields are finite by the schema."""
    if not bounds.contains(target.x, target.y):
        return "outside_map"
    if not 0.0 <= target.t_target - target.t <= MAX_LOOKAHEAD_S:
        return "bad_time"
    return None


@dataclass
class StreamClock:
    """The site's clock as the bridge learns it from the scorer's targets.

    Site times are capture times: the wall clock for live cameras, the recording's own time for
    file playback (at any speed), so the bridge cannot judge them by its wall clock. It keeps
    the newest accepted time instead and carries it forward on its own monotonic clock, at most
    MAX_RATE times real time (fast playback): a target older than ``window.max_age_s`` behind the
    newest is stale, one ahead of where the site clock can be by more than
    ``window.max_ahead_s`` is from the future. When nothing but rejected targets has come for
    ``window.max_age_s`` (the site's clock was restarted or reset), the next one re-anchors it.
    """

    window: TimeWindow
    newest: float = math.nan
    at: float = math.nan
    rejecting_since: float = math.nan
    resets: int = 0

    def judge(self, t: float, now: float) -> str | None:
        """None (accepted, the clock moves on) or why ``t``, arriving at monotonic ``now``, is not."""
        problem = None
        if math.isfinite(self.newest):
            if t > self.newest + MAX_RATE * max(now - self.at, 0.0) + self.window.max_ahead_s:
                problem = "future"
            elif t < self.newest - self.window.max_age_s:
                problem = "stale"
        reset = False
        if problem is not None:
            if not math.isfinite(self.rejecting_since):
                self.rejecting_since = now
            if now - self.rejecting_since < self.window.max_age_s:
                return problem
            self.resets += 1
            reset = True
        if reset or not t <= self.newest:
            self.newest, self.at = t, now
        self.rejecting_since = math.nan
        return None


def goal_is_sane(goal: Goal, bounds: SiteBounds) -> bool:
    """The last check before a goal is encoded for the robot."""
    finite = all(math.isfinite(v) for v in (goal.x, goal.y, goal.yaw))
    return finite and bounds.contains(goal.x, goal.y)


@dataclass
class GoalLimiter:
    """At most one goal per ``1 / rate_hz`` seconds; between sends, the latest target wins.

    Only confirmed targets pass. ``offer`` returns a goal to send now, or None (the target is
    then held and ``due`` returns it once the interval has passed).
    """

    rate_hz: float
    last_sent: float = float("-inf")
    pending: Goal | None = None
    accepted: int = 0
    rejected_unconfirmed: int = 0
    superseded: int = 0
    _sent: int = field(default=0, repr=False)

    @property
    def sent(self) -> int:
        return self._sent

    def offer(self, goal: Goal, confirmed: bool, now: float) -> Goal | None:
        if not confirmed:
            self.rejected_unconfirmed += 1
            return None
        self.accepted += 1
        if self.pending is not None:
            self.superseded += 1
        self.pending = goal
        return self.due(now)

    def due(self, now: float) -> Goal | None:
        if self.pending is None or now - self.last_sent < 1.0 / self.rate_hz:
            return None
        goal, self.pending = self.pending, None
        self.last_sent = now
        self._sent += 1
        return goal

"""Which intercept targets become robot goals, and when: the bridge's pure core."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from darkpath.bus.bounds import SiteBounds, TimeWindow
from darkpath.schemas.models import InterceptTarget

MAX_LOOKAHEAD_S = 60.0  # an intercept predicted further ahead than this is not a goal


@dataclass(frozen=True)
class Goal:
    t: float
    x: float
    y: float
    yaw: float
    track_id: int


def target_problem(target: InterceptTarget, bounds: SiteBounds, window: TimeWindow,
                   now: float) -> str | None:
    """Why ``target`` must not become a goal (None: it may), judged at wall-clock ``now``.
    Fields are finite by the schema."""
    if not bounds.contains(target.x, target.y):
        return "outside_map"
    if not 0.0 <= target.t_target - target.t <= MAX_LOOKAHEAD_S:
        return "bad_time"
    return window.problem(target.t, now)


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

"""What a track's status and freshness mean, for every stage that reads tracks.

A track is tentative until it has been seen ``confirm_hits`` frames (fusion.deletion), then
confirmed. A confirmed track whose last associated measurement is more than ``TRACK_FRESH_S``
older than the track set is coasting on prediction alone: the tracker does not report it
(``TrackTable.reported``), the scorer does not score it, the recorder does not write it.
"""

from __future__ import annotations

# the per-track columns a track set carries (fusion's TrackTable has them under the same names)
TRACK_COLUMNS = ("ids", "status", "mean", "cov", "spread", "velocity", "age", "hits", "last_update",
                 "friendly")

TRACK_TENTATIVE = 0
TRACK_CONFIRMED = 1
TRACK_FRESH_S = 0.25

"""The tracker's table as the wire message: the same columns (schemas.tracks.TRACK_COLUMNS)."""

from __future__ import annotations

import numpy as np

from darkpath.fusion.tracker import TrackTable
from darkpath.schemas.models import TrackSet
from darkpath.schemas.tracks import TRACK_COLUMNS


def track_set(site: str, seq: int, table: TrackTable, epoch: int = 0) -> TrackSet:
    """``table`` as the TrackSet of cycle ``seq`` of the fusion session ``epoch``."""
    t = float(table.time) if np.isfinite(table.time) else 0.0
    return TrackSet(site=site, epoch=epoch, seq=seq, t=t, past=table.past,
                    **{k: getattr(table, k) for k in TRACK_COLUMNS})

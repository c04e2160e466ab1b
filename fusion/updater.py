"""The updater: eq. 20 for the measurements the associator gave each filter, then resampling.

The measurements of a group of batches are collected in time order (``add``) and weight their
filters in one pass (``apply``: a filter given several takes them one after the other), which
also resamples each updated filter once. A blob whose feet its camera could not see
(``foot_hidden``, edge/occluders.py) is presence, not a position: gated to a filter, it is
explained by it (not left for initiation), counts as a detection for the τ rule and for
coasting, and weights the filter only with ``HiddenParams.sigma_m`` (0: not at all), so it
cannot drag a filter that another camera sees away from that camera's measurement.
A measurement that carries its own ground covariance (Batch.cov, edge/ground_noise.py) weights
its filter with it in eq. 20 instead of σ_m² I; a hidden-feet one too (its covariance is long
along the ray, so it pulls only across it) unless ``HiddenParams.weigh_with_cov`` is off.
"""

from __future__ import annotations

import numpy as np

from darkpath.fusion.feeder import Batch
from darkpath.fusion.params import HiddenParams
from darkpath.fusion.store import TrackStore
from darkpath.schemas.tracks import TRACK_CONFIRMED


class Updater:
    def __init__(self, sigma: float, ess_fraction: float, hidden: HiddenParams,
                 log_lik_floor: float) -> None:
        self.sigma = float(sigma)
        self.ess_fraction = float(ess_fraction)
        self.hidden = hidden
        self.floor = float(log_lik_floor)  # a hidden-feet hit's evidence for the τ rule
        self._filters: list[np.ndarray] = []
        self._z: list[np.ndarray] = []
        self._lag: list[np.ndarray] = []
        self._cov: list[np.ndarray | None] = []

    def add(self, store: TrackStore, b: Batch, assign: np.ndarray, slots: np.ndarray,
            lag: np.ndarray, frame_lml: np.ndarray) -> int:
        """Take batch ``b``'s associated measurements (``assign`` (M,) index into ``slots``,
        -1: none) for the next ``apply``; returns how many were hidden-feet hits."""
        hit = assign >= 0
        n_hidden = 0
        if b.hidden is not None and np.any(hit & b.hidden):
            hid = hit & b.hidden
            n_hidden = self._hidden(store, b, hid, slots[assign[hid]], lag[assign[hid]], frame_lml)
            hit &= ~b.hidden
        if np.any(hit):
            a = assign[hit]
            fs = slots[a]
            self._filters.append(fs)
            self._z.append(b.xy[hit])
            self._lag.append(lag[a])
            self._cov.append(None if b.cov is None else b.cov[hit])
            store.rows.last_update[fs] = np.maximum(store.rows.last_update[fs], b.t)
            store.friendly.update(fs, b.marker[hit])
        return n_hidden

    def _hidden(self, store: TrackStore, b: Batch, hid: np.ndarray, fs: np.ndarray,
                lag: np.ndarray, frame_lml: np.ndarray) -> int:
        store.rows.last_update[fs] = np.maximum(store.rows.last_update[fs], b.t)
        store.friendly.update(fs, b.marker[hid])
        if b.cov is not None and self.hidden.weigh_with_cov:
            lml = store.bank.update(fs, b.xy[hid], b.cov[hid], lag, resample=True,
                                    ess_fraction=self.ess_fraction)
            np.maximum.at(frame_lml, fs, np.maximum(lml, self.floor))
        elif self.hidden.sigma_m > 0:
            lml = store.bank.update(fs, b.xy[hid], self.hidden.sigma_m, lag, resample=True,
                                    ess_fraction=self.ess_fraction)
            np.maximum.at(frame_lml, fs, np.maximum(lml, self.floor))
        else:
            np.maximum.at(frame_lml, fs, self.floor)
        return int(fs.shape[0])

    def hold(self, store: TrackStore, fs: np.ndarray, t: float, hold_s: float, min_age_s: float,
             frame_lml: np.ndarray) -> np.ndarray:
        """Filters ``fs`` possibly hidden by another person at capture time ``t``
        (occlusion.py): the confirmed ones measured within ``hold_s`` before take presence for
        the τ rule, as a hidden-feet hit without weight; they are not updated (they coast, so
        they are not reported). Returns (len(fs),) bool: held."""
        r = store.rows
        held = ((r.status[fs] == TRACK_CONFIRMED) & (t - r.last_update[fs] <= hold_s)
                & (r.last_update[fs] - r.created[fs] >= min_age_s))
        np.maximum.at(frame_lml, fs[held], self.floor)
        return held

    def apply(self, store: TrackStore, frame_lml: np.ndarray) -> int:
        """Weight (eq. 20) and resample the filters by what ``add`` collected; each filter's
        best log marginal likelihood of the frame goes to ``frame_lml``. Returns how many
        measurements were used."""
        if not self._filters:
            return 0
        fs = np.concatenate(self._filters)
        noise: float | np.ndarray = self.sigma
        if any(c is not None for c in self._cov):
            iso = self.sigma**2 * np.eye(2)
            noise = np.concatenate([np.broadcast_to(iso, (f.shape[0], 2, 2)) if c is None else c
                                    for f, c in zip(self._filters, self._cov, strict=True)])
        lml = store.bank.update(fs, np.concatenate(self._z), noise, np.concatenate(self._lag),
                                True, self.ess_fraction)
        np.maximum.at(frame_lml, fs, lml)
        self._filters, self._z, self._lag, self._cov = [], [], [], []
        return int(fs.shape[0])

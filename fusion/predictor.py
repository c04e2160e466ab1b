"""The predictor: eq. 19 for the filters a batch has moved past.

A filter is moved to the batch's capture time only when it lags it by more than
``time_slot_s``; nearer batches are compared with it through velocity × lag (association and
eq. 20 both shift its particles by it, backwards or forwards), so cameras a few milliseconds
apart share one prediction: at 32 cameras × 15 fps the filters are predicted about once per
camera frame period instead of once per batch.
"""

from __future__ import annotations

import numpy as np

from darkpath.fusion.bank import ParticleBank


class Predictor:
    def __init__(self, process_noise: float, time_slot_s: float) -> None:
        self.process_noise = float(process_noise)
        self.time_slot_s = float(time_slot_s)

    def __call__(self, bank: ParticleBank, t: float) -> np.ndarray:
        """Predict the filters more than ``time_slot_s`` behind ``t`` to ``t``; returns the
        active slots."""
        slots = bank.slots()
        if slots.shape[0]:
            dt = t - bank.time[slots]
            behind = dt > self.time_slot_s
            if behind.all():
                bank.predict(slots, dt, self.process_noise)
            elif behind.any():
                bank.predict(slots[behind], dt[behind], self.process_noise)
        return slots

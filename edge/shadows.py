"""Shadow (and optional highlight) removal, eq. 2 of the paper: β ≤ I / I_b ≤ γ.

A foreground pixel whose intensity is a fixed fraction of the background's mean I_b is a
shadow (γ ≤ 1) or a highlight (γ > 1 widens the band above 1), not an object. Defaults
β = 0.8, γ = 1.0 as in the paper. Colour frames: every channel's ratio must lie in the band
*and* the channels must agree (a shadow darkens all channels by about the same factor), i.e.
max_c(I_c/I_b,c) − min_c(I_c/I_b,c) ≤ ``chroma_tol``; a coloured object that happens to be
darker than the floor in every channel is then still reported.
"""

from __future__ import annotations

import cv2
import numpy as np

from darkpath.edge.background import in_range_all
from darkpath.schemas.config import ShadowConfig


class ShadowError(ValueError):
    """Shadow removal used before its bounds were set."""


class ShadowFilter:
    """Per-pixel shadow bounds from I_b, refreshed when the background changes."""

    def __init__(self, params: ShadowConfig | None = None) -> None:
        self.params = params or ShadowConfig()
        self.lower: np.ndarray | None = None
        self.upper: np.ndarray | None = None
        self._mean: np.ndarray | None = None

    def refresh(self, mean: np.ndarray) -> None:
        """Integer bounds ceil(β I_b) ≤ I ≤ floor(γ I_b) from the float background mean."""
        p = self.params
        self._mean = mean
        self.lower = cv2.convertScaleAbs(mean, alpha=p.beta, beta=0.4999)
        self.upper = cv2.convertScaleAbs(mean, alpha=p.gamma, beta=-0.4999)

    def shadow_mask(self, frame: np.ndarray, fg: np.ndarray) -> np.ndarray:
        """uint8 mask (0/255) of foreground pixels that are shadow (or highlight), eq. 2."""
        if self.lower is None or self.upper is None or self._mean is None:
            raise ShadowError("refresh(mean) must be called before shadow_mask")
        cand = in_range_all(frame, self.lower, self.upper)
        cv2.bitwise_and(cand, fg, dst=cand)
        if frame.ndim == 3:
            # the channels must agree: only the (few) candidates are gathered
            idx = cv2.findNonZero(cand)
            if idx is not None:
                idx = idx.reshape(-1, 2)
                w = frame.shape[1]
                lin = idx[:, 1] * w + idx[:, 0]
                img = np.take(frame.reshape(-1, 3), lin, axis=0).astype(np.float32)
                Ib = np.maximum(np.take(self._mean.reshape(-1, 3), lin, axis=0), 1.0)
                r = img / Ib
                r0, r1, r2 = r[:, 0], r[:, 1], r[:, 2]
                spread = np.maximum(np.maximum(r0, r1), r2) - np.minimum(np.minimum(r0, r1), r2)
                bad = lin[spread > self.params.chroma_tol]
                cand.reshape(-1)[bad] = 0
        return cand

    def remove(self, frame: np.ndarray, fg: np.ndarray) -> np.ndarray:
        """Foreground without its shadow pixels (a new mask)."""
        if not self.params.enabled:
            return fg
        if frame.ndim == 2 and self.lower is not None and self.upper is not None:
            # fg − (in band ∧ fg) = fg − in band, saturated: one pass fewer
            return cv2.subtract(fg, in_range_all(frame, self.lower, self.upper))
        return cv2.subtract(fg, self.shadow_mask(frame, fg))

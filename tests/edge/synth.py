"""Synthetic frames for the edge tests: a textured floor with sensor noise, a moving dark
rectangle (a person seen from the side) and a shadow region darkened by a fixed factor."""

from __future__ import annotations

import cv2
import numpy as np

H, W = 240, 320


def floor(seed: int = 0, colour: bool = False) -> np.ndarray:
    """A smooth random texture in [70, 180] (float32), gray (H, W) or BGR (H, W, 3)."""
    rng = np.random.default_rng(seed)
    base: np.ndarray = rng.normal(0, 1, (H // 8, W // 8, 3 if colour else 1)).astype(np.float32)
    base = cv2.resize(base, (W, H), interpolation=cv2.INTER_CUBIC)
    if base.ndim == 2:
        base = base[..., None]
    base = 125 + 25 * base / (np.abs(base).max() + 1e-6)
    if colour:
        base = base * np.array([0.9, 1.0, 1.1], np.float32)
    return base if colour else base[..., 0]


def render(bg: np.ndarray, rng: np.random.Generator, *, rect: tuple[int, int, int, int] | None,
           shadow: tuple[int, int, int, int] | None = None, shadow_factor: float = 0.85,
           value: float | tuple[float, float, float] = 30.0, noise: float = 2.0) -> np.ndarray:
    """One uint8 frame: background, then shadow (darkened), then the object, then noise."""
    f = bg.copy()
    if shadow is not None:
        x0, y0, x1, y1 = shadow
        f[y0:y1, x0:x1] *= shadow_factor
    if rect is not None:
        x0, y0, x1, y1 = rect
        f[y0:y1, x0:x1] = value
    f = f + rng.normal(0, noise, f.shape).astype(np.float32)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)

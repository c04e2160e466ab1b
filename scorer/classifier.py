"""Covert score in [0, 1] from a track's metrics, and its calibration on labelled runs.

score = sigmoid(b + Σ w_i · z_i), z_i = (x_i - mean_i) / std_i over the chosen features
(default: the paper's two, mean sentry-visibility proximity and mean general visibility, both
lower for covert movers, and the median speed, the cue the paper names as future work:
people hiding move slowly and stop). Why the third: a person the guard happens never to look
at has sentry proximity 0 whether hiding or not (5-8 % of simulated overt crossings; the
paper's runs had none), and a hider who times a predictable guard can cross open floor, so
the two visibility metrics tie on such runs; speed breaks the tie. On the simulated arena,
calibrated on one seed and tested on another, the paper's two alone classify 14 of 16 runs,
the three 16 of 16 (bench/RESULTS.md, scorer). A missing feature has z = 0: it neither
raises nor lowers the score.
Calibration fits w, b by L2-regularised logistic regression (Newton steps; few parameters, so
16 runs do not overfit) and then the threshold on the score that maximises the balanced
accuracy on the training runs (the midpoint between neighbouring scores).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "DEFAULT_FEATURES",
    "PAPER_FEATURES",
    "Calibration",
    "CalibrationError",
    "calibrate",
    "feature_matrix",
]

PAPER_FEATURES = ("mean_sentry_proximity", "mean_general_visibility")
DEFAULT_FEATURES = (*PAPER_FEATURES, "mean_speed")


class CalibrationError(ValueError):
    """Calibration data or a calibration file is unusable."""


@dataclass(frozen=True)
class Calibration:
    features: tuple[str, ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    threshold: float
    n_runs: int = 0

    @staticmethod
    def default() -> Calibration:
        """An uncalibrated prior (lower visibility, slower -> more covert) for sites not yet
        calibrated: sentry proximity about 0.1 ± 0.1, general visibility about 0.5 ± 0.2,
        median speed about 0.8 ± 0.3 m/s (a walking pace)."""
        return Calibration(DEFAULT_FEATURES, (0.1, 0.5, 0.8), (0.1, 0.2, 0.3), (-1.5, -1.5, -1.0),
                           0.0, 0.5)

    def scores(self, x: np.ndarray) -> np.ndarray:
        """(N, F) features in ``self.features`` order (NaN = missing) -> (N,) scores."""
        x = np.asarray(x, dtype=float).reshape(-1, len(self.features))
        z = (x - np.asarray(self.mean)) / np.asarray(self.std)
        z = np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0)
        return _sigmoid(self.bias + z @ np.asarray(self.weights))

    def score(self, metrics: Mapping[str, float | None]) -> float:
        return float(self.scores(feature_matrix([metrics], self.features))[0])

    def verdict(self, score: float) -> str:
        return "covert" if score >= self.threshold else "overt"

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_json())
        return path

    @staticmethod
    def load(path: str | Path) -> Calibration:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise CalibrationError(f"{path}: calibration file not found") from exc
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"{path}: not valid JSON: {exc}") from exc
        return Calibration.from_dict(data, str(path))

    @staticmethod
    def from_dict(data: Mapping, where: str = "calibration") -> Calibration:
        try:
            cal = Calibration(
                features=tuple(str(f) for f in data["features"]),
                mean=tuple(float(v) for v in data["mean"]),
                std=tuple(float(v) for v in data["std"]),
                weights=tuple(float(v) for v in data["weights"]),
                bias=float(data["bias"]),
                threshold=float(data["threshold"]),
                n_runs=int(data.get("n_runs", 0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{where}: malformed calibration ({exc!r})") from exc
        n = len(cal.features)
        if n == 0 or not (len(cal.mean) == len(cal.std) == len(cal.weights) == n):
            raise CalibrationError(f"{where}: features, mean, std, weights differ in length")
        if any(not (s > 0) for s in cal.std):
            raise CalibrationError(f"{where}: every std must be > 0")
        if not 0.0 <= cal.threshold <= 1.0:
            raise CalibrationError(f"{where}: threshold must be in [0, 1], got {cal.threshold}")
        return cal


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(x, dtype=float)))


def feature_matrix(
    rows: Sequence[Mapping[str, float | None]], features: Sequence[str] = DEFAULT_FEATURES
) -> np.ndarray:
    """(N, F) float from per-track metric mappings; None / absent / NaN -> NaN (missing)."""
    out = np.full((len(rows), len(features)), np.nan)
    for i, row in enumerate(rows):
        for j, f in enumerate(features):
            v = row.get(f)
            if v is not None and math.isfinite(float(v)):
                out[i, j] = float(v)
    return out


def calibrate(
    features: np.ndarray,
    labels: np.ndarray,
    names: Sequence[str] = DEFAULT_FEATURES,
    l2: float = 1.0,
) -> Calibration:
    """Fit a :class:`Calibration` on (N, F) features (NaN = missing) and labels (N,) with
    True / 1 = covert. Needs at least one covert and one overt run."""
    x = np.asarray(features, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    y = np.asarray(labels).astype(float).reshape(-1)
    if x.shape != (len(y), len(names)):
        raise CalibrationError(
            f"features {x.shape} do not match {len(y)} labels and {len(names)} feature names"
        )
    if not set(np.unique(y)) <= {0.0, 1.0}:
        raise CalibrationError("labels must be 0/1 (or False/True), 1 = covert")
    if y.sum() == 0 or y.sum() == len(y):
        raise CalibrationError("calibration needs both covert and overt runs")
    x = np.where(np.isfinite(x), x, np.nan)
    seen = np.isfinite(x).any(axis=0)
    if not seen.all():
        bad = [n for n, ok in zip(names, seen, strict=True) if not ok]
        raise CalibrationError(f"feature(s) missing on every run: {bad}")
    mean = np.nanmean(x, axis=0)
    std = np.nanstd(x, axis=0)
    std = np.where(std > 1e-9, std, 1.0)
    z = np.nan_to_num((x - mean) / std, nan=0.0)
    a = np.hstack([np.ones((len(y), 1)), z])
    beta = np.zeros(a.shape[1])
    reg = np.full(a.shape[1], l2)
    reg[0] = 1e-6
    for _ in range(50):
        p = _sigmoid(a @ beta)
        grad = a.T @ (p - y) + reg * beta
        hess = (a * (p * (1 - p))[:, None]).T @ a + np.diag(reg)
        step = np.linalg.solve(hess, grad)
        beta -= step
        if np.abs(step).max() < 1e-10:
            break
    cal = Calibration(tuple(names), tuple(mean), tuple(std), tuple(beta[1:]), float(beta[0]), 0.5, len(y))
    s = cal.scores(x)
    order = np.unique(s)
    candidates = np.concatenate([[0.5], (order[:-1] + order[1:]) / 2]) if len(order) > 1 else [0.5]
    best_t, best_acc = 0.5, -1.0
    for thr in candidates:
        pred = s >= thr
        acc = 0.5 * (pred[y == 1].mean() + (~pred[y == 0]).mean())
        if acc > best_acc + 1e-12 or (abs(acc - best_acc) <= 1e-12 and abs(thr - 0.5) < abs(best_t - 0.5)):
            best_t, best_acc = float(thr), acc
    return Calibration(cal.features, cal.mean, cal.std, cal.weights, cal.bias, best_t, len(y))

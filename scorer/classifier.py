"""Covert score in [0, 1] from a track's metrics, and its calibration on labelled runs.

score = sigmoid(b + Σ w_i · z_i), z_i = (x_i - mean_i) / std_i over the chosen features; the
contribution of feature i is w_i · z_i (positive: it pushed towards covert), shown with every
score and alert. Default features (scorer.metrics defines each): time in dark cells next to
cover, standing while the guard looks towards him more than while moving, moving while the
guard cannot see him more than while he can, the share of stops that begin at dark cover,
the visibility quantile of where the track spends its time, and (at a quarter weight) speed
while moving. They were chosen by leave-one-family-out over four behaviour families (three
simulated, one of real walkers: bench/lofo.py), for the best worst family, with the
cross-family protocol between the two simulator families (bench/cross_family.py) kept at
0.90, never by a within-family figure: the paper's two metrics and speed separate one family
and fail, or flip, on another (a hider who dashes between covers is faster than a stroller).
A missing feature has z = 0: it neither raises nor lowers the score.
Calibration, model "unit" (DEFAULT_MODEL): w_i = a · COVERT_DIRECTION_i · CUE_WEIGHT_i, one
scale a >= 0 and b fitted by L2-regularised logistic regression of the labels on
Σ_i COVERT_DIRECTION_i · CUE_WEIGHT_i · z_i (cues of fixed weight carry across behaviour
better than fitted weights, which follow the family they were fitted on); model "logistic":
one weight per cue (Newton steps, L2 DEFAULT_L2), each kept to its cue's COVERT_DIRECTION.
Then the threshold on the score that maximises the balanced accuracy on the training runs
(the midpoint between neighbouring scores).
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
    "DEFAULT_MODEL",
    "MODELS",
    "PAPER_FEATURES",
    "Calibration",
    "CalibrationError",
    "calibrate",
    "feature_matrix",
    "seen_features",
]

PAPER_FEATURES = ("mean_sentry_proximity", "mean_general_visibility")

# The direction in which each cue points to hiding (+1: higher is more covert, -1: lower);
# calibration never weights a cue against its direction (a flip fitted on a few runs is
# noise: it does not carry to other behaviour or sites). Cues not listed are unconstrained.
COVERT_DIRECTION = {
    "mean_sentry_proximity": -1, "time_in_view_fraction": -1, "mean_general_visibility": -1,
    "mean_visibility_quantile": -1, "gaze_contingency": 1, "hidden_stop_fraction": 1,
    "cover_stop_fraction": 1, "relative_exposure": -1, "dark_path_conformity": 1,
    "mean_speed": -1, "moving_speed": -1, "slow_fraction": 1, "stopped_fraction": 1,
    "stops_per_min": 1, "open_stop_fraction": -1, "cover_fraction": 1, "watched_stop_contrast": 1,
    "sight_contingency": 1, "cover_stop_share": 1,
}
# The unit model's weight of a cue relative to the others (1 when not listed): speed while
# moving separates hiders who creep from ordinary walkers and is noise against hiders who
# dash, so it counts for less than the hiding cues (chosen by the leave-one-family-out
# protocol, bench/lofo.py, with plan <-> dash kept >= 0.90: bench/RESULTS.md).
CUE_WEIGHT = {"moving_speed": 0.25}
# chosen by the cross-family protocol (darkpath experiment --cross-family; bench/RESULTS.md)
DEFAULT_FEATURES = ("cover_fraction", "watched_stop_contrast", "sight_contingency",
                    "cover_stop_share", "mean_visibility_quantile", "moving_speed")
DEFAULT_L2 = 4.0
MODELS = ("unit", "logistic")
DEFAULT_MODEL = "unit"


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
        """The prior for a site with no labelled runs: DEFAULT_FEATURES with the unit model
        fitted on 480 simulated runs of three behaviour families (plan and dash, arena seeds
        0-4 and 10-14, 16 each; sim.social, arena and office, seeds 0-1: bench/prior.py), so
        that it is not fitted to one way of hiding; checked on the other seeds and on real
        walkers (bench/RESULTS.md)."""
        return Calibration(DEFAULT_FEATURES, (0.3779, 0.218, 0.1541, 0.4488, 0.5465, 0.7714),
                           (0.2349, 0.3524, 0.3196, 0.4367, 0.1445, 0.2672),
                           (0.6209, 0.6209, 0.6209, 0.6209, -0.6209, -0.1552),
                           0.09381, 0.59, 480)

    def contributions(self, x: np.ndarray) -> np.ndarray:
        """(N, F) features -> (N, F) w_i · z_i: how much each feature pushed the score's logit
        (positive: towards covert; 0 where missing)."""
        x = np.asarray(x, dtype=float).reshape(-1, len(self.features))
        z = (x - np.asarray(self.mean)) / np.asarray(self.std)
        return np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0) * np.asarray(self.weights)

    def logits(self, x: np.ndarray) -> np.ndarray:
        """(N, F) features -> (N,) b + Σ w_i z_i (ranks like the score, never saturates)."""
        return self.bias + self.contributions(x).sum(axis=1)

    def scores(self, x: np.ndarray) -> np.ndarray:
        """(N, F) features in ``self.features`` order (NaN = missing) -> (N,) scores."""
        return _sigmoid(self.logits(x))

    def explain(self, metrics: Mapping[str, float | None]) -> dict[str, float]:
        """Per feature, its contribution w_i · z_i to the logit (module docstring)."""
        c = self.contributions(feature_matrix([metrics], self.features))[0]
        return {f: float(v) for f, v in zip(self.features, c, strict=True)}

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


def seen_features(x: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    """(N, F) features and their names without the features missing on every run (a cue no
    run shows, e.g. stops on a site where nobody stops, cannot be calibrated)."""
    x = np.asarray(x, dtype=float).reshape(len(x), len(names))
    keep = np.isfinite(x).any(axis=0)
    return x[:, keep], tuple(n for n, k in zip(names, keep, strict=True) if k)


def _logistic(z: np.ndarray, y: np.ndarray, l2: float) -> np.ndarray:
    """[b, w...] of L2-regularised logistic regression by Newton steps (b unpenalised)."""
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
    return beta


def calibrate(
    features: np.ndarray,
    labels: np.ndarray,
    names: Sequence[str] = DEFAULT_FEATURES,
    l2: float = DEFAULT_L2,
    directed: bool = True,
    model: str = DEFAULT_MODEL,
    cue_weight: Mapping[str, float] | None = None,
) -> Calibration:
    """Fit a :class:`Calibration` on (N, F) features (NaN = missing) and labels (N,) with
    True / 1 = covert. Needs at least one covert and one overt run. ``model`` "unit": every
    weight is a · COVERT_DIRECTION_i · cue_weight_i (None: CUE_WEIGHT; {}: all 1), one scale
    a >= 0 and the bias fitted (module docstring); "logistic": one weight per cue,
    ``directed`` keeping each to its cue's COVERT_DIRECTION (a cue that would be fitted
    against it gets weight 0)."""
    if model not in MODELS:
        raise CalibrationError(f"model must be one of {MODELS}, got {model!r}")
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
    sign = np.array([COVERT_DIRECTION.get(n, 0) for n in names]) if directed else np.zeros(len(names))
    if model == "unit":
        if not sign.all():
            bad = [n for n, d in zip(names, sign, strict=True) if d == 0]
            raise CalibrationError(f"the unit model needs a covert direction for {bad}")
        rel = CUE_WEIGHT if cue_weight is None else cue_weight
        sign = sign * np.array([rel.get(n, 1.0) for n in names])
        a, b = _logistic((z @ sign)[:, None], y, l2)[[1, 0]]
        return _with_threshold(Calibration(tuple(names), tuple(mean), tuple(std),
                                           tuple(max(a, 1e-6) * sign), float(b), 0.5, len(y)), x, y)
    active = np.ones(len(names), dtype=bool)
    while True:  # drop a cue fitted against its direction, refit the rest
        beta = _logistic(z[:, active], y, l2)
        w = np.zeros(len(names))
        w[active] = beta[1:]
        wrong = active & (sign * w < 0)
        if not wrong.any():
            break
        active[np.argmax(np.where(wrong, -sign * w, -np.inf))] = False
    beta = np.concatenate([[beta[0]], w])
    return _with_threshold(Calibration(tuple(names), tuple(mean), tuple(std), tuple(beta[1:]),
                                       float(beta[0]), 0.5, len(y)), x, y)


def _with_threshold(cal: Calibration, x: np.ndarray, y: np.ndarray) -> Calibration:
    """cal with the threshold that maximises the balanced accuracy on (x, y)."""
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

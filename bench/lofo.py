"""Leave-one-family-out choice of the covert score's cues over the behaviour families: plan
and dash (sim.experiment.FAMILIES, arena runs of `bench/cross_family.py`), social (sim.social,
the runs `bench/held_out.py` writes), with --real, real walkers (ETH / UCY pedestrians as
overt against simulated hiders: the scenes `bench/real_walkers.py` writes) and, with
--family4, sim.patrol_world (the scenes `bench/held_out_family4.py` writes), the last three
scored through `darkpath score` (--cache keeps their metrics for the next run).

For each family F left out: every subset (1 to --max-k, 4) of a shortlist of cues with the unit model
(scorer.classifier), its standardisation fitted on the other two families' runs pooled, is
scored by the worse of the two training families' mean AUC over their groups (a group: one
seed of plan or dash, one map × scenario × seed of social); the best subset is then scored on
F (mean ± std, min over F's groups), beside the current default cues fitted the same way and
the current default prior itself. Last, each of those cue sets (the default's and every
fold's choice) with every family left out in turn. A cue's weight in the unit model is
scorer.classifier.CUE_WEIGHT's (--equal-weights: all 1).

    python bench/lofo.py --runs /tmp/xf --seeds 0,1,2,3,4 --social /tmp/held0,/tmp/held1 \
        --real /tmp/real0 --family4 /tmp/f4s1 --cache /tmp/lofo.npz
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from darkpath.commands.experiment import family_sets
from darkpath.scorer.classifier import (
    COVERT_DIRECTION,
    DEFAULT_FEATURES,
    DEFAULT_L2,
    Calibration,
    calibrate,
    feature_matrix,
    seen_features,
)
from darkpath.scorer.experiment import roc_auc

SHORTLIST = ("cover_stop_fraction", "open_stop_fraction", "cover_fraction",
             "watched_stop_contrast", "gaze_contingency", "mean_visibility_quantile",
             "relative_exposure", "stops_per_min", "hidden_stop_fraction",
             "time_in_view_fraction", "mean_sentry_proximity", "mean_general_visibility",
             "dark_path_conformity", "slow_fraction", "stopped_fraction", "sight_contingency",
             "cover_stop_share", "moving_speed", "mean_stop_s")

COLUMNS = tuple(dict.fromkeys(SHORTLIST + DEFAULT_FEATURES))
Group = tuple[np.ndarray, np.ndarray]  # (N, len(COLUMNS)) metrics, (N,) covert


def group(metrics: list[dict], covert: np.ndarray) -> Group:
    return feature_matrix(metrics, COLUMNS), covert


def cols(feats: tuple[str, ...]) -> list[int]:
    return [COLUMNS.index(f) for f in feats]


def scored_groups(dirs: list[Path]) -> dict[str, Group]:
    """{scene@dir: (metrics, covert labels)} of `darkpath score` on each held_out.py or
    real_walkers.py scene folder (the user's path; the score's JSON carries every metric)."""
    out = {}
    for root in dirs:
        for d in sorted(p for p in root.iterdir() if (p / "tracks.csv").is_file()):
            res = subprocess.run([sys.executable, "-m", "darkpath", "score", "--map",
                                  str(d / "map.yaml"), "--tracks", str(d / "tracks.csv")],
                                 capture_output=True, text=True, env=os.environ.copy(), check=True)
            labels = {int(k): v["label"] if isinstance(v, dict) else v
                      for k, v in json.loads((d / "labels.json").read_text()).items()}
            rows = [r for r in json.loads(res.stdout)["tracks"] if r["track_id"] in labels
                    and r["covert_score"] is not None]
            out[f"{d.name}@{root.name}"] = group([r["metrics"] for r in rows], np.array(
                [labels[r["track_id"]] == "covert" for r in rows]))
    return out


def group_aucs(cal: Calibration, groups: dict[str, Group]) -> np.ndarray:
    c = cols(cal.features)
    return np.array([roc_auc(cal.logits(x[:, c]), y) for x, y in groups.values()])


def fit(feats: tuple[str, ...], fams: dict[str, dict[str, Group]], model: str,
        cue_weight: dict[str, float] | None = None) -> Calibration:
    x = np.vstack([x for g in fams.values() for x, _ in g.values()])
    y = np.concatenate([y for g in fams.values() for _, y in g.values()])
    xs, names = seen_features(x[:, cols(feats)], feats)
    return calibrate(xs, y, names, DEFAULT_L2, model=model, cue_weight=cue_weight)


def cached_groups(cache: Path | None, key: str, dirs: str) -> dict[str, Group]:
    """scored_groups of the comma-separated folders, kept in `cache` (an .npz) by family and
    folder list, so that a second run does not score them again."""
    stored = dict(np.load(cache, allow_pickle=False)) if cache and cache.is_file() else {}
    tag = f"{key}:{dirs}"
    if f"{tag}|names" in stored:
        return {str(n): (stored[f"{tag}|x{i}"], stored[f"{tag}|y{i}"])
                for i, n in enumerate(stored[f"{tag}|names"])}
    out = scored_groups([Path(p) for p in dirs.split(",")])
    if cache:
        stored[f"{tag}|names"] = np.array(list(out))
        for i, (x, y) in enumerate(out.values()):
            stored[f"{tag}|x{i}"], stored[f"{tag}|y{i}"] = x, y
        np.savez(cache, **stored)
    return out


def fmt(a: np.ndarray) -> str:
    return f"{a.mean():.3f} ± {a.std():.3f} (min {a.min():.3f})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", required=True, help="plan/dash run folders (bench/cross_family.py)")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--social", required=True, help="comma-separated bench/held_out.py --out folders")
    ap.add_argument("--real", default="", help="comma-separated bench/real_walkers.py --out folders")
    ap.add_argument("--family4", default="", help="comma-separated bench/held_out_family4.py --out folders")
    ap.add_argument("--cache", type=Path, help="an .npz keeping the scored families' metrics")
    ap.add_argument("--model", default="unit", choices=("unit", "logistic"))
    ap.add_argument("--equal-weights", action="store_true", help="every cue weight 1")
    ap.add_argument("--shortlist", default=",".join(SHORTLIST), help="cues searched")
    ap.add_argument("--max-k", type=int, help="largest subset tried (4; 0 with --sets)")
    ap.add_argument("--sets", default="", help="these cue sets too, e.g. 'a,b;a,c'")
    a = ap.parse_args()
    if a.max_k is None:
        a.max_k = 0 if a.sets else 4
    weight: dict[str, float] | None = {} if a.equal_weights else None
    seeds = tuple(int(s) for s in a.seeds.split(","))
    sets = family_sets(a.runs, ("plan", "dash"), seeds, a.n, "arena")
    fams: dict[str, dict[str, Group]] = {
        f: {str(s): group([r.metrics for r in sets[(f, s)]],
                          np.array([r.label == "covert" for r in sets[(f, s)]])) for s in seeds}
        for f in ("plan", "dash")}
    fams["social"] = cached_groups(a.cache, "social", a.social)
    for name, dirs in (("real", a.real), ("family4", a.family4)):
        if dirs:
            fams[name] = cached_groups(a.cache, name, dirs)
    shortlist = tuple(c for c in a.shortlist.split(",") if c in COVERT_DIRECTION)
    prior = Calibration.default()
    for c in shortlist:
        per = [group_aucs(fit((c,), {f: g}, "unit"), g).mean() for f, g in fams.items()]
        print(f"single cue {c:<24} (covert direction) mean AUC {' / '.join(fams)} "
              f"{' / '.join(f'{v:.2f}' for v in per)}")
    chosen: list[tuple[str, ...]] = [DEFAULT_FEATURES]
    if a.sets:
        chosen.extend(tuple(x.split(",")) for x in a.sets.split(";"))
    best = []
    for k in range(1, a.max_k + 1):
        for sub in itertools.combinations(shortlist, k):
            cal = fit(sub, fams, a.model, weight)
            best.append((min(group_aucs(cal, g).mean() for g in fams.values()), sub))
    best.sort(key=lambda r: -r[0])
    for worst, sub in best[:3] if best else ():
        print(f"existence (fitted and judged on every family, not a test): worst-family mean AUC "
              f"{worst:.3f}  {sub}")
    for out in fams if a.max_k else ():
        train = {f: g for f, g in fams.items() if f != out}
        trials = []
        for k in range(1, a.max_k + 1):
            for sub in itertools.combinations(shortlist, k):
                cal = fit(sub, train, a.model, weight)
                trials.append((min(group_aucs(cal, g).mean() for g in train.values()), sub, cal))
        trials.sort(key=lambda r: -r[0])
        for worst, sub, _ in trials[:3]:
            print(f"left out {out}: training worst-family mean AUC {worst:.3f}  {sub}")
        _, sub, cal = trials[0]
        chosen.append(sub)
        default = fit(DEFAULT_FEATURES, train, a.model, weight)
        print(f"left out {out}: chosen {sub} -> {fmt(group_aucs(cal, fams[out]))}")
        print(f"left out {out}: default cues fitted on the others -> "
              f"{fmt(group_aucs(default, fams[out]))}")
        print(f"left out {out}: default prior -> {fmt(group_aucs(prior, fams[out]))}", flush=True)
    for sub in dict.fromkeys(chosen):
        row = []
        for out in fams:
            cal = fit(sub, {f: g for f, g in fams.items() if f != out}, a.model, weight)
            row.append(f"{out} {fmt(group_aucs(cal, fams[out]))}")
        print(f"one cue set, each family left out: {' | '.join(row)}  {sub}")


if __name__ == "__main__":
    main()

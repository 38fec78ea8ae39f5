"""How much of an episode's return its start decides, and how much of that the start baseline takes out.

    python tools/start_effect.py [--json results/adaptation/start_effect.json]

On the held-out worn starts of ``make adapt`` (200 per profile; every gain vector run there, from its cache):
the variance of one gain vector's returns about its mean, the variance across starts of the mean over the gain
vectors (the start's share), how much of that share a ridge regression and extra-trees on the release state
explain under 10-fold cross-validation, and the variance left after ``results/adaptation/start_baseline.json``
(fitted on the healthy robot, elsewhere) takes each start's predicted share out, with the rescaling of that share
that would leave the least; and the variance left by baselines fitted on the first 150, 300 or 600 of its starts
with ridge 1 or 10 (the choice of its defaults).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
from pathlib import Path

import numpy as np

from hopper_core.learning.baseline import StartBaseline, release_features
from hopper_experiments.adapt import (
    PROFILES,
    AdaptConfig,
    baseline_episodes,
    choose_retunes,
    held_out_runs,
    held_out_starts,
    release_state,
)

ROOT = Path(__file__).resolve().parents[1]


def cross_validated_r2(model, features: np.ndarray, target: np.ndarray) -> float:
    from sklearn.model_selection import cross_val_predict

    predicted = cross_val_predict(model, features, target, cv=10)
    return float(1.0 - np.var(target - predicted) / np.var(target))


def variance_left(returns: np.ndarray, states: np.ndarray, baseline: StartBaseline) -> float:
    """Of one gain vector's returns about its mean, once the baseline's share of each start is taken out."""
    share = baseline.predict(states)
    return float((returns - returns.mean(axis=1, keepdims=True) - (share - share.mean())).var())


def profile_figures(returns: np.ndarray, states: np.ndarray, baseline: StartBaseline) -> dict[str, float]:
    """``returns`` (gain vectors, starts), ``states`` the starts as the worn robot reports them."""
    from sklearn.ensemble import ExtraTreesRegressor
    from sklearn.linear_model import RidgeCV

    within = returns - returns.mean(axis=1, keepdims=True)
    start = returns.mean(axis=0)
    share = baseline.predict(states) - baseline.intercept
    centred = share - share.mean()
    scale = float(np.sum(within * centred) / (len(within) * np.sum(centred**2)))
    features = release_features(states)
    return {"gain_vectors": len(returns), "starts": returns.shape[1],
            "variance_one_gain_vector": float(within.var()), "variance_of_the_start": float(start.var()),
            "start_r2_ridge_cv": cross_validated_r2(RidgeCV(alphas=np.logspace(-3, 3, 13)), features, start),
            "start_r2_extra_trees_cv": cross_validated_r2(
                ExtraTreesRegressor(300, min_samples_leaf=5, random_state=0), features, start),
            "variance_after_baseline": variance_left(returns, states, baseline),
            "best_rescaling": scale, "variance_after_best_rescaling": float((within - scale * centred).var())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--adaptation", type=Path, default=ROOT / "results" / "adaptation")
    parser.add_argument("--cache", type=Path, default=ROOT / "results" / "cache")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    config = AdaptConfig()
    runs = json.loads((args.adaptation / "runs.json").read_text())
    with contextlib.redirect_stderr(io.StringIO()):
        held_out = held_out_runs(config, runs, choose_retunes(config, 0, args.cache), 0, args.cache)
    baseline = StartBaseline.load(args.adaptation / "start_baseline.json")
    fit_states, fit_returns = baseline_episodes(config, 0, args.cache)  # two rows per start
    fits = {(n, ridge): StartBaseline.fit(fit_states[:2 * n], fit_returns[:2 * n], ridge)
            for n in (150, 300, config.baseline_starts) for ridge in (1.0, 10.0)}
    figures = {}
    for name, by_gains in held_out.items():
        starts = np.array([release_state(ic, PROFILES[name]) for ic in held_out_starts(config)])
        returns = np.array(list(by_gains.values()))
        figures[name] = profile_figures(returns, starts, baseline)
        figures[name]["variance_after_fits"] = {f"{n} starts, ridge {ridge:g}": variance_left(returns, starts, b)
                                                for (n, ridge), b in fits.items()}
        print(name, json.dumps(figures[name], indent=1))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()

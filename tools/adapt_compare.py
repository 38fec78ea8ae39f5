"""Two runs of ``hopper adapt`` on the same seeds, compared paired, and each seed's gains reached, held out.

    python tools/adapt_compare.py results/adaptation results/adaptation/no_baseline [--json OUT]

Per profile: the first run's retuner minus the second's on the same starts (the fixed gains' runs are the same),
before the wear, after it and in the block that ends at the horizon, with 95% bootstrap intervals; then, per seed,
the share of the retune's gain that the gains each run reached earn on the held-out starts (from make adapt's
cache, simulated where it lacks them), with how often they fell there.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_experiments.adapt import AdaptConfig, choose_retunes, held_out_runs
from hopper_experiments.stats import bootstrap_ci

ROOT = Path(__file__).resolve().parents[1]
FELL_BELOW = 300.0  # an episode's return under this had a fall (a whole episode without one earns about 480)


def paired(first: list[dict], second: list[dict], name: str, config: AdaptConfig) -> dict[str, list[float]]:
    """First minus second retuner, per window: [mean, CI low, CI high]."""
    a, b = (np.array([r["gp_ucb"] for r in runs if r["profile"] == name]) for runs in (first, second))
    w, h, block = config.episodes_before, config.horizon, config.block
    windows = {"before": slice(0, w), "after": slice(w, w + config.episodes_after),
               f"{h - block + 1}-{h}": slice(w + h - block, w + h)}
    intervals = {label: bootstrap_ci(a[:, s] - b[:, s]) for label, s in windows.items()}
    return {label: [i.mean, i.low, i.high] for label, i in intervals.items()}


def reached_shares(runs: list[dict], config: AdaptConfig, cache: Path) -> dict[str, list[dict]]:
    """Per profile and seed: the gains reached, their share of the retune's gain and their falls, held out."""
    with contextlib.redirect_stderr(io.StringIO()):
        retunes = choose_retunes(config, 0, cache)
        held_out = held_out_runs(config, runs, retunes, 0, cache)
    out = {}
    for name, returns in held_out.items():
        unchanged = np.mean(returns[HAND_TUNED])
        gain = np.mean(returns[retunes[name][0]]) - unchanged
        out[name] = [{"seed": r["seed"], "reached": r["gp_ucb_reached"],
                      "share": float((np.mean(returns[Gains(**r["gp_ucb_reached"])]) - unchanged) / gain),
                      "falls": int(np.sum(np.array(returns[Gains(**r["gp_ucb_reached"])]) < FELL_BELOW))}
                     for r in runs if r["profile"] == name]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path, help="a folder with runs.json (hopper adapt --out)")
    parser.add_argument("second", type=Path)
    parser.add_argument("--cache", type=Path, default=ROOT / "results" / "cache")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    config = AdaptConfig()
    first, second = (json.loads((d / "runs.json").read_text()) for d in (args.first, args.second))
    if [(r["profile"], r["seed"], r["unchanged"]) for r in first] != [
            (r["profile"], r["seed"], r["unchanged"]) for r in second]:
        raise SystemExit("the two runs are not on the same profiles, seeds and starts")
    profiles = sorted({r["profile"] for r in first})
    result = {"first": str(args.first), "second": str(args.second),
              "paired": {name: paired(first, second, name, config) for name in profiles},
              "reached": {str(d): reached_shares(runs, config, args.cache)
                          for d, runs in ((args.first, first), (args.second, second))}}
    for name, windows in result["paired"].items():
        print(f"{name}: first minus second, " + "; ".join(f"{label} {m:+.1f} [{lo:.1f}, {hi:.1f}]"
                                                          for label, (m, lo, hi) in windows.items()))
    for folder, profiles_reached in result["reached"].items():
        for name, seeds in profiles_reached.items():
            print(f"{folder} {name}: share reached per seed " + ", ".join(f"{s['share']:.2f}" for s in seeds))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()

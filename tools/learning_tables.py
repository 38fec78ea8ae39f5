"""The README's tables of the learners, from results/scenarios/learning.json and results/adaptation/summary.json.

    python tools/learning_tables.py
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def learning_table() -> str:
    learning = json.loads((ROOT / "results/scenarios/learning.json").read_text())
    headroom = json.loads((ROOT / "results/scenarios/headroom.json").read_text())["scenarios"]
    rows = ["| scenario | best fixed (falls of 300) | tree FQI, 5 seeds (falls per seed) "
            "| FQI minus best fixed, paired | oracle's gap | captured (on the oracle's 60) | margins chosen "
            "| budget, episodes |",
            "|---|---:|---:|---:|---:|---:|---|---:|"]
    for name, r in learning["scenarios"].items():
        f = r["learners"]["tree_fqi"]
        margins = ", ".join(f"{c['margin']:g}" for c in f["per_seed_choice"])
        gap = headroom[name]["diff_oracle_per_bound_vs_best_fixed"]
        rows.append(f"| {name} | {f['atr_best_fixed']:.1f} ({f['falls_best_fixed']}) "
                    f"| {f['atr']:.1f} ({f['falls']:.1f}) "
                    f"| {f['diff_vs_best_fixed']:+.1f} [{f['diff_vs_best_fixed_ci_low']:.1f}, "
                    f"{f['diff_vs_best_fixed_ci_high']:.1f}] | {gap:.1f} "
                    f"| {number(f['captured_fraction'])} ({number(f['captured_fraction_on_oracle_subset'])}) "
                    f"| {margins} "
                    f"| {f['training_episodes']} |")
    return "\n".join(rows) + f"\n\nWall time {learning['wall_s'] / 60:.1f} min."


def oracle_gap_all(name: str) -> float | None:
    """The oracle's gap on all 300 held-out episodes (``tools/oracle_gap_all.py``), where it was measured."""
    path = ROOT / f"results/scenarios/oracle_gap_{name}.json"
    return json.loads(path.read_text())["diff_oracle_vs_best_fixed"] if path.is_file() else None


def imitation_table() -> str:
    learning = json.loads((ROOT / "results/scenarios/learning.json").read_text())
    headroom = json.loads((ROOT / "results/scenarios/headroom.json").read_text())["scenarios"]
    rows = ["| scenario | looks ahead | best fixed (falls of 300) | imitation (falls per seed) "
            "| imitation minus best fixed, paired | oracle's gap (its 60) | captured (on the oracle's 60) "
            "| oracle's gap on all 300 | captured, like for like | per seed | leaves, shrink chosen "
            "| budget, episodes (oracle's) | wall time, min |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|---:|---:|"]
    for name, r in learning["scenarios"].items():
        if "imitation" not in r["learners"]:
            continue
        f = r["learners"]["imitation"]
        chosen = ", ".join(f"{c.get('min_samples_leaf', 20)}/{c['shrink']:g}" for c in f["per_seed_choice"])
        per_seed = ", ".join(f"{d:+.1f}" for d in f["per_seed_diff"])
        gap, whole = headroom[name]["diff_oracle_per_bound_vs_best_fixed"], oracle_gap_all(name)
        whole_text = "n/a" if whole is None else f"{whole:.1f}"
        like_for_like = None if whole is None else f["diff_vs_best_fixed"] / whole
        rows.append(f"| {name} | {'yes' if f.get('lookahead') else 'no'} "
                    f"| {f['atr_best_fixed']:.1f} ({f['falls_best_fixed']}) "
                    f"| {f['atr']:.1f} ({f['falls']:.1f}) "
                    f"| {f['diff_vs_best_fixed']:+.1f} [{f['diff_vs_best_fixed_ci_low']:.1f}, "
                    f"{f['diff_vs_best_fixed_ci_high']:.1f}] | {gap:.1f} "
                    f"| {number(f['captured_fraction'])} ({number(f['captured_fraction_on_oracle_subset'])}) "
                    f"| {whole_text} | {number(like_for_like)} "
                    f"| {per_seed} "
                    f"| {chosen} | {f['training_episodes']} ({f['oracle_episodes']}) | {f['wall_s'] / 60:.1f} |")
    return "\n".join(rows)


def modes_table() -> str:
    """The mode schedule's rows (``hopper learn --learner modes``), like for like against the oracle on all 300."""
    learning = json.loads((ROOT / "results/scenarios/learning.json").read_text())
    rows = ["| scenario | told modes | best fixed (falls of 300) | mode schedule (falls per seed) "
            "| minus best fixed, paired | oracle's gap on all 300 | captured, like for like | per seed "
            "| kept on validation | budget, episodes (runs in simulation) | wall time, min |",
            "|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|"]
    for name, r in learning["scenarios"].items():
        if "modes" not in r["learners"]:
            continue
        f = r["learners"]["modes"]
        whole = oracle_gap_all(name)
        rows.append(f"| {name} | {1 << len(f['tests'])} | {f['atr_best_fixed']:.1f} ({f['falls_best_fixed']}) "
                    f"| {f['atr']:.1f} ({f['falls']:.1f}) "
                    f"| {f['diff_vs_best_fixed']:+.1f} [{f['diff_vs_best_fixed_ci_low']:.1f}, "
                    f"{f['diff_vs_best_fixed_ci_high']:.1f}] | {'n/a' if whole is None else format(whole, '.1f')} "
                    f"| {number(None if whole is None else f['diff_vs_best_fixed'] / whole)} "
                    f"| {', '.join(f'{d:+.1f}' for d in f['per_seed_diff'])} "
                    f"| {sum(c['kept'] for c in f['per_seed_choice'])} of {f['n_seeds']} "
                    f"| {f['training_episodes']} ({f['episode_runs']}) | {f['wall_s'] / 60:.1f} |")
    return "\n".join(rows)


LEARNER_LABELS = {"tree_fqi": "tree FQI", "imitation": "the oracle's imitation", "modes": "told modes",
                  "table_bandit": "online table bandit"}


def luck_free(name: str) -> tuple[float, float] | None:
    """What the oracle's choices keep over the nudged best fixed gains when every gain is nudged, and those gains'
    mean score (``tools/nudged_gains.py --oracle``), where it was measured."""
    path = ROOT / f"results/scenarios/nudged_gains_{name}.json"
    oracle = json.loads(path.read_text()).get("oracle") if path.is_file() else None
    return None if oracle is None else (oracle["nudged_replay_diff_vs_nudged_best_fixed"],
                                        oracle["nudged_best_fixed_atr"])


def paired(f: dict, prefix: str = "diff_vs_best_fixed") -> str:
    """A paired difference with its CI (the learners' fields, or a block's ``diff``, ``ci_low``, ``ci_high``)."""
    low, high = (f"{prefix}_ci_low", f"{prefix}_ci_high") if prefix != "diff" else ("ci_low", "ci_high")
    return f"{f[prefix]:+.1f} [{f[low]:.1f}, {f[high]:.1f}]"


def target_table() -> str:
    """Target 1 per scenario where the oracle ran on all 300: the learner of the largest paired gain with its CI above
    0, against the oracle's gap (the issue's formula, like for like) and against the gap its nudged choices keep."""
    learning = json.loads((ROOT / "results/scenarios/learning.json").read_text())
    rows = ["| scenario | best learner | minus best fixed, paired | budget, episodes | oracle's gap on all 300 "
            "| captured | luck-free gap | captured |",
            "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in learning["scenarios"].items():
        whole = oracle_gap_all(name)
        winners = {k: f for k, f in r["learners"].items() if f["diff_vs_best_fixed_ci_low"] > 0}
        if whole is None or not winners:
            continue
        learner, f = max(winners.items(), key=lambda item: item[1]["diff_vs_best_fixed"])
        free = luck_free(name)
        rows.append(f"| {name} | {LEARNER_LABELS.get(learner, learner)} "
                    f"| {paired(f)} | {f['training_episodes']} | {whole:.1f} "
                    f"| {number(f['diff_vs_best_fixed'] / whole)} "
                    f"| {'n/a' if free is None else format(free[0], '.1f')} "
                    f"| {number(None if free is None else (f['atr'] - free[1]) / free[0])} |")
    return "\n".join(rows)


def bandit_table() -> str:
    """The online table bandit's rows (``hopper learn --learner table_bandit``): the shipped tables held out against
    both yardsticks of the target table, the learning curve held out, and the figures while learning."""
    learning = json.loads((ROOT / "results/scenarios/learning.json").read_text())
    rows = ["| scenario | shipped table per seed | minus best fixed, paired | falls per seed (best fixed's) "
            "| captured, like for like | captured, luck-free | held out, greedy after | while learning, paired "
            "| while learning, by block | budget, episodes | wall time, min |",
            "|---|---|---:|---:|---:|---:|---|---:|---|---:|---:|"]
    own = []
    for name, r in learning["scenarios"].items():
        if "table_bandit" not in r["learners"]:
            continue
        f = r["learners"]["table_bandit"]
        whole, free = oracle_gap_all(name), luck_free(name)
        curve = "; ".join(f"{n}: {paired(c)}" for n, c in f["heldout_at_checkpoints"].items())
        learning_now = f["while_learning"]
        blocks = "; ".join(f"{b['episodes']}: {paired(b, 'diff')}" for b in learning_now["by_block"])
        rows.append(f"| {name} | {', '.join(map(str, f['per_seed_shipped_table']))} | {paired(f)} "
                    f"| {f['falls']:.1f} ({f['falls_best_fixed']}) "
                    f"| {number(None if whole is None else f['diff_vs_best_fixed'] / whole)} "
                    f"| {number(None if free is None else (f['atr'] - free[1]) / free[0])} | {curve} "
                    f"| {paired(learning_now, 'diff')} ({learning_now['falls']} falls, best fixed "
                    f"{learning_now['falls_best_fixed']}) | {blocks} | {f['training_episodes']} "
                    f"| {f['wall_s'] / 60:.1f} |")
        own.append(f"{name}: " + "; ".join(f"table {i} ({t['label']}) {paired(t, 'diff')}, {t['falls']} falls"
                                           for i, t in enumerate(f["tables_heldout"])))
    return "\n".join(rows) + ("\n\nThe tables alone, held out: " + "\n".join(own) if own else "")


def number(value: float | None) -> str:
    """A figure of a table, "n/a" where it does not exist (None in the JSON)."""
    return "n/a" if value is None else f"{value:.2f}"


def share(profile: dict, key: str = "fraction_of_retune_at_100") -> str:
    """The share of the retune's gain, with its CI where the summary has one (None: not resolved)."""
    mean, low, high = (profile.get(f"{key}{s}") for s in ("", "_ci_low", "_ci_high"))
    return number(mean) + (f" [{low:.2f}, {high:.2f}]" if None not in (mean, low, high) else "")


def adaptation_table(path: Path = ROOT / "results/adaptation/summary.json") -> str:
    summary = json.loads(path.read_text())
    rows = ["| wear profile | unchanged, after (hand-tuned before) | GP-UCB after | retune after (its gains) "
            "| GP-UCB minus unchanged, paired | share of the retune's gain, episodes 76-100 "
            "| share reached at 100, held out | before the wear, minus hand-tuned |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, p in summary["profiles"].items():
        g = p["retune_gains"]
        wear = ", ".join(f"{k} {v:g}" for k, v in p["wear_profile"].items())
        rows.append(f"| {name} ({wear}) | {p['return_unchanged_after']:.1f} ({p['return_hand_tuned_before']:.1f}) "
                    f"| {p['return_online_after']:.1f} | {p['return_retune_after']:.1f} ({g['k_foot']:g}, "
                    f"{g['kp_att']:g}, {g['kd_att']:g}) | {paired(p, 'diff_online_vs_unchanged')} "
                    f"| {share(p)} | {share(p, 'fraction_of_retune_reached')} "
                    f"| {paired(p, 'pre_wear_diff_vs_hand_tuned')} |")
    return "\n".join(rows) + f"\n\nWall time {summary['wall_s'] / 60:.1f} min."


if __name__ == "__main__":
    print(learning_table())
    print()
    print(imitation_table())
    print()
    print(modes_table())
    print()
    print(target_table())
    print()
    print(bandit_table())
    print()
    print(adaptation_table())

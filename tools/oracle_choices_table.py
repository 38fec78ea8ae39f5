"""What the per-bound oracle chose where, from a headroom cache (docs/scenarios.md quotes its output):

    .venv/bin/python tools/oracle_choices_table.py results/cache/headroom

For each scenario: the oracle against the hand-tuned gains on its episodes (paired; the gate compares it with the
best fixed gains, which on a held-out set can score below the hand-tuned ones), the vectors it chose most often,
and the mean gains it chose by the scenario's main context and by commanded speed and speed error at the decision.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from itertools import pairwise
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED
from hopper_experiments.oracle_choices import CHOICE_FIELDS, KEY_CONTEXTS
from hopper_experiments.stats import bootstrap_ci

COLUMN = {name: i for i, name in enumerate(CHOICE_FIELDS)}


def report(name: str, episodes: list) -> list[str]:
    rows = np.array([r for episode in episodes for r in episode], dtype=float)
    gains = rows[:, COLUMN["k_foot"]:]
    lines = [f"## {name}: {len(rows)} decisions in {len(episodes)} episodes",
             "most chosen: " + ", ".join(f"({k:g}, {p:g}, {d:g}) {100 * n / len(rows):.0f}%"
                                         for (k, p, d), n in Counter(map(tuple, gains)).most_common(4))]
    label, test = KEY_CONTEXTS.get(name, ("all", lambda r: True))
    inside = np.array([test(dict(zip(CHOICE_FIELDS, r, strict=True))) for r in rows])
    for side, mask in ((label, inside), ("otherwise", ~inside)):
        if mask.any():
            k, p, d = gains[mask].mean(axis=0)
            lines.append(f"{side}: n={mask.sum()}, mean k_foot {k:.3f}, kp_att {p:.1f}, kd_att {d:.2f}")
    for field, cuts in (("command_speed", (0.0, 0.4, 0.8, 2.1)), ("speed_error", (0.0, 0.1, 0.3, 9.0))):
        values = rows[:, COLUMN[field]]
        for low, high in pairwise(cuts):
            mask = (values >= low) & (values < high)
            if mask.any():
                k, p, d = gains[mask].mean(axis=0)
                lines.append(f"{field} {low:g}-{high:g}: n={mask.sum()}, mean k_foot {k:.3f}, kp_att {p:.1f}, "
                             f"kd_att {d:.2f}")
    return lines


def versus_hand_tuned(store: dict) -> str:
    """The oracle minus the hand-tuned gains on the oracle's episodes, paired, and the falls of each."""
    jobs = {tuple(json.loads(k)[:3]): v for k, v in store.items()}
    oracle = {i: v for (kind, _split, i), v in jobs.items() if kind == "oracle"}
    hand = {json.loads(k)[2]: v for k, v in store.items()
            if k.startswith('["fixed", "heldout"') and json.loads(k)[3] == HAND_TUNED.as_array().tolist()}
    ids = sorted(oracle)
    ci = bootstrap_ci(np.array([oracle[i][0] - hand[i][0] for i in ids]))
    return (f"oracle minus hand-tuned on its {len(ids)} episodes: {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] "
            f"(falls {sum(oracle[i][1] for i in ids)} against {sum(hand[i][1] for i in ids)})")


def main(argv: list[str]) -> int:
    for path in sorted(Path(argv[0] if argv else "results/cache/headroom").glob("*.json")):
        store = json.loads(path.read_text())
        episodes = [v[-1] for k, v in store.items() if k.startswith('["oracle"')]
        if episodes:
            lines = report(path.stem.rsplit("-", 1)[0], episodes)
            print("\n".join([lines[0], versus_hand_tuned(store), *lines[1:]]), end="\n\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

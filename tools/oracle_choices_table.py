"""What the per-bound oracle chose where, from a headroom cache (docs/scenarios.md quotes its output):

    .venv/bin/python tools/oracle_choices_table.py results/cache/headroom

For each scenario: the vectors it chose most often, and the mean gains it chose by the scenario's main context and
by commanded speed and speed error at the decision.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from itertools import pairwise
from pathlib import Path

import numpy as np

from hopper_experiments.oracle_choices import CHOICE_FIELDS, KEY_CONTEXTS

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


def main(argv: list[str]) -> int:
    for path in sorted(Path(argv[0] if argv else "results/cache/headroom").glob("*.json")):
        store = json.loads(path.read_text())
        episodes = [v[-1] for k, v in store.items() if k.startswith('["oracle"')]
        if episodes:
            print("\n".join(report(path.stem.rsplit("-", 1)[0], episodes)), end="\n\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

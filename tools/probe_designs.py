"""Probe scenario designs before a full headroom run: six fixed vectors and the per-bound oracle on a few held-out
episodes of each design, printed as one line per design (docs/scenarios.md, "Designs tried", quotes its output).

    .venv/bin/python tools/probe_designs.py speed4,push_mid 6

The numbers of a probe are too few to qualify anything; they say which designs are worth a full measurement.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.headroom import HeadroomConfig, Runner

DESIGNS = {s.name: s for s in (
    Scenario("speed6", seed=1, command_changes=6, command_speed=(0.0, 2.0), command_heading_deg=(-180.0, 180.0)),
    Scenario("speed4", seed=1, command_changes=4, command_speed=(0.0, 1.2), command_heading_deg=(-45.0, 45.0)),
    Scenario("speed4r", seed=1, command_changes=4, command_speed=(0.0, 1.5), command_heading_deg=(-30.0, 30.0),
             command_ramp_s=0.0),
    Scenario("push_mid", seed=2, pushes=5, push_size=(0.4, 0.9), command_speed=(0.0, 0.5)),
    Scenario("payload_h", seed=4, payload_kg=(6.0, 14.0), command_speed=(0.3, 1.2), command_heading_deg=(-90.0, 90.0)),
    Scenario("payload_m", seed=4, payload_kg=(4.0, 10.0), command_speed=(0.3, 1.2), command_heading_deg=(-90.0, 90.0)),
    Scenario("ground_s", seed=5, patches=4, patch_friction=(0.2, 0.4), command_speed=(0.6, 1.2)),
    Scenario("ground_m", seed=5, patches=4, patch_friction=(0.1, 0.3), command_speed=(0.6, 1.2)),
    Scenario("ground_xs", seed=5, patches=4, patch_friction=(0.08, 0.2), command_speed=(0.6, 1.2)),
    Scenario("wear_h", seed=6, wear="spring=0.6,hip_torque=0.3,pitch_bias_deg=-6", wear_level=(0.3, 1.0),
             command_speed=(0.3, 1.0), command_heading_deg=(-90.0, 90.0)),
    *(s for s in SCENARIOS.values()),
)}
VECTORS = (HAND_TUNED, Gains(0.1, 25.0, 0.3), Gains(0.1, 10.0, 0.3), Gains(0.18, 25.0, 0.3), Gains(0.04, 25.0, 0.3),
           Gains(0.1, 45.0, 0.7))


def main(argv: list[str]) -> int:
    names = argv[0].split(",") if argv else list(DESIGNS)
    n = int(argv[1]) if len(argv) > 1 else 6
    runner = Runner(0, Path("results/cache/probe"))
    for name in names:
        design, ids = DESIGNS[name], list(range(n))
        fixed = runner.fixed(design, "heldout", ids, VECTORS)
        oracle = runner.oracle(design, ids, HAND_TUNED, HeadroomConfig())
        scores = np.array([[o.score for o in row] for row in fixed])
        falls = [sum(o.fallen for o in row) for row in fixed]
        best = int(scores.mean(axis=1).argmax())
        diff = np.array([o.score for o in oracle]) - scores[best]
        print(f"{name}: fixed {np.round(scores.mean(axis=1), 1).tolist()} (falls {falls}); oracle "
              f"{np.mean([o.score for o in oracle]):.1f} (falls {sum(o.fallen for o in oracle)}); oracle minus the "
              f"best of these {diff.mean():.1f} (sd {diff.std(ddof=1):.1f}) on {n} held-out episodes", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

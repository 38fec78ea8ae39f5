"""How a wear shows in the hops: the hop signature of the hand-tuned gains on the healthy and the worn robots.

    python tools/hop_signatures.py [--starts 20]

For the healthy robot and each wear profile of ``hopper adapt``, the hand-tuned gains on the same starts; per episode
that does not fall, the hop signature (``hopper_core.learning.change.hop_signature``: the mean over the complete
bounds from the fourth on of the hop period and the liftoff pitch, roll and hip angles). Prints the mean and the
standard deviation over episodes of every feature, the figures docs/learning.md quotes. About 1.5 min.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.change import SIGNATURE_NAMES, Hop, hop_signature
from hopper_core.robot.initial_conditions import SET_SPEED_SD, sample_initial_conditions
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_experiments.adapt import PROFILES


def signatures(config: EpisodeConfig, starts: list) -> np.ndarray:
    rows = []
    with HopperSim(config.robot) as sim:
        for episode, ic in enumerate(starts):
            result = run_episode(ic, FixedGainsPolicy(HAND_TUNED), config, sim=sim, episode=episode)
            hops = [Hop.of(b.index, b.duration, b.state) for b in result.bounds if b.complete]
            if not result.fallen and (signature := hop_signature(hops)) is not None:
                rows.append(signature)
    return np.array(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=20)
    args = parser.parse_args()
    starts = sample_initial_conditions(args.starts, [4242, 1], speed_sd=SET_SPEED_SD)
    robots = {"healthy": EpisodeConfig(), **{name: replace(EpisodeConfig(), robot=profile.apply(DEFAULT_PARAMS))
                                             for name, profile in PROFILES.items()}}
    for name, config in robots.items():
        rows = signatures(config, starts)
        print(f"{name} ({len(rows)} episodes standing): " + ", ".join(
            f"{n} {m:.4f} +- {s:.4f}" for n, m, s in zip(SIGNATURE_NAMES, rows.mean(axis=0), rows.std(axis=0),
                                                          strict=True)))


if __name__ == "__main__":
    main()

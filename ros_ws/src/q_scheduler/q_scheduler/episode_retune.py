"""The retune policy of q_scheduler_node: its making (checkpoint, prior sweep, or the hand-tuned gains alone) and
its checkpoint, apart from the node's message handling."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from hopper_core.control.gains import HAND_TUNED
from hopper_core.learning.online import move_aside
from hopper_core.learning.qfunction import QFileError
from hopper_core.learning.retune import EpisodeRetuner, RetuneConfig, sweep_prior


def retune_config(values: dict[str, Any], base: RetuneConfig | None = None) -> RetuneConfig:
    """The retuner's settings from the node's parameters (the live ones over ``base``)."""
    return replace(base or RetuneConfig(), beta=values["retune_beta"], memory=values["retune_memory"])


def make_retuner(values: dict[str, Any], checkpoint: Path | None, log_info, log_error) -> EpisodeRetuner:
    """Resume the checkpoint, else start from the prior sweep file, else from the hand-tuned gains alone.

    An unreadable checkpoint is moved aside (and said so); an unreadable prior file refuses to start (QFileError)."""
    config = retune_config(values)
    if checkpoint is not None and checkpoint.exists():
        try:
            retuner = EpisodeRetuner.load(checkpoint, config)
        except QFileError as exc:
            log_error(f"checkpoint unusable: {exc}; moved it to {move_aside(checkpoint)} and starting without it")
        else:
            log_info(f"retune resumed from checkpoint {checkpoint}: {retuner.episodes} episodes, "
                     f"{len(retuner.observed)} observations; next gains {retuner.gains}")
            return retuner
    if values["retune_prior_file"]:
        prior = sweep_prior(Path(values["retune_prior_file"]).expanduser())
        source = f"the prior sweep {values['retune_prior_file']} ({len(prior)} episodes)"
    else:
        prior = [(HAND_TUNED, values["retune_prior_return"])]
        source = f"the hand-tuned gains alone at {values['retune_prior_return']:g}"
    retuner = EpisodeRetuner(prior, config)
    log_info(f"retune from {source}: {len(retuner.candidates)} candidates, beta {config.beta:g}, memory "
             f"{config.memory:g} episodes; first gains {retuner.gains}")
    return retuner

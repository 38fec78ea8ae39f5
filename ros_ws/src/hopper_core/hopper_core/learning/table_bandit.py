"""Online learning for a fast context: one mode table per episode, chosen by Thompson sampling over episode returns.

Why per episode: a told context's rule (ground: k_foot down before a slippery patch) changes the fall rate by about
0.015 of a fall per bound, far below one bound's noise, but by some 40 points per episode; so the learner compares
whole tables, as the retuner compares gain vectors, while within the episode the table's row follows the told mode
at every bound (:class:`~hopper_core.learning.modes.ModeSchedule`). The candidate tables are designed (e.g. the
best fixed gains in every row, and k_foot levels in the patch rows); the prior puts every table at the best fixed
gains' level, worth ``prior_episodes`` episodes, so exploring costs little where every table is about as good.
Returns are the episode's summed bound rewards (not the score per 500 steps): ``prior_mean`` and ``noise_sd`` are in
those units (ground's 800-step episodes: the best fixed gains return about 548, a fall's spread about 240).

Gaussian Thompson sampling (Thompson 1933; Russo et al. 2018): each table's mean return has a normal posterior with
the known noise ``noise_sd``; each episode plays the table of the largest draw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord
from hopper_core.learning.modes import ModeSchedule
from hopper_core.task.lookahead import LookaheadPolicy


def posterior(sums: np.ndarray, counts: np.ndarray, prior_mean: float, prior_episodes: float,
              noise_sd: float) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and sd of each table's mean return: the prior as ``prior_episodes`` returns of ``prior_mean``."""
    n = counts + prior_episodes
    return (sums + prior_episodes * prior_mean) / n, noise_sd / np.sqrt(n)


class ModeTableBandit(LookaheadPolicy):
    """Plays one of ``tables`` for a whole episode, learning from the returns which one to play."""

    def __init__(self, tables: Sequence[ModeSchedule], prior_mean: float, prior_episodes: float = 2.0,
                 noise_sd: float = 240.0, seed: int = 0) -> None:
        if not tables:
            raise ValueError("ModeTableBandit: at least one table is needed")
        if prior_episodes <= 0 or noise_sd <= 0 or not np.isfinite(prior_mean):
            raise ValueError("ModeTableBandit: prior_episodes and noise_sd must be > 0 and prior_mean finite")
        self.tables = list(tables)
        self.prior_mean, self.prior_episodes, self.noise_sd, self.seed = prior_mean, prior_episodes, noise_sd, seed
        self.sums, self.counts = np.zeros(len(tables)), np.zeros(len(tables))
        self.current = 0
        self.last_values = self.posterior()[0]  # what it believes of each table (for a display)
        self._return: float | None = None

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        return posterior(self.sums, self.counts, self.prior_mean, self.prior_episodes, self.noise_sd)

    def greedy(self) -> int:
        """The table of the highest posterior mean: what it would ship."""
        return int(np.argmax(self.posterior()[0]))

    def observe(self, table: int, episode_return: float) -> None:
        if not np.isfinite(episode_return):
            raise ValueError(f"ModeTableBandit: a finite return is needed, got {episode_return!r}")
        self.sums[table] += episode_return
        self.counts[table] += 1
        self.last_values = self.posterior()[0]

    def begin_episode(self, episode: int) -> None:
        self.finish_episode()
        mean, sd = self.posterior()
        draw = mean + sd * np.random.default_rng([self.seed, episode]).standard_normal(len(mean))
        self.current, self._return = int(np.argmax(draw)), 0.0

    def end_bound(self, record: BoundRecord) -> None:
        if self._return is not None:
            self._return += record.reward

    def finish_episode(self) -> None:
        """Learn from the episode just played (the next :meth:`begin_episode` calls it; call it after the last)."""
        if self._return is not None:
            self.observe(self.current, self._return)
            self._return = None

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float],
                     ahead: Sequence[float]) -> Gains:
        return self.tables[self.current].choose_ahead(state, bound, command, ahead)

    def __repr__(self) -> str:
        return f"ModeTableBandit({len(self.tables)} tables, playing {self.current}, counts {self.counts.tolist()})"

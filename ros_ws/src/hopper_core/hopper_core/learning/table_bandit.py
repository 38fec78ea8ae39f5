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
the known noise ``noise_sd``; each episode plays the table of the largest draw, seeded by (seed, episodes learned).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord
from hopper_core.learning.episode_return import EpisodeReturn, closes_a_bound
from hopper_core.learning.modes import ModeSchedule, ModeTest, tests_as_arrays, tests_from_arrays
from hopper_core.learning.qfunction import QFileError, read_npz, write_npz_atomically
from hopper_core.task.lookahead import LookaheadPolicy

BANDIT_VERSION = 1  # of the file of ModeTableBandit.save: a checkpoint, or (no episodes yet) the tables to start from


def posterior(sums: np.ndarray, counts: np.ndarray, prior_mean: float, prior_episodes: float,
              noise_sd: float) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and sd of each table's mean return: the prior as ``prior_episodes`` returns of ``prior_mean``."""
    n = counts + prior_episodes
    return (sums + prior_episodes * prior_mean) / n, noise_sd / np.sqrt(n)


def level_tables(tests: Sequence[ModeTest], base: Gains, modes: Sequence[int], k_foot_levels: Sequence[float]
                 ) -> list[ModeSchedule]:
    """Designed tables: ``base`` in every row, then one table per k_foot level in the rows ``modes`` (ground: the
    best fixed gains, and k_foot 0.04, 0.02 or 0 while a patch lies 0.15-0.6 m ahead)."""
    first = np.tile(base.as_array(), (1 << len(tests), 1))
    tables = [ModeSchedule(tests, first)]
    for k_foot in k_foot_levels:
        table = first.copy()
        table[list(modes), 0] = k_foot
        tables.append(ModeSchedule(tests, table))
    return tables


class ModeTableBandit(LookaheadPolicy):
    """Plays one of ``tables`` for a whole episode, learning from the returns which one to play."""

    def __init__(self, tables: Sequence[ModeSchedule], prior_mean: float, prior_episodes: float = 2.0,
                 noise_sd: float = 240.0, seed: int = 0) -> None:
        if not tables:
            raise ValueError("ModeTableBandit: at least one table is needed")
        if len({t.tests for t in tables}) != 1:
            raise ValueError("ModeTableBandit: every table must answer the same tests")
        if not (prior_episodes > 0 and noise_sd > 0 and np.isfinite(prior_mean) and np.isfinite(noise_sd)
                and np.isfinite(prior_episodes)):
            raise ValueError(f"ModeTableBandit: prior_episodes and noise_sd must be finite and > 0 and prior_mean "
                             f"finite, got {prior_episodes!r}, {noise_sd!r}, {prior_mean!r}")
        self.tables = list(tables)
        self.prior_mean, self.prior_episodes, self.noise_sd, self.seed = prior_mean, prior_episodes, noise_sd, seed
        self.sums, self.counts = np.zeros(len(tables)), np.zeros(len(tables))
        self.episodes = 0  # episodes learned from
        self.current = 0
        self.last_values = self.posterior()[0]  # what it believes of each table (for a display)
        self.last_rows = np.array([t.table[0] for t in self.tables])  # each table's gains at the last decision
        self._return = EpisodeReturn()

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
        self.episodes += 1
        self.last_values = self.posterior()[0]

    # --- GainsPolicy: one table for a whole episode, its return summed from the bounds ---
    def begin_episode(self, episode: int) -> None:
        """Draw the episode's table: the n-th episode learned from draws from (seed, n), whatever the caller numbers
        its episodes (a resumed node's simulation counts from 0 again), so a resumed bandit goes on drawing anew."""
        self.finish_episode()
        mean, sd = self.posterior()
        draw = mean + sd * np.random.default_rng([self.seed, self.episodes]).standard_normal(len(mean))
        self.current = int(np.argmax(draw))
        self._return.start()

    def end_bound(self, record: BoundRecord) -> None:
        self._return.add(record.reward)

    def take_bound(self, bound: int, reward: float, done: bool) -> bool:
        """What one /hopper/bound message reports: the reward of the bound it closes and, at the episode's end, the
        episode to learn from. True when one was learned."""
        if closes_a_bound(bound, done):
            self._return.add(reward)
        return self.finish_episode() if done else False

    def finish_episode(self) -> bool:
        """Learn from the episode just played (the next :meth:`begin_episode` calls it; call it after the last).
        True if there was one."""
        if (episode_return := self._return.take()) is None:
            return False
        self.observe(self.current, episode_return)
        return True

    def abandon_episode(self) -> None:
        """The episode being played is not learned: it began under another policy."""
        self._return.drop()

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float],
                     ahead: Sequence[float]) -> Gains:
        mode = self.tables[0].mode(state, command, ahead)
        self.last_rows = np.array([t.table[mode] for t in self.tables])
        return Gains.from_array(self.last_rows[self.current])

    @property
    def candidate_array(self) -> np.ndarray:
        """What each table plays at the last decision (the candidates of /hopper/scheduler/q_values)."""
        return self.last_rows

    @property
    def last_index(self) -> int:
        return self.current

    # --- the file: a checkpoint, or the tables a node starts from ---
    def save(self, path: Path) -> Path:
        """Its tables, prior, seed and what it has learned, as one .npz (atomically); non-finite state is refused."""
        if not (np.all(np.isfinite(self.sums)) and np.all(np.isfinite(self.counts))):
            raise QFileError(f"{path}: refusing to save non-finite returns")
        return write_npz_atomically(Path(path), {
            "version": np.array(BANDIT_VERSION), "kind": np.array("table_bandit"),
            "tables": np.array([t.table for t in self.tables]), **tests_as_arrays(self.tables[0].tests),
            "sums": self.sums, "counts": self.counts, "episodes": np.array(self.episodes),
            "prior": np.array([self.prior_mean, self.prior_episodes, self.noise_sd]), "seed": np.array(self.seed)})

    @classmethod
    def load(cls, path: Path, seed: int | None = None) -> ModeTableBandit:
        """A bandit as :meth:`save` left it (``seed``, if given, replaces the saved one); QFileError naming what is
        wrong with the file."""
        path = Path(path)
        data = read_npz(path, "table bandit")
        missing = {"version", "kind", "tables", "test_names", "test_threshold", "test_above", "sums", "counts",
                   "episodes", "prior", "seed"} - set(data)
        if missing:
            raise QFileError(f"{path}: not a table bandit file (missing {', '.join(sorted(missing))})")
        if data["version"].shape != () or int(data["version"]) != BANDIT_VERSION or str(data["kind"]) != "table_bandit":
            raise QFileError(f"{path}: table bandit format {data['version'].tolist()!r} of kind "
                             f"{data['kind'].tolist()!r}; this code reads {BANDIT_VERSION} of kind table_bandit")
        n = len(data["tables"])
        if data["tables"].ndim != 3 or data["sums"].shape != (n,) or data["counts"].shape != (n,) \
                or data["prior"].shape != (3,) or data["episodes"].shape != () or data["seed"].shape != ():
            raise QFileError(f"{path}: inconsistent arrays (tables {data['tables'].shape}, sums {data['sums'].shape}, "
                             f"counts {data['counts'].shape}, prior {data['prior'].shape})")
        if not all(np.all(np.isfinite(data[k])) for k in ("tables", "sums", "counts", "prior")) \
                or np.any(data["counts"] < 0):
            raise QFileError(f"{path}: non-finite values or negative counts")
        try:
            tables = [ModeSchedule(tests_from_arrays(data), t) for t in data["tables"]]
            bandit = cls(tables, *map(float, data["prior"]), seed=int(data["seed"]) if seed is None else seed)
        except (ValueError, TypeError) as exc:
            raise QFileError(f"{path}: {exc}") from None
        bandit.sums, bandit.counts = data["sums"].astype(float), data["counts"].astype(float)
        bandit.episodes = int(data["episodes"])
        bandit.last_values = bandit.posterior()[0]
        return bandit

    def __repr__(self) -> str:
        return f"ModeTableBandit({len(self.tables)} tables, playing {self.current}, counts {self.counts.tolist()})"

"""The online mode-table bandit measured held out (``hopper learn --learner table_bandit``; ``make bandit``).

Per scenario and bandit seed: a :class:`~hopper_core.learning.table_bandit.ModeTableBandit` over the designed
tables (:func:`~hopper_core.learning.table_bandit.level_tables`: the best fixed gains of
``results/scenarios/headroom.json`` in every row, then one table per k_foot level in the rows ``modes``; ground: a
patch 0.15-0.6 m ahead) learns ONLINE, in order, on ``train_episodes`` episodes of the scenario's training split of
its own (:data:`TRAIN_FROM` + :data:`PER_SEED` x seed on: disjoint from the other seeds', and from tree FQI's and the
mode search's 10,000-50,239, the imitation's 50,000-64,079 and the bandit probe's 80,000-80,399 of docs/learning.md),
each episode ``k`` of the range played with ``run_episode(..., episode=k)`` (its Thompson draw is seeded by the
seed and the episodes it has learned from, 0 to 399), paired with the best fixed gains on the same episodes. Its
prior: every table at the best fixed gains' held-out level of ``make headroom`` (``atr_best_fixed``, a score per 500
steps) turned into the scenario's return units (x the scenario's reward steps / 500: ground's 800-step episodes),
worth ``prior_episodes`` episodes.

What ships is the greedy table after the last training episode. Every designed table plays the held-out episodes
once (as do the best fixed gains, which table 0 equals: checked on every held-out episode and recorded), so a seed's
shipped table's held-out scores, and those of its greedy table at each checkpoint of the learning curve, are a
lookup. The entry's ``atr``, ``falls``, ``diff_vs_best_fixed`` (with its CI) and ``captured_fraction`` are those of
the shipped tables (seeds x held-out episodes) through :func:`~hopper_experiments.learn.against_headroom`, as for
the other learners; ``training_episodes`` is ``train_episodes``: an online learner's budget is the episodes it
learns from (no validation: it ships what it learned).

While learning: the bandit's scores minus the best fixed gains' on the same training episodes, seeds x episodes,
over all and per block between checkpoints, with :func:`~hopper_experiments.stats.bootstrap_ci`'s two-level 95%
interval: each replicate draws the seeds with replacement and, independently, the block's episode positions with
replacement (the same positions for every seed drawn; each seed's position k is its own episode, but the same stage
of learning), and takes the mean; the interval is the 2.5 and 97.5 percentiles of 4,000 replicates.

Each seed's online run and each 100-episode stretch of a fixed policy is one call of
:func:`~hopper_experiments.adapt.cached_calls` (kept in ``--cache``, keyed by the scenario, the policy, the
episodes, the simulation code and this learner's code: :data:`LEARNER_CODE`), all in one batch on the current
backend, so the 2 local workers share the runs of different lengths.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.modes import PATCH_TESTS, ModeSchedule, ModeTest, tests_as_arrays
from hopper_core.learning.table_bandit import ModeTableBandit, level_tables
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.reward import EPISODE_STEPS
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.adapt import cached_calls
from hopper_experiments.learn import against_headroom
from hopper_experiments.reproduce import source_digest
from hopper_experiments.stats import bootstrap_ci

BANDIT_TESTS: dict[str, tuple[ModeTest, ...]] = {"ground": PATCH_TESTS}
"""The told modes of each scenario whose tables are designed (ground's k_foot levels in the patch-ahead rows)."""
TRAIN_FROM, PER_SEED = 90_000, 1_000
"""Seed s learns on training-split episodes TRAIN_FROM + PER_SEED * s on (at most PER_SEED of them)."""
CHUNK = 100
"""Episodes of a fixed policy per cached call: the pool's unit of work besides the seeds' online runs."""
LEARNER_CODE = ("hopper_core.learning.table_bandit", "hopper_core.learning.episode_return",
                "hopper_core.learning.modes", "hopper_core.task.lookahead", "hopper_core.task.scenarios",
                "hopper_core.robot.terrain", "hopper_experiments.table_bandit")
"""Besides the simulation's, the code a cached run depends on: a change of any of these files makes the cache miss."""


@dataclass(frozen=True)
class TableBanditConfig:
    """How the bandit learns and is measured. The tables, the prior and the noise are the bandit probe's
    (docs/learning.md, on training episodes 80,000-80,399), not chosen again here."""

    scenarios: tuple[str, ...] = ("ground",)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_episodes: int = 400  # per seed: the episodes it learns from, online and in order
    checkpoints: tuple[int, ...] = (100, 200, 400)  # the learning curve: the greedy table after these many episodes
    # (held out), and the while-learning blocks between them (1-100, 101-200, 201-400)
    k_foot_levels: tuple[float, ...] = (0.04, 0.02, 0.0)  # one table per level, besides the best fixed gains'
    modes: tuple[int, ...] = (2, 3)  # the rows the levels go into (ground: a patch 0.15-0.6 m ahead)
    prior_episodes: float = 2.0  # the prior's weight: every table at the best fixed gains' level, as 2 episodes
    noise_sd: float = 240.0  # an episode return's sd (return units; a fall's spread in ground)
    n_heldout: int = 300

    def __post_init__(self) -> None:
        if not self.scenarios or not self.seeds or min(self.seeds) < 0:
            raise ValueError(f"TableBanditConfig: scenarios and seeds (0 or more) are needed, got "
                             f"scenarios {self.scenarios!r}, seeds {self.seeds!r}")
        if not 1 <= self.train_episodes <= PER_SEED:
            raise ValueError(f"TableBanditConfig.train_episodes must be 1 to {PER_SEED} (a seed's own training "
                             f"episodes), got {self.train_episodes!r}")
        if not self.checkpoints or list(self.checkpoints) != sorted(set(self.checkpoints)) \
                or self.checkpoints[0] < 1 or self.checkpoints[-1] > self.train_episodes:
            raise ValueError(f"TableBanditConfig.checkpoints must increase within 1 .. train_episodes "
                             f"({self.train_episodes}), got {self.checkpoints!r}")
        if not self.k_foot_levels or not self.modes or min(self.modes) < 0:
            raise ValueError(f"TableBanditConfig.k_foot_levels and modes (rows, 0 or more) are needed, got "
                             f"{self.k_foot_levels!r}, {self.modes!r}")
        if not (np.isfinite(self.prior_episodes) and self.prior_episodes > 0 and np.isfinite(self.noise_sd)
                and self.noise_sd > 0):
            raise ValueError(f"TableBanditConfig.prior_episodes and noise_sd must be finite and > 0, got "
                             f"{self.prior_episodes!r}, {self.noise_sd!r}")
        if self.n_heldout < 1:
            raise ValueError(f"TableBanditConfig.n_heldout must be >= 1, got {self.n_heldout!r}")

    @classmethod
    def quick(cls) -> TableBanditConfig:
        return cls(seeds=(0,), train_episodes=4, checkpoints=(2, 4), k_foot_levels=(0.0,), n_heldout=4)

    @property
    def ends(self) -> tuple[int, ...]:
        """Episodes learned from at each checkpoint and at the end (the shipped table's)."""
        return tuple(sorted({*self.checkpoints, self.train_episodes}))

    @property
    def blocks(self) -> list[tuple[int, int]]:
        """The while-learning blocks, as [first, end) positions: between consecutive :attr:`ends`."""
        return list(zip((0, *self.ends[:-1]), self.ends, strict=True))


def first_episode(seed: int) -> int:
    return TRAIN_FROM + PER_SEED * seed


def designed_tests(name: str) -> tuple:
    """The told modes of scenario ``name``'s designed tables; a scenario without them is refused by name."""
    if name not in BANDIT_TESTS:
        raise ValueError(f"the table bandit has no designed tables for scenario {name!r} (it has "
                         f"{', '.join(BANDIT_TESTS)})")
    return BANDIT_TESTS[name]


def tables_of(name: str, best: Gains, config: TableBanditConfig) -> list[ModeSchedule]:
    """Scenario ``name``'s designed tables around the best fixed gains ``best``."""
    tests = designed_tests(name)
    if max(config.modes) >= 1 << len(tests):
        raise ValueError(f"TableBanditConfig.modes: {name} has {1 << len(tests)} modes, got {config.modes!r}")
    return level_tables(tests, best, config.modes, config.k_foot_levels)


def table_label(k_foot: float | None, modes: tuple[int, ...]) -> str:
    return "best fixed" if k_foot is None else f"k_foot {k_foot:g} in modes {', '.join(map(str, modes))}"


def prior_mean(scenario: Scenario, headroom: dict[str, Any]) -> float:
    """The best fixed gains' held-out score (per 500 steps) in the scenario's return units."""
    return float(headroom["atr_best_fixed"]) * scenario.steps / EPISODE_STEPS


def starting_bandit(name: str, headroom: dict[str, Any], config: TableBanditConfig = TableBanditConfig(),
                    seed: int = 0) -> ModeTableBandit:
    """A bandit over scenario ``name``'s designed tables that has learned nothing (``headroom``: its entry of
    headroom.json): what each seed starts from here, and the node's ``bandit_file`` (tools/bandit_tables.py)."""
    designed_tests(name)
    return ModeTableBandit(tables_of(name, Gains(**headroom["best_fixed_gains"]), config),
                           prior_mean(SCENARIOS[name], headroom), config.prior_episodes, config.noise_sd, seed)


def _outcomes(results: list) -> dict[str, list]:
    return {"score": [r.score for r in results], "fallen": [bool(r.fallen) for r in results],
            "return": [r.total_reward for r in results]}


def fixed_scores(scenario: Scenario, policy: GainsPolicy, split: str, first: int, n: int) -> dict[str, list]:
    """A memoryless policy's outcomes on episodes ``first .. first + n - 1`` of ``split``, in order."""
    out = []
    with HopperSim(EpisodeConfig().robot) as sim:
        for i in range(first, first + n):
            ic, episode_config = scenario.episode(split, i)
            out.append(run_episode(ic, policy, episode_config, sim=sim, episode=i))
    return _outcomes(out)


def learn_online(scenario: Scenario, tables: list[ModeSchedule], prior: float, config: TableBanditConfig,
                 seed: int) -> dict[str, Any]:
    """One seed's bandit learning on its training episodes in order: per episode the table it played and the
    outcome; its greedy table at each of ``config.ends``; and its counts and sums at the end."""
    bandit = ModeTableBandit(tables, prior, config.prior_episodes, config.noise_sd, seed)
    first, played, results, greedy = first_episode(seed), [], [], {}
    with HopperSim(EpisodeConfig().robot) as sim:
        for k in range(config.train_episodes):
            ic, episode_config = scenario.episode("train", first + k)
            results.append(run_episode(ic, bandit, episode_config, sim=sim, episode=first + k))
            played.append(bandit.current)
            if k + 1 in config.ends:
                bandit.finish_episode()  # learn from this episode before reading what it would ship
                greedy[str(k + 1)] = bandit.greedy()
    bandit.finish_episode()
    return {**_outcomes(results), "table": played, "greedy": greedy, "counts": bandit.counts.tolist(),
            "sums": bandit.sums.tolist()}


def _fixed_call(scenario: Scenario, policy: GainsPolicy, what: dict[str, Any], split: str, first: int, n: int,
                code: str) -> tuple:
    key = {"scenario": scenario.to_dict(), "policy": what, "split": split, "first": first, "n": n,
           "learner_code": code}
    return "table_bandit-fixed", key, fixed_scores, (scenario, policy, split, first, n)


def stretches(first: int, n: int) -> list[tuple[int, int]]:
    return [(a, min(CHUNK, first + n - a)) for a in range(first, first + n, CHUNK)]


def joined(parts: list[dict[str, list]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in ("score", "fallen", "return")}


def interval(values: np.ndarray) -> dict[str, float]:
    ci = bootstrap_ci(values)
    return {"diff": ci.mean, "ci_low": ci.low, "ci_high": ci.high}


def measure(name: str, headroom: dict[str, Any], config: TableBanditConfig, workers: int,
            cache: Path | None = None) -> dict[str, Any]:
    """The table bandit's entry of ``learning.json`` for one scenario (the other learners' fields, and the learning
    curve: held out at each checkpoint, and while learning per block)."""
    designed_tests(name)
    start = time.perf_counter()
    scenario, best = SCENARIOS[name], Gains(**headroom["best_fixed_gains"])
    tables = tables_of(name, best, config)
    levels = (None, *config.k_foot_levels)
    prior, code = prior_mean(scenario, headroom), source_digest(LEARNER_CODE)
    best_what = {"fixed": best.as_array().tolist()}

    calls = []
    for seed in config.seeds:  # the longest calls first: the pool takes them in order
        key = {"scenario": scenario.to_dict(), "tables": [t.table.tolist() for t in tables],
               "tests": {k: v.tolist() for k, v in tests_as_arrays(tables[0].tests).items()}, "prior": prior,
               "prior_episodes": config.prior_episodes, "noise_sd": config.noise_sd, "seed": seed,
               "first": first_episode(seed), "n": config.train_episodes, "ends": list(config.ends),
               "learner_code": code}
        calls.append(("table_bandit-online", key, learn_online, (scenario, tables, prior, config, seed)))
    for seed in config.seeds:
        calls += [_fixed_call(scenario, FixedGainsPolicy(best), best_what, "train", a, n, code)
                  for a, n in stretches(first_episode(seed), config.train_episodes)]
    heldout = stretches(0, config.n_heldout)
    calls += [_fixed_call(scenario, FixedGainsPolicy(best), best_what, "heldout", a, n, code) for a, n in heldout]
    for table in tables:
        calls += [_fixed_call(scenario, table, {"table": table.table.tolist()}, "heldout", a, n, code)
                  for a, n in heldout]
    values = cached_calls(cache, calls, workers)

    n_seeds, h = len(config.seeds), len(heldout)
    online = values[:n_seeds]
    at = n_seeds
    per_seed = len(stretches(0, config.train_episodes))
    fixed_train = [joined(values[at + i * per_seed: at + (i + 1) * per_seed]) for i in range(n_seeds)]
    at += n_seeds * per_seed
    fixed = joined(values[at:at + h])
    at += h
    own = [joined(values[at + t * h: at + (t + 1) * h]) for t in range(len(tables))]
    table_scores = np.array([o["score"] for o in own])
    table_falls = np.array([o["fallen"] for o in own]).sum(axis=1)

    def held_out(chosen: list[int]) -> dict[str, Any]:
        learned = table_scores[chosen]
        return {"atr": float(learned.mean()), "falls": float(table_falls[chosen].mean()),
                **against_headroom(learned, fixed["score"], scenario, headroom),
                "per_seed_diff": (learned - fixed["score"][None, :]).mean(axis=1).tolist(),
                "per_seed_falls": table_falls[chosen].tolist()}

    shipped = [o["greedy"][str(config.train_episodes)] for o in online]
    entry = held_out(shipped)
    diffs = np.array([np.asarray(o["score"]) - f["score"] for o, f in zip(online, fixed_train, strict=True)])
    falls = np.array([o["fallen"] for o in online], dtype=bool)
    falls_fixed = np.array([f["fallen"] for f in fixed_train], dtype=bool)
    played = np.array([o["table"] for o in online])
    same = played == 0  # table 0 is the best fixed gains in every row: those episodes must be theirs exactly
    best_again = np.array([np.asarray(o["score"]) == f["score"] for o, f in zip(online, fixed_train, strict=True)])

    def block(a: int, b: int) -> dict[str, Any]:
        return {"episodes": f"{a + 1}-{b}", **interval(diffs[:, a:b]), "falls": int(falls[:, a:b].sum()),
                "falls_best_fixed": int(falls_fixed[:, a:b].sum())}

    return {
        **{k: entry[k] for k in ("atr", "falls")}, "atr_best_fixed": float(fixed["score"].mean()),
        "falls_best_fixed": int(fixed["fallen"].sum()),
        **{k: v for k, v in entry.items() if k not in ("atr", "falls")},
        "training_episodes": config.train_episodes, "n_seeds": n_seeds,
        "tables": [{"label": table_label(level, config.modes), "k_foot": level, "table": t.table.tolist()}
                   for level, t in zip(levels, tables, strict=True)],
        "per_seed_shipped_table": shipped,
        "per_seed_greedy": [{n: o["greedy"][str(n)] for n in config.ends} for o in online],
        "per_seed_counts": [o["counts"] for o in online],
        "tables_heldout": [{"label": table_label(level, config.modes), **interval(s - fixed["score"]),
                            "falls": int(f)} for level, s, f in zip(levels, table_scores, table_falls, strict=True)],
        "table_0_equals_best_fixed_heldout": bool(np.array_equal(table_scores[0], fixed["score"])),
        "heldout_at_checkpoints": {str(n): {"greedy_tables": [o["greedy"][str(n)] for o in online],
                                            **held_out([o["greedy"][str(n)] for o in online])}
                                   for n in config.ends},
        "while_learning": {
            **interval(diffs), "falls": int(falls.sum()), "falls_best_fixed": int(falls_fixed.sum()),
            "per_seed_diff": diffs.mean(axis=1).tolist(), "per_seed_falls": falls.sum(axis=1).tolist(),
            "per_seed_falls_best_fixed": falls_fixed.sum(axis=1).tolist(),
            "by_block": [block(a, b) for a, b in config.blocks],
            "first_episodes": [first_episode(s) for s in config.seeds],
            "table_0_played": int(same.sum()), "table_0_played_equals_best_fixed": int((same & best_again).sum())},
        "prior_mean_return": prior, "wall_s": round(time.perf_counter() - start, 1)}

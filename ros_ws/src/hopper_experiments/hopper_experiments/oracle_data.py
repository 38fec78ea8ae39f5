"""The per-bound oracle's training episodes for learners that imitate it (``hopper learn --learner imitation``),
played once and kept in the cache: the only part of the imitation that its code's digest keys, so a change to the
learners does not play them again.

Each episode keeps, per decision, what a scheduler measures (time, state, command, what lies ahead, the last
bound), the gains the oracle chose, and what it saw of every candidate on its look (values and falls stage by
stage: :data:`~hopper_experiments.oracle.Look`), for learners of risk.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord
from hopper_core.task.parallel import parallel_map
from hopper_core.task.scenarios import Scenario
from hopper_experiments.adapt import keep
from hopper_experiments.headroom import HeadroomConfig, oracle_grid
from hopper_experiments.reproduce import SIMULATION_MODULES, source_digest

TRAIN_FROM, VALIDATION_FROM, PER_SEED = 50_000, 60_000, 1_000  # training split (tree FQI's seed 4 starts at 50,000 too)
CODE = (*SIMULATION_MODULES, "hopper_core.task.scenarios", "hopper_core.task.lookahead", "hopper_core.robot.terrain",
        "hopper_core.robot.wear", "hopper_experiments.oracle", "hopper_experiments.headroom",
        "hopper_experiments.oracle_data")
"""What the oracle's episodes depend on: a change of any of these files makes the cache miss."""


_sim = None


def last_bound(record: BoundRecord | None) -> list[float]:
    """What the bound before a decision showed: its duration (s), apex height (m), reward per step, and 1 (all 0
    at the first decision). Kept with the oracle's episodes for learners that sense a context through it
    (``tools/oracle_imitation.py``)."""
    if record is None:
        return [0.0, 0.0, 0.0, 0.0]
    return [record.duration, record.apex_height, record.reward / max(record.steps, 1), 1.0]


def oracle_decisions(job: tuple[Scenario, Gains, int]) -> dict[str, Any]:
    """One training episode played by the oracle: each decision's time (s), what lay ahead, state, command and
    last bound, the gains it chose, the score, and per decision and candidate of :func:`oracle_grid` the look's
    [value, fell] pairs stage by stage (JSON-able: it is cached)."""
    from hopper_core.robot.sim import HopperSim
    from hopper_experiments.oracle import oracle_episode

    global _sim
    scenario, best, index = job
    if _sim is None:
        _sim = HopperSim()
    look = HeadroomConfig()
    ic, config = scenario.episode("train", index)
    grid, looks = oracle_grid(best), []
    result, _ = oracle_episode(_sim, ic, config, grid, look.horizon, look.refine, base=best, tail=look.tail,
                               looks=looks)
    bounds = result.bounds
    return {"look": [[[[value, float(fell)] for value, fell in seen.get(gains, [])] for gains in grid]
                     for seen in looks],
            "time": [b.start_time for b in bounds], "ahead": [list(b.ahead) for b in bounds],
            "state": [b.state.tolist() for b in bounds], "command": [list(b.command) for b in bounds],
            "history": [last_bound(b) for b in [None, *bounds[:-1]]],
            "gains": [b.gains.as_array().tolist() for b in bounds], "score": result.score}


def oracle_cache_file(scenario: Scenario, best: Gains, first: int, cache: Path | None) -> Path | None:
    """Where the oracle's episodes from ``first`` on are kept for this scenario, gains and code."""
    if cache is None:
        return None
    key = json.dumps([scenario.to_dict(), best.as_array().tolist(), first, source_digest(CODE)], sort_keys=True)
    return cache / f"imitation-{scenario.name}-{hashlib.sha256(key.encode()).hexdigest()[:12]}.json"


def oracle_data(scenario: Scenario, best: Gains, first: int, n: int, cache: Path | None, workers: int
                ) -> list[dict[str, Any]]:
    """The oracle's training episodes ``first .. first + n``; those a cache holds (the same scenario, gains, first
    episode and code: a longer run extends a shorter one) are not played again."""
    path = oracle_cache_file(scenario, best, first, cache)
    kept = json.loads(path.read_text()) if path is not None and path.is_file() else []
    if len(kept) < n:
        kept = keep(path, kept + parallel_map(oracle_decisions, [(scenario, best, first + i)
                                                                 for i in range(len(kept), n)], workers))
    return kept[:n]

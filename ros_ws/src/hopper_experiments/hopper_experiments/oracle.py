"""The per-bound lookahead oracle: at every decision, try each gain vector of a grid from the saved state and
keep the one whose next bounds score best; what a gain schedule could win with perfect foresight of a short
horizon.

At a decision the simulation is snapshotted (:meth:`~hopper_core.robot.sim.HopperSim.snapshot`) with the
episode's and the controller's Python state; every candidate runs one bound from there, and the ``refine`` best go
on, holding their gains, to ``horizon`` bounds. A rollout is valued by the reward it earns minus every step a fall
loses (a fall at the horizon's end must not look as good as landing). The real episode then continues from the
snapshot with the winner, so it is exactly the winning rollout. ``refine`` below the grid's size saves time but
lets the first bound's ranking decide (measured on three push episodes: the best 8 of 28 lost 50-120 points on
one of them against all 28).
The refined candidates go on from a snapshot of their own first bound rather than playing it again, which is bit
for bit the same (``HopperSim.restore`` replays exactly) and saves ``refine`` bound rollouts per decision.

Given the best fixed gains as ``base``, the 3 best after the horizon and the base itself then play ``tail`` more
bounds with the base gains (a short rollout of the base policy, as in Bertsekas' rollout algorithms): without it
the two-bound greedy choice fell on 2 of 60 held-out ``speed`` episodes where the best fixed gains did not (-302
and -266 points), with it neither (+1.4, +3.9), at a quarter more time. Cost per decision: ``len(grid) + refine *
(horizon - 1) + 4 * tail`` bound rollouts.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hopper_core.control.controller import RaibertController
from hopper_core.control.gains import Gains
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import Episode, EpisodeConfig, EpisodeResult, Tick


@dataclass
class _State:
    """The Python side of a running episode at a decision (the simulation holds the rest)."""

    run: Episode
    controller: RaibertController
    tick: Tick


def _run_bounds(state: _State, gains: Gains, bounds: int) -> tuple[float, bool]:
    """Play from a decision with ``gains`` until ``bounds`` bounds have ended (or the episode has), leaving
    ``state`` at the next decision; returns the reward earned minus the steps a fall cost, and whether the
    episode is over."""
    run, controller, tick = state.run, state.controller, state.tick
    start, ended = run.total, 0
    while tick is not None:
        if tick.decision is not None:
            if ended == bounds:
                break
            controller.set_gains(gains)
            run.decide(gains)
            ended += 1
        if tick.command is not None:
            controller.set_speed_command(tick.command)
        run.apply(controller.step(tick.observation)[0])
        tick = run.next_tick()
    state.tick = tick
    lost = run.config.max_steps - run.step if run.fallen else 0
    return run.total - start - lost, tick is None


Look = dict[Gains, list[tuple[float, bool]]]
"""What :func:`choose` saw of each candidate: after each stage it reached (one bound, the horizon, the tail), its
value so far and whether the episode had fallen by then."""


def choose(sim: HopperSim, state: _State, grid: Sequence[Gains], horizon: int = 2, refine: int = 8,
           base: Gains | None = None, tail: int = 2, check: int = 3, look: Look | None = None) -> Gains:
    """The grid vector that does best from this decision (the simulation and ``state`` are left as they were).

    Every candidate plays one bound from the decision's snapshot; the ``refine`` best go on from where their
    first bound left them (a snapshot each: bit for bit what playing both bounds in one go gives) for the rest of
    the horizon, holding their gains. With a ``base`` (the best fixed gains, one of the grid), the ``check`` best
    and the base then play ``tail`` more bounds with the base gains, and the best over the whole look decides: a
    choice that looks good for two bounds but sets up a fall just after loses to one that does not. A ``look``
    given is filled with every candidate's values and falls stage by stage (what a learner of risk can use)."""
    look = {} if look is None else look
    saved = sim.snapshot()
    memo = {id(sim): sim}
    taken: list[Any] = []  # snapshots to forget
    try:
        values: dict[Gains, float] = {}
        worlds: dict[Gains, _State] = {}  # each candidate's world at its next decision (snapshot in `at`)
        at: dict[Gains, Any] = {}
        for gains in grid:  # every candidate for one bound
            sim.restore(saved)
            branch = copy.deepcopy(state, dict(memo))
            values[gains], over = _run_bounds(branch, gains, 1)
            look[gains] = [(values[gains], branch.run.fallen)]
            if horizon > 1 and not over:
                at[gains], worlds[gains] = sim.snapshot(), branch
                taken.append(at[gains])
        if horizon > 1:  # the most promising go on, holding their gains, for the whole horizon
            best = sorted(values, key=values.get, reverse=True)[:refine]
            if base is not None and base in values and base not in best:
                best.append(base)
            for gains in best:
                if gains in worlds:
                    sim.restore(at.pop(gains))
                    gain, over = _run_bounds(worlds[gains], gains, horizon - 1)
                    values[gains] += gain
                    look[gains].append((values[gains], worlds[gains].run.fallen))
                    if over:
                        del worlds[gains]
                    else:
                        at[gains] = sim.snapshot()
                        taken.append(at[gains])
            values = {gains: values[gains] for gains in best}
        if base is not None and tail > 0 and base in values:  # then the base gains for a few bounds more
            finalists = list(dict.fromkeys([*sorted(values, key=values.get, reverse=True)[:check], base]))
            for gains in finalists:
                if gains in worlds and gains in at:
                    sim.restore(at[gains])
                    values[gains] += _run_bounds(worlds[gains], base, tail)[0]
                    look[gains].append((values[gains], worlds[gains].run.fallen))
            values = {gains: values[gains] for gains in finalists}
        winner = max(values, key=values.get)
        sim.restore(saved)
    finally:
        sim.forget(saved)
        for snapshot in taken:
            sim.forget(snapshot)
    return winner


def oracle_episode(sim: HopperSim, ic: InitialCondition, config: EpisodeConfig, grid: Sequence[Gains],
                   horizon: int = 2, refine: int = 8, base: Gains | None = None, tail: int = 2,
                   looks: list[Look] | None = None) -> tuple[EpisodeResult, list[Gains]]:
    """One episode with the oracle's gains at every decision; returns its result and the gains it chose (and,
    given ``looks``, appends what it saw of the candidates at each decision)."""
    run = Episode(sim, ic, config)
    controller = RaibertController(config.controller)
    tick = run.next_tick()
    chosen: list[Gains] = []
    while tick is not None:
        if tick.decision is not None:
            state = _State(run, controller, tick)
            look: Look = {}
            gains = choose(sim, state, grid, horizon, refine, base, tail, look=look)
            if looks is not None:
                looks.append(look)
            chosen.append(gains)
            controller.set_gains(gains)
            run.decide(gains)
        if tick.command is not None:
            controller.set_speed_command(tick.command)
        run.apply(controller.step(tick.observation)[0])
        tick = run.next_tick()
    return run.result(), chosen

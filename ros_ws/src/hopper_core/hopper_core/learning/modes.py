"""A schedule over told context modes, and the coordinate search that learns its gains from episodes.

Why: where a scenario's context is told (``hopper_core.task.lookahead``: a slippery patch ahead, a step in front),
the gains that pay differ between a few modes of it (docs/learning.md, ground: k_foot 0 while a patch lies
0.15-0.6 m ahead). A :class:`ModeSchedule` answers a few yes/no questions about what lies ahead (:class:`ModeTest`:
is the least of these values below a threshold?) and plays one gain vector per combination of answers, a table of
2^k rows; row 0 (every answer no) is what it plays told nothing. A test may ask about what the scheduler measures
at the liftoff too (FQI's features: the speed error, the command's speed, the attitude; on ground, falls on the
patches come three times as often at 1-1.2 m/s as at 0.6-0.8).

:func:`coordinate_search` learns the table by direct policy search on training episodes (common random numbers:
every table is scored on the same episodes, so two tables' difference is paired): mode by mode, each candidate
gain vector in place of the mode's row, keeping a change only when it raises the mean score by more than
``margin`` (a guard against keeping noise: with ~200 episodes a fall on one more or less moves the mean by ~2).
Nothing here imports PyBullet or ROS: the caller scores tables.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains, gain_bounds
from hopper_core.learning.fqi import FEATURE_NAMES, decision_features
from hopper_core.learning.qfunction import QFileError, write_npz_atomically
from hopper_core.task.lookahead import AHEAD_NAMES, LookaheadPolicy

MODES_VERSION = 1
TOLD_NAMES = (*FEATURE_NAMES, *AHEAD_NAMES)
"""What a test may ask about: FQI's features of the decision (the speed error, the command's speed, the attitude),
then the lookahead's values."""


@dataclass(frozen=True)
class ModeTest:
    """Is the least of the told values ``names`` below ``threshold`` (e.g. a friction drop ahead)? With ``above``:
    is the greatest above it (e.g. a fast command)?"""

    names: tuple[str, ...]
    threshold: float
    above: bool = False

    def __post_init__(self) -> None:
        if not self.names or any(n not in TOLD_NAMES for n in self.names):
            raise ValueError(f"ModeTest: value names from {list(TOLD_NAMES)} needed, got {self.names}")
        if not np.isfinite(self.threshold):
            raise ValueError(f"ModeTest: a finite threshold is needed, got {self.threshold!r}")

    def answer(self, told: np.ndarray) -> np.ndarray:
        """Per row of ``told`` (n, len(TOLD_NAMES)), whether the test holds."""
        values = np.atleast_2d(told)[:, [TOLD_NAMES.index(n) for n in self.names]]
        return values.max(axis=1) > self.threshold if self.above else values.min(axis=1) < self.threshold


def told_values(states: np.ndarray, commands: Sequence[float] | np.ndarray,
                ahead: Sequence[float] | np.ndarray) -> np.ndarray:
    """The :data:`TOLD_NAMES` values of decisions from their 6-D states (n, 6), speed commands (n, 2) and
    lookahead values (n, len(AHEAD_NAMES))."""
    features = decision_features(np.asarray(states, dtype=float), np.asarray(commands, dtype=float))
    return np.column_stack([features, np.atleast_2d(np.asarray(ahead, dtype=float))])


SLIPPERY = -0.3
"""The friction drop (coefficient below the ground's) that counts as a slippery patch (ground's patches: 0.8-0.9)."""
PATCH_TESTS = (ModeTest(("friction_ahead_0m",), SLIPPERY),
               ModeTest(("friction_ahead_0.15m", "friction_ahead_0.3m", "friction_ahead_0.6m"), SLIPPERY))
"""A slippery patch under the body; one 0.15-0.6 m ahead (four modes: clear, leaving it, approaching it, on it
with more ahead)."""
FAST = 0.9
"""m/s: the middle of ground's commanded speeds (0.6-1.2 m/s)."""
PATCH_SPEED_TESTS = (*PATCH_TESTS, ModeTest(("command_speed",), FAST, above=True))
"""Ground's modes: :data:`PATCH_TESTS`, each at a slow or a fast command (eight modes)."""
STEP = 0.015
"""m: a change of the ground's height ahead that counts as a step (terrain's steps are 0.02-0.06 m)."""
HEIGHTS_AHEAD = ("ground_ahead_0.15m", "ground_ahead_0.3m", "ground_ahead_0.6m")
STEP_TESTS = (ModeTest(HEIGHTS_AHEAD, STEP, above=True), ModeTest(HEIGHTS_AHEAD, -STEP))
"""Terrain's modes: a step (or a slope) up 0.15-0.6 m ahead; one down (four modes: flat, up, down, both)."""


def mode_index(tests: Sequence[ModeTest], told: np.ndarray) -> np.ndarray:
    """The table row of each decision (``told``: (n, len(TOLD_NAMES))): test i's answer is bit i."""
    answers = np.column_stack([t.answer(told) for t in tests])
    return answers.astype(int) @ (1 << np.arange(len(tests)))


class ModeSchedule(LookaheadPolicy):
    """One gain vector per context mode (``table``: (2^len(tests), 3), within the safe ranges)."""

    def __init__(self, tests: Sequence[ModeTest], table: np.ndarray) -> None:
        table = np.asarray(table, dtype=float)
        low, high = gain_bounds()
        if table.shape != (1 << len(tests), 3) or not np.all(np.isfinite(table)):
            raise ValueError(f"ModeSchedule: a finite ({1 << len(tests)}, 3) table is needed, got {table.shape}")
        if np.any(table < low) or np.any(table > high):
            raise ValueError("ModeSchedule: table gains outside the safe ranges")
        self.tests, self.table = tuple(tests), table

    def mode(self, state: np.ndarray, command: tuple[float, float], ahead: Sequence[float]) -> int:
        """The table row of one decision."""
        if len(ahead) != len(AHEAD_NAMES):
            raise ValueError(f"ModeSchedule: {len(AHEAD_NAMES)} lookahead values expected, got {len(ahead)}")
        return int(mode_index(self.tests, told_values(state, command, ahead))[0])

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float],
                     ahead: Sequence[float]) -> Gains:
        return Gains.from_array(self.table[self.mode(state, command, ahead)])

    def with_row(self, mode: int, gains: np.ndarray) -> ModeSchedule:
        table = self.table.copy()
        table[mode] = gains
        return ModeSchedule(self.tests, table)

    def __repr__(self) -> str:
        rows = "; ".join(str(Gains.from_array(r)) for r in self.table)
        return f"ModeSchedule({len(self.tests)} tests: {rows})"


@dataclass(frozen=True)
class SearchStep:
    """One row tried: the mode, its gains, the mean score difference from the table it would replace, kept or not."""

    mode: int
    gains: tuple[float, float, float]
    diff: float
    kept: bool


def coordinate_search(score: Callable[[ModeSchedule], np.ndarray], start: ModeSchedule,
                      levels: Sequence[Sequence[float]], modes: Sequence[int] | None = None, passes: int = 2,
                      margin: float = 2.0) -> tuple[ModeSchedule, list[SearchStep]]:
    """Coordinate ascent on the table: ``passes`` sweeps over ``modes`` (default: all, in order) and, in each mode,
    over the three gains, trying each of the gain's ``levels`` in the mode's row with the other two as they are.

    ``score`` gives a table's scores on the training episodes (the same episodes every call, so differences are
    paired). The best level replaces the row's value when it beats the current table by more than ``margin``
    (score units, the mean of the paired differences); ``margin`` 2 is about one fall less in 200 episodes."""
    if passes < 1 or margin < 0 or len(levels) != 3:
        raise ValueError(f"coordinate_search: passes >= 1, margin >= 0 and levels for 3 gains needed, got {passes}, "
                         f"{margin}, {len(levels)}")
    table, steps = start, []
    current = score(table)
    for _ in range(passes):
        for mode in range(len(table.table)) if modes is None else modes:
            for axis, values in enumerate(levels):
                rows = [row for row in (_with(table.table[mode], axis, v) for v in values)
                        if not np.array_equal(row, table.table[mode])]
                tried = [(row, score(table.with_row(mode, row))) for row in rows]
                diffs = [float((s - current).mean()) for _, s in tried]
                best = int(np.argmax(diffs)) if diffs else -1
                steps += [SearchStep(mode, tuple(map(float, row)), d, i == best and d > margin)
                          for i, ((row, _), d) in enumerate(zip(tried, diffs, strict=True))]
                if diffs and diffs[best] > margin:
                    table, current = table.with_row(mode, tried[best][0]), tried[best][1]
    return table, steps


def _with(row: np.ndarray, axis: int, value: float) -> np.ndarray:
    changed = row.copy()
    changed[axis] = value
    return changed


def save_modes(policy: ModeSchedule, path: Path, provenance: str = "") -> Path:
    """Write the schedule as one .npz (atomically), read by ``hopper_core.learning.fqi.load_schedule``."""
    return write_npz_atomically(Path(path), {
        "version": np.array(MODES_VERSION), "kind": np.array("modes"), "table": policy.table,
        **tests_as_arrays(policy.tests), "provenance": np.array(provenance)})


def tests_as_arrays(tests: Sequence[ModeTest]) -> dict[str, np.ndarray]:
    """The tests as arrays of a file (read back by :func:`tests_from_arrays`)."""
    return {"test_names": np.array(["|".join(t.names) for t in tests]),
            "test_threshold": np.array([t.threshold for t in tests]), "test_above": np.array([t.above for t in tests])}


def tests_from_arrays(data: dict[str, np.ndarray]) -> list[ModeTest]:
    """The tests of :func:`tests_as_arrays` (ValueError or TypeError if they are not consistent)."""
    shapes = {data[k].shape for k in ("test_names", "test_threshold", "test_above")}
    if len(shapes) != 1 or data["test_names"].ndim != 1:
        raise ValueError("one threshold and direction per test needed")
    return [ModeTest(tuple(str(n).split("|")), float(t), bool(a)) for n, t, a in
            zip(data["test_names"], data["test_threshold"], data["test_above"], strict=True)]


def modes_from_arrays(path: Path, data: dict[str, np.ndarray]) -> ModeSchedule:
    """The schedule of a file of :func:`save_modes` (QFileError naming what is wrong with it)."""
    missing = {"version", "table", "test_names", "test_threshold", "test_above"} - set(data)
    if missing:
        raise QFileError(f"{path}: not a mode schedule file (missing {', '.join(sorted(missing))})")
    if data["version"].shape != () or int(data["version"]) != MODES_VERSION:
        raise QFileError(f"{path}: mode schedule format {data['version']!r}, this code reads {MODES_VERSION}")
    try:
        return ModeSchedule(tests_from_arrays(data), data["table"])
    except (ValueError, TypeError) as exc:
        raise QFileError(f"{path}: {exc}") from None

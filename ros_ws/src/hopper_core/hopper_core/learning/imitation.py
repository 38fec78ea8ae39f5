"""A schedule that imitates a lookahead oracle (behaviour cloning, as in Ross et al. 2011's baseline).

Why: the per-bound oracle (``hopper_experiments.oracle``) picks, at every liftoff, the gains whose next bounds
score best in simulation. Its choices carry what a schedule should do bound by bound, without the noisy values of
fitted Q iteration (whose greedy max over 28 estimates picks the most overestimated one). A regression forest maps
what a scheduler measures at a liftoff (FQI's 7 features) to the gains the oracle chose there, scaled to [0, 1]
over the safe ranges; the schedule plays the forest's gains ``shrink`` of the way from the best fixed gains (1:
the forest's own; smaller: safer where the forest is unsure). The forest averages the oracle's choices among
similar states, so it plays gains between the oracle's modes: measured to pay (docs/learning.md); a classifier
that plays the most probable candidate instead was tried and won less.

Told ``ahead`` (names of :data:`~hopper_core.task.lookahead.AHEAD_NAMES`) the forest also reads those values of
what lies ahead of the decision (the speed command's next change, the ground's height and friction in front), which
the oracle sees coming and the present state does not. A schedule file keeps the names it reads, so a schedule
learned before the lookahead grew still reads the same values.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains, gain_bounds
from hopper_core.learning.fqi import (
    FEATURE_NAMES,
    SCHEDULE_VERSION,
    FlatForest,
    checked_forest,
    checked_header,
    decision_features,
    unit_gains,
)
from hopper_core.learning.qfunction import QFileError, write_npz_atomically
from hopper_core.task.lookahead import AHEAD_NAMES, COMMAND_AND_HEIGHT_NAMES, LookaheadPolicy

LOOKAHEAD_FEATURES = (*FEATURE_NAMES, *COMMAND_AND_HEIGHT_NAMES)
"""The inputs of a schedule learned with the command's change and the ground's height ahead (``speed``,
``terrain``): FQI's 7 features, then those 7 lookahead values."""


def ahead_columns(names: Sequence[str]) -> list[int]:
    """Where the named values sit among :data:`AHEAD_NAMES` (ValueError naming an unknown or repeated one)."""
    if unknown := [n for n in names if n not in AHEAD_NAMES]:
        raise ValueError(f"unknown lookahead value(s) {unknown}: the lookahead has {list(AHEAD_NAMES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"lookahead values named twice in {list(names)}")
    return [AHEAD_NAMES.index(n) for n in names]


def imitation_features(states: np.ndarray, commands: np.ndarray, ahead: np.ndarray | None = None,
                       names: Sequence[str] = COMMAND_AND_HEIGHT_NAMES) -> np.ndarray:
    """The forest's inputs for decisions: FQI's 7 features, then (with ``ahead``, (n, len(AHEAD_NAMES))) the
    ``names`` values of what lies ahead."""
    features = decision_features(states, commands)
    if ahead is None:
        return features
    return np.column_stack([features, np.atleast_2d(ahead)[:, ahead_columns(names)]])


def fit_imitation(features: np.ndarray, gains: np.ndarray, n_estimators: int = 50, min_samples_leaf: int = 20,
                  seed: int = 0) -> FlatForest:
    """The forest from decisions' features (n, 7, or 14 with the lookahead) to the gains chosen there (n, 3), in
    unit gains.

    ``min_samples_leaf`` 20: a leaf averages about one oracle episode's worth of decisions (16 bounds), which
    smooths the oracle's ties; smaller leaves follow its choices closer where there are more of them (see
    ``ImitationConfig``). ``n_estimators`` 50 keeps a decision near 0.1 ms."""
    from sklearn.ensemble import ExtraTreesRegressor

    if len(features) != len(gains) or len(features) == 0:
        raise ValueError(f"fit_imitation: {len(features)} feature rows for {len(gains)} gain rows")
    forest = ExtraTreesRegressor(n_estimators=n_estimators, min_samples_leaf=min_samples_leaf, random_state=seed)
    return FlatForest.from_sklearn(forest.fit(features, unit_gains(gains)))


class ImitationSchedule(LookaheadPolicy):
    """The imitated gains at each decision, ``shrink`` of the way from the ``best`` fixed gains; told ``ahead``
    (lookahead value names) the forest reads those too (told nothing, it assumes nothing changes: no command
    change, uniform flat ground)."""

    def __init__(self, forest: FlatForest, best: Gains, shrink: float = 1.0, ahead: Sequence[str] = ()) -> None:
        if not 0.0 <= shrink <= 1.0:
            raise ValueError(f"ImitationSchedule: shrink must be in [0, 1], got {shrink!r}")
        ahead_columns(ahead)
        self.forest, self.best, self.shrink, self.ahead = forest, best, shrink, tuple(ahead)
        self.low, self.high = gain_bounds()

    @property
    def lookahead(self) -> bool:
        return bool(self.ahead)

    @property
    def feature_names(self) -> tuple[str, ...]:
        return (*FEATURE_NAMES, *self.ahead)

    def gains_for(self, features: np.ndarray) -> np.ndarray:
        """The schedule's gains (n, 3) for decisions' features (n, len(feature_names))."""
        imitated = self.low + self.forest.predict(np.atleast_2d(features)) * (self.high - self.low)
        gains = self.best.as_array() + self.shrink * (imitated - self.best.as_array())
        return np.clip(gains, self.low, self.high)

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float],
                     ahead: Sequence[float]) -> Gains:
        if self.lookahead and len(ahead) != len(AHEAD_NAMES):
            raise ValueError(f"ImitationSchedule: {len(AHEAD_NAMES)} lookahead values expected, got {len(ahead)}")
        features = imitation_features(state, np.array(command), np.array(ahead) if self.lookahead else None,
                                      self.ahead)
        return Gains.from_array(self.gains_for(features)[0])

    def __repr__(self) -> str:
        ahead = f", looking ahead at {len(self.ahead)} values" if self.lookahead else ""
        return (f"ImitationSchedule({len(self.forest.roots)} trees, best fixed {self.best}, shrink {self.shrink:g}"
                f"{ahead})")


def save_imitation(policy: ImitationSchedule, path: Path, provenance: str = "") -> Path:
    """Write the schedule as one .npz of arrays (atomically), read by ``load_schedule``; refuses non-finite values."""
    forest = policy.forest.arrays()
    bad = [k for k, v in {**forest, "best": policy.best.as_array()}.items() if not np.all(np.isfinite(v))]
    if bad:
        raise QFileError(f"{path}: refusing to save a schedule with non-finite {', '.join(bad)}")
    return write_npz_atomically(Path(path), {
        "version": np.array(SCHEDULE_VERSION), "kind": np.array("imitation"), **forest,
        "best": policy.best.as_array(), "shrink": np.array(policy.shrink),
        "feature_names": np.array(policy.feature_names),
        "provenance": np.array(provenance)})


def imitation_from_arrays(path: Path, data: dict[str, np.ndarray]) -> ImitationSchedule:
    """The schedule of a file of :func:`save_imitation` (QFileError naming what is wrong with it)."""
    names = tuple(data["feature_names"].tolist()) if "feature_names" in data else ()
    ahead = names[len(FEATURE_NAMES):]
    known = names[:len(FEATURE_NAMES)] == FEATURE_NAMES and all(n in AHEAD_NAMES for n in ahead) \
        and len(set(ahead)) == len(ahead)
    checked_header(path, data, {"best", "shrink"}, names=(names,) if known else (FEATURE_NAMES, LOOKAHEAD_FEATURES))
    best, shrink = data["best"], data["shrink"]
    low, high = gain_bounds()
    if best.shape != (3,) or shrink.shape != () or not np.all(np.isfinite(best)) or not np.isfinite(shrink):
        raise QFileError(f"{path}: inconsistent or non-finite best gains {best!r} / shrink {shrink!r}")
    if np.any(best < low) or np.any(best > high) or not 0.0 <= float(shrink) <= 1.0:
        raise QFileError(f"{path}: best gains outside the safe ranges or shrink outside [0, 1]")
    forest = checked_forest(path, data, len(names), outputs=3)
    return ImitationSchedule(forest, Gains.from_array(best.astype(float)), float(shrink), ahead)

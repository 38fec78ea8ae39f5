"""Tree-based fitted Q iteration over a designed candidate set (Ernst, Geurts and Wehenkel 2005).

Q(s, a) is an ensemble of extremely randomised trees over the features of the decision and the candidate's gains
(scaled to [0, 1] over the safe ranges). Each iteration refits every target at once,

    y = r + gamma^n max_a' Q(s', a')      for a bound of n reward steps that did not end in a fall,
    y = r                                 for a bound that ended in one (the rest of the episode is lost),

with ``gamma`` per 10 ms reward step, so a long bound is discounted as much as the steps it takes (a per-decision
discount with a bound-summed reward prefers long bounds). The last bound of an episode that ran to its end has no
next decision and is left out, as in :mod:`hopper_core.learning.batch`.

The features are what a scheduler measures at a liftoff, with the operating point in them: the speed error
(v - v_cmd along x and y, m/s), the commanded speed, body pitch and roll, hip pitch and roll (rad). A scenario's
context the robot is not told (a push, a payload, a slippery patch) shows in them only through its effect.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains, gain_bounds
from hopper_core.control.policy import GainsPolicy
from hopper_core.learning.qfunction import QFileError, read_npz, write_npz_atomically
from hopper_core.task.episode import EpisodeResult

FEATURE_NAMES = ("speed_error_x", "speed_error_y", "command_speed", "pitch", "roll", "hip_pitch", "hip_roll")


def decision_features(states: np.ndarray, commands: np.ndarray) -> np.ndarray:
    """Features (n, 7) of decisions from their 6-D states (n, 6) and speed commands (n, 2)."""
    states, commands = np.atleast_2d(states), np.atleast_2d(commands)
    error = states[:, :2] - commands
    return np.column_stack([error, np.hypot(commands[:, 0], commands[:, 1]), states[:, 2:6]])


def unit_gains(gains: np.ndarray) -> np.ndarray:
    """Gains (.., 3) scaled to [0, 1] over the safe ranges."""
    low, high = gain_bounds()
    return (np.asarray(gains, dtype=float) - low) / (high - low)


@dataclass(frozen=True)
class Transitions:
    """Bounds as semi-MDP transitions, in features."""

    features: np.ndarray  # (M, 7)
    actions: np.ndarray  # (M, 3) the gains used
    rewards: np.ndarray  # (M,) the bound's summed reward
    steps: np.ndarray  # (M,) its reward steps
    next_features: np.ndarray  # (M, 7) at the next decision (zeros after a fall)
    fell: np.ndarray  # (M,) bool

    def __len__(self) -> int:
        return len(self.rewards)


def transitions(results: Sequence[EpisodeResult]) -> Transitions:
    """Every bound of these episodes that has a next decision or ended in a fall."""
    rows = []
    for result in results:
        bounds = result.bounds
        for b, nxt in zip(bounds, [*bounds[1:], None], strict=True):
            if b.fallen or nxt is not None:
                after = np.zeros(7) if nxt is None else decision_features(nxt.state, np.array(nxt.command))[0]
                rows.append((decision_features(b.state, np.array(b.command))[0], b.gains.as_array(), b.reward,
                             b.steps, after, b.fallen))
    if not rows:
        raise ValueError("no usable transitions in these episodes")
    f, a, r, n, f2, fell = (np.array(c) for c in zip(*rows, strict=True))
    return Transitions(f.astype(float), a.astype(float), r.astype(float), n.astype(float), f2.astype(float),
                       fell.astype(bool))


@dataclass(frozen=True)
class FlatForest:
    """A fitted regression forest as plain arrays: every tree's nodes in one table, traversed for all rows and
    trees at once. Predicts what scikit-learn's forest predicts in a fraction of its per-call overhead (a
    decision must take well under 1 ms) and saves as arrays, with no pickled estimator. A forest of several
    outputs keeps a row of values per node and predicts a row per input."""

    feature: np.ndarray  # (N,) int: the input a node splits on (0 at a leaf)
    threshold: np.ndarray  # (N,) go left when the input is <= this
    left: np.ndarray  # (N,) int: child indices; a leaf points to itself
    right: np.ndarray  # (N,) int
    value: np.ndarray  # (N,) the node's mean target, (N, k) for k outputs
    roots: np.ndarray  # (T,) int: each tree's first node
    depth: int  # the deepest tree's depth: that many steps reach every leaf

    @classmethod
    def from_sklearn(cls, forest) -> FlatForest:
        parts, offset, roots, depth = [], 0, [], 0
        for estimator in forest.estimators_:
            t = estimator.tree_
            leaf = t.children_left < 0
            own = np.arange(t.node_count) + offset
            parts.append((np.where(leaf, 0, t.feature), t.threshold, np.where(leaf, own, t.children_left + offset),
                          np.where(leaf, own, t.children_right + offset),
                          t.value[:, 0, 0] if t.n_outputs == 1 else t.value[:, :, 0]))
            roots.append(offset)
            offset += t.node_count
            depth = max(depth, int(t.max_depth))
        feature, threshold, left, right, value = (np.concatenate(c) for c in zip(*parts, strict=True))
        return cls(feature.astype(np.int64), threshold.astype(float), left.astype(np.int64), right.astype(np.int64),
                   value.astype(float), np.array(roots, dtype=np.int64), depth)

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """The forest's mean prediction for each row of ``inputs`` (n, d): (n,), or (n, k) for k outputs."""
        rows = np.arange(len(inputs))[:, None]
        node = np.broadcast_to(self.roots, (len(inputs), len(self.roots)))
        for _ in range(self.depth):
            go_left = inputs[rows, self.feature[node]] <= self.threshold[node]
            node = np.where(go_left, self.left[node], self.right[node])
        return self.value[node].mean(axis=1)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"feature": self.feature, "threshold": self.threshold, "left": self.left, "right": self.right,
                "value": self.value, "roots": self.roots, "depth": np.array(self.depth)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> FlatForest:
        return cls(**{k: np.asarray(arrays[k]) for k in ("feature", "threshold", "left", "right", "value", "roots")},
                   depth=int(arrays["depth"]))


@dataclass
class TreeFQI:
    """Q over (features, candidate gains) by extra-trees regression, refitted ``iterations`` times."""

    candidates: np.ndarray  # (C, 3) the gains it chooses among
    gamma: float = 0.995  # per 10 ms reward step (a horizon of about 2 s, four bounds)
    iterations: int = 25  # enough for the horizon: gamma^(25 bounds of ~50 steps) is nil
    n_estimators: int = 30
    min_samples_leaf: int = 10
    seed: int = 0
    _model: FlatForest | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.n_estimators < 1 or self.min_samples_leaf < 1:
            raise ValueError("TreeFQI: iterations, n_estimators and min_samples_leaf must be >= 1")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"TreeFQI: gamma must be in [0, 1], got {self.gamma!r}")

    def _inputs(self, features: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.column_stack([features, unit_gains(actions)])

    def q_values(self, features: np.ndarray) -> np.ndarray:
        """Q of every candidate at each of these decisions, (n, C)."""
        if self._model is None:
            raise RuntimeError("fit() first")
        features = np.atleast_2d(features)
        n, c = len(features), len(self.candidates)
        rows = self._inputs(np.repeat(features, c, axis=0), np.tile(self.candidates, (n, 1)))
        return self._model.predict(rows).reshape(n, c)

    def fit(self, data: Transitions) -> TreeFQI:
        from sklearn.ensemble import ExtraTreesRegressor

        inputs = self._inputs(data.features, data.actions)
        discount = np.where(data.fell, 0.0, self.gamma ** data.steps)
        n, c = len(data), len(self.candidates)
        next_inputs = self._inputs(np.repeat(data.next_features, c, axis=0), np.tile(self.candidates, (n, 1)))
        targets = data.rewards.copy()
        for _ in range(self.iterations):
            # the bulk predictions of the fit by scikit-learn's compiled trees; the flat copy (the same values)
            # serves the decisions one at a time, where scikit-learn's per-call overhead is what costs
            model = ExtraTreesRegressor(n_estimators=self.n_estimators, min_samples_leaf=self.min_samples_leaf,
                                        random_state=self.seed).fit(inputs, targets)
            targets = data.rewards + discount * model.predict(next_inputs).reshape(n, c).max(axis=1)
        self._model = FlatForest.from_sklearn(model)
        return self


def greedy_over_baseline(values: np.ndarray, baseline: int, margin: float) -> int:
    """The candidate of highest Q, unless it beats the baseline's Q by no more than ``margin``: then the baseline.

    Q is estimated from few, noisy returns, and the max over many candidates is biased upwards; a change from gains
    known to work must be worth more than that noise (safe policy improvement against a baseline, as in SPIBB,
    Laroche et al. 2019, here in its simplest form)."""
    best = int(np.argmax(values))
    return best if values[best] - values[baseline] > margin else baseline


class GreedyFQIPolicy(GainsPolicy):
    """The candidate with the highest Q at each decision; with a ``baseline`` candidate, only where it beats the
    baseline by more than ``margin`` (in return units)."""

    def __init__(self, q: TreeFQI, baseline: int | None = None, margin: float = 0.0) -> None:
        self.q, self.baseline, self.margin = q, baseline, margin
        self.last_values: np.ndarray | None = None  # Q of every candidate at the last decision (for a display)
        self.last_index = -1

    @property
    def candidate_array(self) -> np.ndarray:
        return self.q.candidates

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.choose_at(state, bound, (0.0, 0.0))

    def choose_at(self, state: np.ndarray, bound: int, command: tuple[float, float]) -> Gains:
        values = self.q.q_values(decision_features(state, np.array(command)))[0]
        pick = int(np.argmax(values)) if self.baseline is None else greedy_over_baseline(values, self.baseline,
                                                                                          self.margin)
        self.last_values, self.last_index = values, pick
        return Gains.from_array(self.q.candidates[pick])

    def __repr__(self) -> str:
        return (f"GreedyFQIPolicy({len(self.q.candidates)} candidates, baseline "
                f"{None if self.baseline is None else Gains.from_array(self.q.candidates[self.baseline])}, "
                f"margin {self.margin:g})")


class ExplorePolicy(GainsPolicy):
    """Data collection: the ``base`` gains, and with probability ``epsilon`` a uniformly drawn candidate instead,
    seeded by (seed, episode)."""

    def __init__(self, candidates: np.ndarray, base: Gains, epsilon: float = 0.5, seed: int = 0) -> None:
        self.candidates, self.base, self.epsilon, self.seed = np.asarray(candidates), base, epsilon, seed
        self.rng = np.random.default_rng(seed)

    def begin_episode(self, episode: int) -> None:
        self.rng = np.random.default_rng([self.seed, episode])

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        if self.rng.random() < self.epsilon:
            return Gains.from_array(self.candidates[self.rng.integers(len(self.candidates))])
        return self.base


# --- a learned schedule as a file (shipped with the demo, loaded by the scheduler node) ---
SCHEDULE_VERSION = 1
FOREST_KEYS = ("feature", "threshold", "left", "right", "value", "roots", "depth")


def save_schedule(policy: GreedyFQIPolicy, path: Path, provenance: str = "") -> Path:
    """Write a greedy FQI schedule as one .npz of arrays (atomically); refuses non-finite values (QFileError)."""
    q = policy.q
    if q._model is None:
        raise ValueError("save_schedule: the Q-function is not fitted")
    forest = q._model.arrays()
    bad = [k for k, v in {**forest, "candidates": q.candidates}.items() if not np.all(np.isfinite(v))]
    if bad or not np.isfinite(policy.margin):
        raise QFileError(f"{path}: refusing to save a schedule with non-finite {', '.join(bad or ['margin'])}")
    return write_npz_atomically(Path(path), {
        "version": np.array(SCHEDULE_VERSION), **forest, "candidates": q.candidates, "gamma": np.array(q.gamma),
        "baseline": np.array(-1 if policy.baseline is None else policy.baseline), "margin": np.array(policy.margin),
        "feature_names": np.array(FEATURE_NAMES), "provenance": np.array(provenance)})


def checked_forest(path: Path, data: dict[str, np.ndarray], inputs: int, outputs: int = 1) -> FlatForest:
    """The forest of a schedule file, after checking that its arrays make a forest of ``inputs`` inputs and
    ``outputs`` outputs with finite values (QFileError naming the file otherwise)."""
    n = len(data["value"])
    consistent = (all(data[k].shape == (n,) for k in ("feature", "threshold", "left", "right"))
                  and data["value"].shape == ((n,) if outputs == 1 else (n, outputs))
                  and data["roots"].ndim == 1 and len(data["roots"]) > 0 and n > 0
                  and all(np.issubdtype(data[k].dtype, np.integer) for k in ("feature", "left", "right", "roots"))
                  and data["depth"].shape == () and int(data["depth"]) >= 0
                  and all(np.all((data[k] >= 0) & (data[k] < n)) for k in ("left", "right", "roots"))
                  and np.all((data["feature"] >= 0) & (data["feature"] < inputs)))
    if not consistent:
        raise QFileError(f"{path}: inconsistent forest arrays (nodes {n}, values {data['value'].shape})")
    if not all(np.all(np.isfinite(data[k])) for k in ("threshold", "value")):
        raise QFileError(f"{path}: non-finite values")
    return FlatForest.from_arrays({k: data[k] for k in FOREST_KEYS})


def checked_header(path: Path, data: dict[str, np.ndarray], needed: set[str],
                   names: tuple[tuple[str, ...], ...] = (FEATURE_NAMES,)) -> None:
    """QFileError unless the file has ``needed``, this code's format version and one of its feature ``names``."""
    missing = {"version", *FOREST_KEYS, "feature_names", *needed} - set(data)
    if missing:
        raise QFileError(f"{path}: not a schedule file (missing {', '.join(sorted(missing))})")
    if data["version"].shape != () or int(data["version"]) != SCHEDULE_VERSION:
        raise QFileError(f"{path}: schedule format {data['version']!r}, this code reads {SCHEDULE_VERSION}")
    if tuple(data["feature_names"].tolist()) not in names:
        raise QFileError(f"{path}: made for features {data['feature_names'].tolist()}, this code has "
                         f"{' or '.join(map(str, names))}")


def load_schedule(path: Path) -> GainsPolicy:
    """Read a file of :func:`save_schedule` (a greedy FQI schedule) or of
    :func:`~hopper_core.learning.imitation.save_imitation` (an oracle's imitation) or of
    :func:`~hopper_core.learning.modes.save_modes` (a schedule over told context modes); raises QFileError naming what
    is wrong with it."""
    path = Path(path)
    data = read_npz(path, "schedule")
    if "kind" in data and str(data["kind"]) == "imitation":
        from hopper_core.learning.imitation import imitation_from_arrays

        return imitation_from_arrays(path, data)
    if "kind" in data and str(data["kind"]) == "modes":
        from hopper_core.learning.modes import modes_from_arrays

        return modes_from_arrays(path, data)
    checked_header(path, data, {"candidates", "baseline", "margin"})
    candidates = data["candidates"]
    if not (candidates.ndim == 2 and candidates.shape[1] == 3 and len(candidates) > 0
            and -1 <= int(data["baseline"]) < len(candidates)):
        raise QFileError(f"{path}: inconsistent arrays (candidates {candidates.shape}, baseline {data['baseline']})")
    if not all(np.all(np.isfinite(data[k])) for k in ("candidates", "margin")):
        raise QFileError(f"{path}: non-finite values")
    low, high = gain_bounds()
    if np.any(candidates < low) or np.any(candidates > high):
        raise QFileError(f"{path}: candidate gains outside the safe ranges")
    q = TreeFQI(candidates.astype(float), gamma=float(data.get("gamma", 0.995)))
    q._model = checked_forest(path, data, len(FEATURE_NAMES) + 3)
    baseline = int(data["baseline"])
    return GreedyFQIPolicy(q, None if baseline < 0 else baseline, float(data["margin"]))

"""Online epsilon-greedy SARSA / Q-learning of the controller gains, one decision per bound (a semi-MDP step).

At every decision (release, then every liftoff) the learner sees the state s' and completes the transition
of the bound that just closed, (s, a, r = the bound's reward, tau = its 10 ms reward steps, s'):

    SARSA (default)  a' = epsilon-greedy(Q(s', .));  target = r + discount * Q(s', a')   then update Q(s, a)
    Q-learning       target = r + discount * max_a Q(s', a);  update Q(s, a);  then a' = epsilon-greedy(Q(s', .))
    discount         gamma per decision (the report), or gamma^tau (``per_step_discount``)
    a fall           terminal: target = r (nothing follows)
    cut off at 5 s   not fallen, not complete: not learned from (no next decision to bootstrap from)

``a'`` is drawn over the candidate gains of the Q-function (uniformly with probability epsilon, else the
argmax with random tie-breaks); epsilon = max(epsilon_min, epsilon * epsilon_decay^k) in the k-th episode
since learning began.

Starting point: a given :class:`~hopper_core.learning.qfunction.RBFQFunction` (batch-trained, from a file, or a
checkpoint), or from scratch: ``warmup_bounds`` transitions with random gains around the hand-tuned ones
(``warmup_scale``: per gain, N(0, scale^2) around (0.08, 30, 0.1), clipped to the safe ranges; the default
(0.04, 6, 0.15) is about half the plateau of good fixed gains of the sweep in docs/robot.md: k_foot 0.03-0.15
score alike, kp_att 50 already falls 50% of the time, kd_att 0.1 and 0.5 cannot be told apart), then the
scaler and K-means centres are fitted on the warm-up (state, gains) pairs, Q_i = 0, and the warm-up
transitions are replayed once in order before the first epsilon-greedy decision.

The fit is triggered *after* a decision's gains are chosen (:meth:`OnlineLearner.decide`, then
:meth:`OnlineLearner.fit_warmup` when :attr:`OnlineLearner.fit_due`), so a ROS node can publish the gains
first and fit while the bound runs; :meth:`OnlineLearner.choose` (the :class:`GainsPolicy` hook) does both,
in the same order, so an in-process run and the graph learn the same thing.

Defaults: SARSA, ``kernel_norm = "partition"``, the report's kernel-weighted rule, alpha = 10, step cap 1.
With partition kernels (sum_i k_i = 1) Q(s, a) is a weighted average of the Q_i and each Q_i moves alpha k_i of
its gap to the target: while every alpha k_i <= 1 that is a contraction (an averager) that bootstraps with the
full gamma. k_i is about 1/N with the report's wide kernels, so alpha <= 1 barely moves Q; :func:`capped_alpha`
keeps every step <= 1 whatever the data. docs/learning.md has the measured comparison of the settings and the
command that makes it (``tools/online_settings.py``).

Nothing here imports ROS. The learner is sequential state: run its episodes one after another
(``run_episode``, or ``evaluation.run_episodes`` with ``workers=1``), never in worker processes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import get_args

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import BoundRecord, GainsPolicy
from hopper_core.learning.qfunction import (
    KERNEL_NORMS,
    UPDATE_RULES,
    Algorithm,
    KernelNorm,
    QFileError,
    RBFQFunction,
    UpdateRule,
    apply_rule,
    q_learning_target,
    sarsa_target,
    semi_mdp_discount,
)

ALGORITHMS: tuple[Algorithm, ...] = get_args(Algorithm)
SETTINGS_PREFIX = "online_"


class LearnerDivergedError(FloatingPointError):
    """An update would have made the Q-function non-finite; it was not applied (the message says what to change)."""

"""Keys of the learner's state in :attr:`RBFQFunction.settings` (other keys, e.g. a batch run's, are kept)."""


# --- the math, one function each ---
def epsilon_at(k: int, epsilon: float = 0.2, decay: float = 0.99, floor: float = 0.02) -> float:
    """Exploration rate of the k-th learning episode: max(floor, epsilon * decay^k)."""
    return max(floor, epsilon * decay**k)


def argmax_random_ties(values: np.ndarray, rng: np.random.Generator) -> int:
    """Index of the largest value; ties broken uniformly at random (an all-zero Q must not always pick 0)."""
    best = np.flatnonzero(values == np.max(values))
    return int(best[0]) if len(best) == 1 else int(rng.choice(best))


def epsilon_greedy(values: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """With probability epsilon a uniformly random index, else the greedy one."""
    if rng.random() < epsilon:
        return int(rng.integers(len(values)))
    return argmax_random_ties(values, rng)


def warmup_gains(rng: np.random.Generator, center: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """center + scale * N(0, 1) per gain, clipped to the safe ranges."""
    low, high = gain_bounds()
    return np.clip(center + scale * rng.standard_normal(len(center)), low, high)


@dataclass(frozen=True)
class Transition:
    """One bound as a semi-MDP step; ``next_state``/``next_action`` are unused when ``terminal``."""

    state: np.ndarray
    action: np.ndarray
    reward: float
    steps: int
    next_state: np.ndarray
    next_action: np.ndarray
    terminal: bool


def td_target(q: RBFQFunction, t: Transition, algorithm: Algorithm = "sarsa", gamma: float = 0.9,
              per_step_discount: bool = False) -> float:
    """The bootstrapped target of one transition under the current Q (see the module docstring)."""
    discount = semi_mdp_discount(gamma, t.steps, per_step_discount)
    if algorithm == "sarsa":
        q_next = 0.0 if t.terminal else float(q.values(t.next_state, t.next_action[None, :])[0])
        return sarsa_target(t.reward, discount, q_next, t.terminal)
    if algorithm == "q_learning":
        q_next_values = np.zeros(1) if t.terminal else q.values(t.next_state)
        return q_learning_target(t.reward, discount, q_next_values, t.terminal)
    raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")


def effective_step(k: np.ndarray, rule: UpdateRule = "kernel_weighted") -> float:
    """How far one update moves per unit of alpha: max_i k_i for the report's rule (each Q_i moves a fraction
    alpha k_i of its gap), |k|^2 for the semi-gradient rule (Q(s, a) moves a fraction alpha |k|^2)."""
    return float(np.max(k)) if rule == "kernel_weighted" else float(k @ k)


def capped_alpha(alpha: float, k: np.ndarray, rule: UpdateRule = "kernel_weighted", step_cap: float = 1.0) -> float:
    """min(alpha, step_cap / effective step): with step_cap <= 1 no update overshoots its target, so the
    report's rule stays an averager (a contraction) and the semi-gradient rule stays stable, for any alpha."""
    step = effective_step(k, rule)
    return alpha if step_cap <= 0 or alpha * step <= step_cap else step_cap / step


def td_update(q: RBFQFunction, t: Transition, alpha: float = 10.0, rule: UpdateRule = "kernel_weighted",
              algorithm: Algorithm = "sarsa", gamma: float = 0.9, per_step_discount: bool = False,
              step_cap: float = 1.0) -> tuple[float, bool]:
    """One online step of Q at (s, a) toward its target, with the step capped (:func:`capped_alpha`).

    Returns the TD error target - Q(s, a) before the step, and whether the cap lowered alpha.
    """
    target = td_target(q, t, algorithm, gamma, per_step_discount)
    k = q.features(t.state, t.action)[0]
    step = capped_alpha(alpha, k, rule, step_cap)
    error = target - float(k @ q.weights)
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below, as a divergence
        weights = apply_rule(rule, q.weights, k, target, step)
    if not (math.isfinite(error) and np.all(np.isfinite(weights))):  # checked before anything is changed
        largest = float(np.max(np.abs(q.weights)))
        raise LearnerDivergedError(f"the Q-function diverged (TD error {error!r}, max |Q_i| {largest:.3g} before the "
                                   f"update); lower alpha, keep step_cap > 0 or change rule/kernel_norm (now {rule}, "
                                   f"{q.kernel_norm}, alpha {alpha}, step_cap {step_cap})")
    q.weights = weights
    return error, step < alpha


def q_digest(q: RBFQFunction) -> str:
    """A short fingerprint of the Q_i (to show in a log that a restart resumed the very same values)."""
    return hashlib.sha256(np.ascontiguousarray(q.weights, dtype="<f8").tobytes()).hexdigest()[:16]


# --- configuration and statistics ---
def learning_paths_problem(checkpoint_path: str, initial_q_file: str) -> str | None:
    """Why the learner's file paths cannot work, or None; checked at start so a typo fails in one line
    instead of hours later when the first checkpoint is due. Empty means unused."""
    try:
        return _paths_problem(checkpoint_path, initial_q_file)
    except OSError as exc:  # e.g. a parent directory this user may not read
        return f"cannot check checkpoint_path {checkpoint_path!r} / initial_q_file {initial_q_file!r}: {exc}"


def _paths_problem(checkpoint_path: str, initial_q_file: str) -> str | None:
    if initial_q_file:
        initial = Path(initial_q_file).expanduser()
        if not initial.is_file():
            return f"initial_q_file {initial_q_file!r} is not an existing file"
    if not checkpoint_path:
        return None
    checkpoint = Path(checkpoint_path).expanduser()
    if checkpoint.suffix != ".npz":
        return f"checkpoint_path {checkpoint_path!r} must end in .npz"
    if checkpoint.exists() and not checkpoint.is_file():
        return f"checkpoint_path {checkpoint_path!r} exists and is not a regular file"
    if initial_q_file and checkpoint.exists() and checkpoint.samefile(Path(initial_q_file).expanduser()):
        return "checkpoint_path and initial_q_file are the same file: a checkpoint would overwrite the initial Q"
    ancestor = checkpoint.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        return f"checkpoint_path {checkpoint_path!r}: cannot write in {str(ancestor)!r}"
    return None


def move_aside(path: Path) -> Path:
    """Rename an unusable file to ``<path>.corrupt-<local time>`` (never over an existing file)."""
    stem = f"{path}.corrupt-{time.strftime('%Y%m%d-%H%M%S')}"
    aside, n = Path(stem), 1
    while aside.exists():
        aside, n = Path(f"{stem}-{n}"), n + 1
    path.rename(aside)
    return aside


@dataclass(frozen=True)
class LearnerConfig:
    """Every hyperparameter of the online learner, with the defaults chosen for it (module docstring)."""

    algorithm: Algorithm = "sarsa"  # sarsa (on-policy, the report's advice for online use) | q_learning
    alpha: float = 10.0  # step size; each Q_i moves alpha * k_i of its gap (k_i ~ 1/N with partition kernels)
    step_cap: float = 1.0  # largest effective step alpha * max_i k_i (or alpha |k|^2); <= 0: no cap
    gamma: float = 0.9  # the report's discount
    per_step_discount: bool = False  # False: gamma per decision (the report); True: gamma^tau over tau steps
    rule: UpdateRule = "kernel_weighted"  # the report's rule; or semi_gradient
    kernel_norm: KernelNorm = "partition"  # kernel scaling of a Q-function fitted here (a given Q keeps its own)
    n_kernels: int = 200  # the report's N, for a fit after warm-up
    sigma2: float = 25.0  # the report's kernel variance (standardised units), for a fit after warm-up
    epsilon: float = 0.2  # exploration rate of the first learning episode
    epsilon_decay: float = 0.99  # per episode
    epsilon_min: float = 0.02  # floor: keep adapting (the report's point: wear changes the best gains)
    warmup_bounds: int = 300  # warm-up transitions before the fit (>= n_kernels: K-means needs the samples)
    warmup_scale: tuple[float, float, float] = (0.04, 6.0, 0.15)  # sd of the warm-up noise per gain
    seed: int = 0  # one numpy Generator for warm-up noise, exploration and tie-breaks

    def __post_init__(self) -> None:
        problems = []
        if self.algorithm not in ALGORITHMS:
            problems.append(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.rule not in UPDATE_RULES:
            problems.append(f"rule must be one of {UPDATE_RULES}, got {self.rule!r}")
        if self.kernel_norm not in KERNEL_NORMS:
            problems.append(f"kernel_norm must be one of {KERNEL_NORMS}, got {self.kernel_norm!r}")
        bounds = (("alpha", 0.0, math.inf), ("step_cap", -math.inf, math.inf), ("gamma", 0.0, 1.0),
                  ("epsilon", 0.0, 1.0), ("epsilon_decay", 0.0, 1.0), ("epsilon_min", 0.0, 1.0))
        for name, low, high in bounds:
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                problems.append(f"{name} must be in [{low}, {high}], got {value!r}")
        if not self.sigma2 > 0:
            problems.append(f"sigma2 must be > 0, got {self.sigma2!r}")
        if self.n_kernels < 1 or self.warmup_bounds < self.n_kernels:
            problems.append(f"need 1 <= n_kernels <= warmup_bounds, got {self.n_kernels} and {self.warmup_bounds}")
        if len(self.warmup_scale) != 3 or not all(math.isfinite(s) and s >= 0 for s in self.warmup_scale):
            problems.append(f"warmup_scale must be 3 finite values >= 0, got {self.warmup_scale!r}")
        if problems:
            raise ValueError("; ".join(problems))

    def to_settings(self) -> dict[str, str | float]:
        """As :attr:`RBFQFunction.settings` entries (prefixed)."""
        out: dict[str, str | float] = {}
        for key, value in asdict(self).items():
            if isinstance(value, bool):
                value = str(value).lower()
            elif isinstance(value, tuple | list):
                value = ",".join(repr(float(v)) for v in value)
            out[SETTINGS_PREFIX + key] = value
        return out

    @classmethod
    def from_settings(cls, settings: dict[str, str | float], base: LearnerConfig | None = None) -> LearnerConfig:
        """The config saved by :meth:`to_settings` (values come back as strings); missing keys from ``base``."""
        values = asdict(base if base is not None else cls())
        for f in fields(cls):
            raw = settings.get(SETTINGS_PREFIX + f.name)
            if raw is None:
                continue
            raw = str(raw)
            default = values[f.name]
            if isinstance(default, bool):
                values[f.name] = raw == "true"
            elif isinstance(default, int):
                values[f.name] = int(float(raw))
            elif isinstance(default, float):
                values[f.name] = float(raw)
            elif isinstance(default, tuple):
                values[f.name] = tuple(float(v) for v in raw.split(","))
            else:
                values[f.name] = raw
        return cls(**values)


@dataclass(frozen=True)
class EpisodeStats:
    """What one episode earned and how learning went in it."""

    episode: int  # the index the driver gave begin_episode (the sim's episode number in the graph)
    episodes_seen: int  # the learner's own count, kept across checkpoints
    total_reward: float  # the episode's return (sum of its bound rewards)
    fallen: bool
    bounds: int  # bounds that ended in the episode
    epsilon: float  # exploration rate in force in the episode (1.0 while warming up: all random)
    mean_abs_td_error: float  # mean |target - Q(s, a)| of this episode's online updates (NaN if none)
    updates: int  # online updates in this episode (the warm-up replay counts in total_updates only)
    total_updates: int
    warming_up: bool


@dataclass
class _Pending:
    """The open bound: the decision (s, a) and, once the bound has closed, its reward and steps."""

    state: np.ndarray
    action: np.ndarray
    reward: float = 0.0
    steps: int = 0
    closed: bool = False


# --- the learner ---
class OnlineLearner(GainsPolicy):
    """Epsilon-greedy SARSA / Q-learning over the candidate gains of an RBF Q-function, one step per bound.

    As a :class:`GainsPolicy` it learns inside ``run_episode`` (``begin_episode``, ``choose``, ``end_bound``).
    A ROS node drives the same methods from messages: :meth:`observe_bound` (what the closed bound earned),
    :meth:`decide` (gains for the bound starting now), :meth:`fit_warmup` when :attr:`fit_due`.
    """

    def __init__(self, config: LearnerConfig | None = None, q: RBFQFunction | None = None) -> None:
        self.config = config if config is not None else LearnerConfig()
        self.q = q
        self.rng = np.random.default_rng(self.config.seed)
        self.episode = -1
        self.episodes_seen = 0  # episodes begun
        self.learning_episodes = 0  # episodes ended since learning began: the k of epsilon_at
        self.decisions = 0
        self.total_updates = 0
        self.capped_updates = 0  # updates whose alpha the step cap lowered
        self.warmup: list[Transition] = []
        self.warmup_pairs: list[np.ndarray] = []  # every warm-up (state, gains), for the scaler and K-means
        self.history: list[EpisodeStats] = []
        self.replay_mean_abs_td_error = math.nan
        self.last_values: np.ndarray | None = None  # Q of every candidate at the last decision (None: warm-up)
        self.last_index = -1  # the candidate chosen then
        self._pending: _Pending | None = None
        self._reset_episode_stats()

    def __repr__(self) -> str:
        c = self.config
        start = "warming up" if self.q is None else f"{self.q.n_kernels} kernels ({self.q.kernel_norm})"
        return f"OnlineLearner({c.algorithm}, alpha {c.alpha}, gamma {c.gamma}, {c.rule}, {start})"

    # -- state --
    @property
    def warming_up(self) -> bool:
        return self.q is None

    @property
    def epsilon(self) -> float:
        """Exploration rate now (1.0 while warming up: every warm-up action is random)."""
        c = self.config
        return 1.0 if self.warming_up else epsilon_at(self.learning_episodes, c.epsilon, c.epsilon_decay,
                                                      c.epsilon_min)

    @property
    def fit_due(self) -> bool:
        """Warm-up is over: :meth:`fit_warmup` should run (after the current decision's gains are out)."""
        return self.warming_up and len(self.warmup) >= self.config.warmup_bounds

    # -- GainsPolicy hooks --
    def begin_episode(self, episode: int) -> None:
        """A new episode: an open bound of the previous one (no end seen) is dropped, not learned from."""
        if self._pending is not None or self._bounds:
            self._end_episode(fallen=False)
        self._pending = None
        self.episode = episode
        self.episodes_seen += 1

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        gains = self.decide(state, bound)
        if self.fit_due:
            self.fit_warmup()
        return gains

    def end_bound(self, record: BoundRecord) -> None:
        self.observe_bound(record.reward, record.steps, record.gains.as_array(), record.fallen, record.complete)

    # -- the steps --
    def observe_bound(self, reward: float, steps: int, gains: np.ndarray | None = None, fallen: bool = False,
                      complete: bool = True) -> None:
        """The open bound has ended with ``reward`` over ``steps`` reward steps, run with ``gains`` (what was
        really in force; None: what was chosen). A fall is learned from now; a complete bound waits for the
        next decision's state; a bound cut off by the episode's end is dropped. Not complete = episode over.
        """
        self._return += reward
        self._bounds += 1
        pending = self._pending
        if pending is not None:
            if gains is not None:
                pending.action = np.asarray(gains, dtype=float).copy()
            pending.reward, pending.steps, pending.closed = float(reward), int(steps), True
            if fallen:
                self._complete(Transition(pending.state, pending.action, pending.reward, pending.steps,
                                          np.zeros_like(pending.state), np.zeros_like(pending.action), True))
            if fallen or not complete:
                self._pending = None
        if not complete:
            self._end_episode(fallen)

    def decide(self, state: np.ndarray, bound: int = 0) -> Gains:
        """Gains for the bound starting now in ``state``; completes (and learns from) the closed bound."""
        state = np.asarray(state, dtype=float).copy()
        c = self.config
        pending = self._pending if self._pending is not None and self._pending.closed else None
        if self.q is None:
            action = warmup_gains(self.rng, HAND_TUNED.as_array(), np.asarray(c.warmup_scale))
            self.warmup_pairs.append(np.concatenate([state, action]))
        elif c.algorithm == "sarsa":  # choose a' from Q before the update (Sutton & Barto, sec. 6.4)
            self.last_values = self.q.values(state)
            self.last_index = epsilon_greedy(self.last_values, self.epsilon, self.rng)
            action = self.q.candidates[self.last_index].copy()
        else:  # Q-learning: update with the max, then choose from the updated Q (sec. 6.5)
            if pending is not None:
                self._complete(self._transition(pending, state, np.zeros(3)))
                pending = None
            self.last_values = self.q.values(state)
            self.last_index = epsilon_greedy(self.last_values, self.epsilon, self.rng)
            action = self.q.candidates[self.last_index].copy()
        if pending is not None:
            self._complete(self._transition(pending, state, action))
        self._pending = _Pending(state, action)
        self.decisions += 1
        return Gains.clipped(action)

    def fit_warmup(self) -> RBFQFunction:
        """Fit scaler and centres on the warm-up (state, gains) pairs, Q_i = 0, replay the warm-up once."""
        c = self.config
        pairs = np.array(self.warmup_pairs)
        q = RBFQFunction.fit(pairs[:, :6], pairs[:, 6:], n_kernels=c.n_kernels, sigma2=c.sigma2, seed=c.seed,
                             kernel_norm=c.kernel_norm)
        errors = [self._learn(q, t) for t in self.warmup]
        self.q = q
        self.replay_mean_abs_td_error = float(np.mean(np.abs(errors))) if errors else math.nan
        self.warmup, self.warmup_pairs = [], []
        return q

    # -- internals --
    @staticmethod
    def _transition(pending: _Pending, next_state: np.ndarray, next_action: np.ndarray) -> Transition:
        return Transition(pending.state, pending.action, pending.reward, pending.steps, next_state, next_action,
                          False)

    def _complete(self, t: Transition) -> None:
        if self.q is None:
            self.warmup.append(t)
        else:
            self._td_errors.append(self._learn(self.q, t))
            self._updates += 1

    def _learn(self, q: RBFQFunction, t: Transition) -> float:
        """One TD update; raises :class:`LearnerDivergedError`, with Q and the counters unchanged, if it would
        make Q non-finite."""
        c = self.config
        error, capped = td_update(q, t, c.alpha, c.rule, c.algorithm, c.gamma, c.per_step_discount, c.step_cap)
        self.capped_updates += int(capped)
        self.total_updates += 1
        return error

    def _reset_episode_stats(self) -> None:
        self._return, self._bounds, self._updates = 0.0, 0, 0
        self._td_errors: list[float] = []

    def _end_episode(self, fallen: bool) -> None:
        errors = self._td_errors
        self.history.append(EpisodeStats(
            episode=self.episode, episodes_seen=self.episodes_seen, total_reward=self._return, fallen=fallen,
            bounds=self._bounds, epsilon=self.epsilon,
            mean_abs_td_error=float(np.mean(np.abs(errors))) if errors else math.nan, updates=self._updates,
            total_updates=self.total_updates, warming_up=self.warming_up))
        if not self.warming_up:
            self.learning_episodes += 1
        self._pending = None
        self._reset_episode_stats()

    # -- checkpoints --
    def state_settings(self) -> dict[str, str | float]:
        """Config, counters and the generator's state, as :attr:`RBFQFunction.settings` entries."""
        counters = {"episodes_seen": self.episodes_seen, "learning_episodes": self.learning_episodes,
                    "decisions": self.decisions, "total_updates": self.total_updates,
                    "capped_updates": self.capped_updates}
        out = self.config.to_settings()
        out.update({SETTINGS_PREFIX + k: float(v) for k, v in counters.items()})
        out[SETTINGS_PREFIX + "epsilon_now"] = self.epsilon
        out[SETTINGS_PREFIX + "rng"] = json.dumps(self.rng.bit_generator.state)
        return out

    def save_checkpoint(self, path: Path) -> Path | None:
        """Write the Q-function with the learner's state in its settings (atomic); None while warming up
        (nothing but raw warm-up data exists yet: a restart then warms up again)."""
        if self.q is None:
            return None
        self.q.settings.update(self.state_settings())
        return self.q.save(Path(path))

    @staticmethod
    def episodes_in(path: Path) -> int | None:
        """How many episodes the learner of a checkpoint has begun (None: no readable checkpoint there), so a
        resumed run can continue with the training starts that follow instead of the ones it has seen."""
        try:
            settings = RBFQFunction.load(Path(path)).settings
            return int(float(settings[SETTINGS_PREFIX + "episodes_seen"]))
        except (QFileError, KeyError, ValueError):
            return None

    @classmethod
    def resume(cls, path: Path, config: LearnerConfig | None = None) -> OnlineLearner:
        """A learner that continues from a checkpoint (or any Q-function file: then counters start at 0).

        ``config`` None: the hyperparameters saved in the file; otherwise these (counters, generator and Q_i
        always come from the file). Raises :class:`~hopper_core.learning.qfunction.QFileError` for an unusable file.
        """
        q = RBFQFunction.load(Path(path))
        s = q.settings
        try:
            learner = cls(config if config is not None else LearnerConfig.from_settings(s), q)
            for key in ("episodes_seen", "learning_episodes", "decisions", "total_updates", "capped_updates"):
                setattr(learner, key, int(float(s.get(SETTINGS_PREFIX + key, 0))))
            if SETTINGS_PREFIX + "rng" in s:
                learner.rng.bit_generator.state = json.loads(str(s[SETTINGS_PREFIX + "rng"]))
        except (ValueError, TypeError, KeyError) as exc:
            raise QFileError(f"{path}: bad learner state in the settings ({exc})") from None
        return learner

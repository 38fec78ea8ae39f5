"""Retuning the fixed gains as the robot wears: Gaussian-process UCB over whole episodes (a slow context).

Wear changes the robot over days, not within a bound, so the decision here is one gain vector per episode, taken
from a candidate grid, and the feedback is the episode's return. Returns are modelled by a Gaussian process over
the candidates' gains (scaled to [0, 1] over the safe ranges, a Matern-5/2 kernel) whose observations age:

    noise variance of an observation made k episodes ago = noise^2 * (1 + k / memory)

so what the robot did long ago counts less and the model follows a robot that changes (a time-varying GP bandit
in its simplest form). Every episode plays the candidate of highest upper bound ``mean + beta * sd``.

A wear that costs the gains in use little shows in their returns only after hundreds of episodes, but at once in
how the robot hops (:mod:`hopper_core.learning.change`): when the hop signatures flag a change, every observation
made before it counts as ``forget`` times noisier, so the retuner looks again sooner instead of waiting for the
old observations to age.

A flagged change can also bring what is known of worn robots in general: a second sweep in simulation, of a
robot worn in a generic way (``worn_prior``), observed as of the change's first episode, so the search after the
wear starts among the gains a worn robot does well with instead of among all of them (a prior from simulated
damage, as in Cully et al. 2015, here in its simplest form).

Most of an episode's return is set by its start, which is known at the release: with a baseline
(:mod:`hopper_core.learning.baseline`) every return, the prior's and the robot's, is observed with the start's
predicted share taken out, which leaves the candidates' differences as they were and takes out much of the noise.

It starts from prior observations (a pre-wear sweep: each candidate on a few episodes of the healthy robot, aged
``memory`` episodes), so before any wear it plays the best of them and explores little; when the gains in use
start earning less, their mean drops below that of others that were close, and it tries those. Returns are
centred on the prior's mean and divided by ``scale`` before the fit (the kernel's amplitude and the noise are in
those units). No PyBullet, no ROS.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from itertools import product
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord, GainsPolicy
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.change import ChangeConfig, ChangeDetector, Hop, hop_signature
from hopper_core.learning.episode_return import EpisodeReturn, closes_a_bound
from hopper_core.learning.fqi import unit_gains
from hopper_core.learning.qfunction import QFileError, read_npz, write_npz_atomically

RETUNE_VERSION = 4  # 2: the change detector's state and the changes flagged; 3: the prior of a worn robot;
# 4: the start baseline

RETUNE_GRID = tuple(Gains(k, p, d) for k, p, d in product((0.04, 0.08, 0.14), (5.0, 10.0, 15.0, 30.0, 45.0),
                                                          (0.05, 0.1, 0.3, 0.7)))
"""60 candidates (k_foot s, kp_att 1/s, kd_att) over the part of the safe ranges where the robot hops, with the
softer attitude servo a weak hip needs (kp_att 5-15)."""


@dataclass(frozen=True)
class RetuneConfig:
    # 0.05 and 2 by replays on measured landscapes (tools/retune_replay.py, docs/learning.md): 0.5 and 10 explored
    # and forgot so much that the share of the retune 76-100 episodes after a wear was about half, in expectation
    beta: float = 0.05  # width of the upper bound, in posterior sds
    memory: float = 50.0  # episodes after which an observation's noise variance has doubled
    # of the kernel, in unit gains (a third of a safe range); three values, one per gain (k_foot, kp_att, kd_att),
    # for a kernel that is smoother along some gains than others
    length_scale: float | tuple[float, float, float] = 0.3
    amplitude: float = 1.0  # prior sd of the return around the prior's mean, in units of ``scale``
    noise: float = 1.0  # sd of one episode's return about its gains' mean (a fall costs ~4), in units of ``scale``
    # 0 by measurement: a learned common level makes a drop of the gains in use a drop of every candidate, so the
    # retuner never leaves them after a wear (docs/learning.md); kept for other uses
    level_sd: float = 0.0  # prior sd of the return level of every candidate at once (learned from the episodes)
    # 0 here, 0.6 in make adapt (AdaptConfig): it pays with a worn prior observed at a flagged change, and without a
    # flag it lets a wear's drop of the gains in use pass for a drop of the prior's level (docs/learning.md)
    prior_offset_sd: float = 0.0  # of the prior sweep's level against the robot's (only its differences count)
    scale: float = 100.0  # return units per model unit
    # the detector on by measurement (docs/learning.md): default wear +14.1 -> +20.6 over the unchanged gains
    # (measured with forget 10 and beta 0.5)
    forget: float = 2.0  # noise-variance factor of what was observed before a flagged change (1 = keep it)
    change_threshold: float = 5.0  # standard errors of the hop signature that flag a change; 0 = never
    change_window: int = 3  # episodes whose signatures are compared with the reference
    change_reference: int = 20  # episodes that set the reference after a change (or the start)

    def __post_init__(self) -> None:
        self.change_config  # noqa: B018  # ValueError if its settings are bad
        if not self.forget >= 1:
            raise ValueError(f"RetuneConfig.forget must be >= 1, got {self.forget!r}")
        if isinstance(self.length_scale, (list, tuple)):  # a list from a saved config's JSON
            object.__setattr__(self, "length_scale", tuple(float(v) for v in self.length_scale))
            if len(self.length_scale) != 3:
                raise ValueError(f"RetuneConfig.length_scale must be one value or three (one per gain), got "
                                 f"{self.length_scale!r}")
        for name in ("memory", "length_scale", "amplitude", "noise", "scale"):
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(f"RetuneConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("beta", "level_sd", "prior_offset_sd"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"RetuneConfig.{name} must be >= 0, got {getattr(self, name)!r}")

    @property
    def change_config(self) -> ChangeConfig:
        return ChangeConfig(self.change_threshold, self.change_window, self.change_reference)


def matern52(a: np.ndarray, b: np.ndarray, length_scale: float | tuple[float, ...]) -> np.ndarray:
    """The Matern-5/2 kernel between rows of ``a`` and ``b`` (unit amplitude); one length scale, or one per
    column."""
    r = np.sqrt(5.0) * np.linalg.norm((a[:, None, :] - b[None, :, :]) / np.asarray(length_scale), axis=-1)
    return (1.0 + r + r * r / 3.0) * np.exp(-r)


def gp_posterior(x: np.ndarray, y: np.ndarray, noise_var: np.ndarray, query: np.ndarray,
                 length_scale: float | tuple[float, ...],
                 amplitude: float, level_sd: float = 0.0, prior_offset_sd: float = 0.0,
                 from_prior: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and sd at ``query`` of a GP observed at ``x`` with per-observation noise.

    f(x) = level + g(x), g ~ GP(0, amplitude^2 Matern), level ~ N(0, level_sd^2): the return level is learned from
    the data. Observations marked ``from_prior`` carry one more unknown constant, N(0, prior_offset_sd^2): a sweep
    made on another robot (the healthy one, other starts) says how the candidates differ, not how much the robot
    earns now."""
    same = level_sd**2 + amplitude**2 * matern52(x, x, length_scale) + np.diag(noise_var)
    if from_prior is not None:
        same = same + prior_offset_sd**2 * np.outer(from_prior, from_prior)
    cross = level_sd**2 + amplitude**2 * matern52(query, x, length_scale)
    chol = np.linalg.cholesky(same)
    alpha = np.linalg.solve(chol.T, np.linalg.solve(chol, y))
    v = np.linalg.solve(chol, cross.T)
    var = np.maximum(level_sd**2 + amplitude**2 - np.sum(v * v, axis=0), 0.0)
    return cross @ alpha, np.sqrt(var)


def pooled(index: np.ndarray, from_prior: np.ndarray, y: np.ndarray, noise_var: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observations of the same candidate (and the same source, prior or robot) as one: their precision-weighted
    mean, with noise variance 1 / sum(1 / variance). Exact for the posterior (their noise is independent and they
    share f(x) and any offset), and it keeps the model's size at the candidates' count however long the robot
    runs: (index, y, noise variance, from_prior) per group."""
    groups, which = np.unique(np.stack([index, from_prior.astype(int)], axis=1), axis=0, return_inverse=True)
    which = which.ravel()
    precision = np.bincount(which, weights=1.0 / noise_var, minlength=len(groups))
    mean = np.bincount(which, weights=y / noise_var, minlength=len(groups)) / precision
    return groups[:, 0], mean, 1.0 / precision, groups[:, 1].astype(bool)


class EpisodeRetuner(GainsPolicy):
    """One candidate per episode by GP-UCB over aged episode returns; learns from every episode it plays.

    With a ``baseline``, the returns it learns from are adjusted for the episode's start, and so must be those of
    ``prior`` and ``worn_prior`` (:func:`sweep_observations` does it)."""

    def __init__(self, prior: list[tuple[Gains, float]], config: RetuneConfig = RetuneConfig(),
                 candidates: tuple[Gains, ...] = RETUNE_GRID, worn_prior: list[tuple[Gains, float]] = (),
                 baseline: StartBaseline | None = None) -> None:
        if not prior:
            raise ValueError("EpisodeRetuner needs prior observations (gains, return)")
        self.config = config
        self.baseline = baseline
        self.candidates = tuple(dict.fromkeys([*candidates, *(g for g, _ in prior), *(g for g, _ in worn_prior)]))
        # what a worn robot earned with each candidate (a sweep in simulation): observed when a change is flagged
        self.worn_prior = [(g, float(r)) for g, r in worn_prior]
        self._unit = unit_gains(np.array([g.as_array() for g in self.candidates]))
        self._index = {g: i for i, g in enumerate(self.candidates)}
        self.centre = float(np.mean([r for _, r in prior]))
        self.observed: list[tuple[int, float, float]] = [(self._index[g], r, -config.memory) for g, r in prior]
        self.episodes = 0  # episodes played (the age of the prior is counted from the first)
        self.played: list[int] = []  # the candidate of each episode this object has learned from (not saved)
        self.detector = ChangeDetector(config.change_config)
        self.changes: list[int] = []  # the first episode of each change of the robot flagged
        self.last_values: np.ndarray | None = None
        self.last_index = -1
        self.current = self._choose()
        self._return = EpisodeReturn()
        self._hops: list[Hop] = []  # the complete bounds of the episode being played
        self._release: np.ndarray | None = None  # the scheduler's state at the episode's first decision
        self._decision: tuple[int, int, np.ndarray] | None = None  # the node's last decision: bound, ns, state

    def reconfigure(self, config: RetuneConfig) -> None:
        """New settings for a running retuner: its observations and its detector's reference are kept."""
        self.config, self.detector.config = config, config.change_config

    # --- the model ---
    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and sd of every candidate's episode return, in return units."""
        c = self.config
        idx = np.array([i for i, _, _ in self.observed])
        y = (np.array([r for _, r, _ in self.observed]) - self.centre) / c.scale
        times = np.array([t for _, _, t in self.observed])
        idx, y, noise_var, from_prior = pooled(idx, times < 0, y, self.noise_variances(times))
        mean, sd = gp_posterior(self._unit[idx], y, noise_var, self._unit, c.length_scale, c.amplitude, c.level_sd,
                                c.prior_offset_sd, from_prior.astype(float))
        return self.centre + c.scale * mean, c.scale * sd

    def noise_variances(self, times: np.ndarray) -> np.ndarray:
        """Of observations made at these episodes: aged, and ``forget`` times more for each change after them."""
        c = self.config
        changes_after = np.sum(times[:, None] < np.array(self.changes, dtype=float)[None, :], axis=1)
        return c.noise**2 * (1.0 + (self.episodes - times) / c.memory) * c.forget**changes_after

    def upper_bounds(self) -> np.ndarray:
        mean, sd = self.posterior()
        return mean + self.config.beta * sd

    def _choose(self) -> int:
        self.last_values = self.upper_bounds()  # what it believes of every candidate (for a display)
        self.last_index = int(np.argmax(self.last_values))
        return self.last_index

    @property
    def candidate_array(self) -> np.ndarray:
        return np.array([g.as_array() for g in self.candidates])

    def observe(self, gains: Gains, episode_return: float) -> None:
        """One episode's return with these gains (one of the candidates); then the next episode's choice."""
        if not np.isfinite(episode_return):
            raise ValueError(f"episode return must be finite, got {episode_return!r}")
        self.observed.append((self._index[gains], float(episode_return), float(self.episodes)))
        self.played.append(self._index[gains])
        self.episodes += 1
        self.current = self._choose()

    @property
    def gains(self) -> Gains:
        """The gains of the episode being played (or the next one)."""
        return self.candidates[self.current]

    # --- GainsPolicy: one vector for a whole episode, its return summed from the bounds ---
    def begin_episode(self, episode: int) -> None:
        self.finish_episode()
        self.abandon_episode()  # nothing of the last episode carries over
        self._return.start()

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        if bound == 0:
            self._release = np.asarray(state, float)
        return self.gains

    def end_bound(self, record: BoundRecord) -> None:
        self.add_reward(record.reward)
        if record.complete:
            self._hops.append(Hop.of(record.index, record.duration, record.state))

    def add_reward(self, reward: float) -> None:
        """What a bound of this episode earned (the node calls this for each /hopper/bound message)."""
        self._return.add(reward)

    def finish_episode(self) -> None:
        """Learn from the episode just played (called by the next :meth:`begin_episode`, or by hand at the end):
        its return, and whether the robot has changed (then the next choice is made again)."""
        if (episode_return := self._return.take()) is not None:
            episode, played = self.episodes, self.current
            self.observe(self.gains, self.adjusted(episode_return))
            first = self.detector.update(episode, played, hop_signature(self._hops))
            if first is not None:
                self.changed_at(first)

    def adjusted(self, episode_return: float) -> float:
        """The episode's return with its start's predicted share taken out. Without a baseline, or if no release
        state was seen (a lost message), the return as it is: the adjustment averages zero over the starts, so a
        raw return is the same observation, only noisier."""
        if self.baseline is None or self._release is None:
            return episode_return
        return self.baseline.adjust(episode_return, self._release)

    def abandon_episode(self) -> None:
        """The episode being played is not learned: it began under another policy (the node switched back to this
        one in mid-episode), so its return is not one of these gains'. Learning resumes at the next episode."""
        self._return.drop()
        self._hops, self._decision, self._release = [], None, None

    def changed_at(self, first: int) -> None:
        """The robot changed at episode ``first``: what was observed before counts ``forget`` times noisier, the
        worn robot's prior (if any) is observed as of that episode, and the next choice is made again."""
        self.changes.append(first)
        self.observed += [(self._index[g], r, float(first)) for g, r in self.worn_prior]
        self.current = self._choose()

    def take_bound(self, bound: int, reward: float, done: bool, time_ns: int | None = None,
                   state: np.ndarray | None = None) -> bool:
        """What one /hopper/bound message reports: the reward of the bound it closes (a decision at bound 0 closes
        none), at a decision its time and state (the closed bound's hop is the time since the last decision and
        that decision's state) and, at the episode's end, the episode to learn from. True when one was learned."""
        if closes_a_bound(bound, done):
            self.add_reward(reward)
        if done:
            self.finish_episode()
        elif time_ns is not None and state is not None:
            if bound == 0:
                self._release = np.asarray(state, float)
            last = self._decision
            if last is not None and last[0] == bound - 1:
                self._hops.append(Hop.of(bound - 1, (time_ns - last[1]) * 1e-9, last[2]))
            self._decision = (bound, time_ns, np.asarray(state, float))
        return done

    # --- files: the checkpoint of a running retuner, and a prior sweep as a file ---
    def save(self, path: Path) -> Path:
        """Everything it has observed, the candidates and its settings, as one .npz (atomically)."""
        gains = np.array([self.candidates[i].as_array() for i, _, _ in self.observed])
        returns = np.array([r for _, r, _ in self.observed])
        if not (np.all(np.isfinite(gains)) and np.all(np.isfinite(returns))):
            raise QFileError(f"{path}: refusing to save non-finite observations")
        return write_npz_atomically(Path(path), {
            "version": np.array(RETUNE_VERSION), "candidates": np.array([g.as_array() for g in self.candidates]),
            "gains": gains, "returns": returns, "times": np.array([t for _, _, t in self.observed]),
            "episodes": np.array(self.episodes), "centre": np.array(self.centre),
            "config": np.array(json.dumps(asdict(self.config))), "changes": np.array(self.changes, dtype=int),
            "worn_gains": np.array([g.as_array() for g, _ in self.worn_prior]).reshape(-1, 3),
            "worn_returns": np.array([r for _, r in self.worn_prior], dtype=float),
            "baseline": np.array(json.dumps(None if self.baseline is None else self.baseline.as_dict())),
            **{f"detector_{k}": v for k, v in self.detector.arrays().items()}})

    @classmethod
    def load(cls, path: Path, config: RetuneConfig | None = None) -> EpisodeRetuner:
        """A retuner as :meth:`save` left it (``config``, if given, replaces the saved settings); QFileError
        naming what is wrong with the file."""
        path = Path(path)
        data = read_npz(path, "retuner")
        if "version" not in data:
            raise QFileError(f"{path}: not a retuner file (missing version)")
        if data["version"].shape != () or int(data["version"]) not in (2, 3, RETUNE_VERSION):
            raise QFileError(f"{path}: retuner format {data['version'].tolist()!r}, this code reads 2 to "
                             f"{RETUNE_VERSION}")
        if int(data["version"]) == 2:  # before worn priors: none
            data = {**data, "worn_gains": np.empty((0, 3)), "worn_returns": np.empty(0)}
        if int(data["version"]) < 4:  # before baselines: none
            data = {**data, "baseline": np.array("null")}
        missing = {"candidates", "gains", "returns", "times", "episodes", "centre", "config", "changes",
                   "detector_reference", "detector_recent", "worn_gains", "worn_returns", "baseline"} - set(data)
        if missing:
            raise QFileError(f"{path}: not a retuner file (missing {', '.join(sorted(missing))})")
        n = len(data["returns"])
        if data["gains"].shape != (n, 3) or data["times"].shape != (n,) or data["candidates"].ndim != 2 or n == 0:
            raise QFileError(f"{path}: inconsistent arrays (gains {data['gains'].shape}, returns {(n,)})")
        if data["worn_gains"].shape != (len(data["worn_returns"]), 3):
            raise QFileError(f"{path}: inconsistent arrays (worn_gains {data['worn_gains'].shape}, worn_returns "
                             f"{data['worn_returns'].shape})")
        if not all(np.all(np.isfinite(data[k])) for k in ("candidates", "gains", "returns", "times", "centre",
                                                          "detector_reference", "detector_recent", "worn_gains",
                                                          "worn_returns")):
            raise QFileError(f"{path}: non-finite values")
        try:
            saved = RetuneConfig(**json.loads(str(data["config"])))
            candidates = tuple(Gains.from_array(c) for c in data["candidates"])
            observed = [(Gains.from_array(g), float(r)) for g, r in zip(data["gains"], data["returns"], strict=True)]
            worn = [(Gains.from_array(g), float(r)) for g, r in zip(data["worn_gains"], data["worn_returns"],
                                                                    strict=True)]
        except (TypeError, ValueError) as exc:
            raise QFileError(f"{path}: {exc}") from None
        try:
            baseline = json.loads(str(data["baseline"]))
            baseline = None if baseline is None else StartBaseline.from_dict(baseline)
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise QFileError(f"{path}: its start baseline: {type(exc).__name__}: {exc}") from None
        retuner = cls(observed[:1], config or saved, candidates, worn, baseline)
        retuner.observed = [(retuner._index[g], r, float(t)) for (g, r), t in zip(observed, data["times"],
                                                                                   strict=True)]
        retuner.centre, retuner.episodes = float(data["centre"]), int(data["episodes"])
        retuner.changes = [int(e) for e in data["changes"]]
        try:
            retuner.detector.restore(data["detector_reference"], data["detector_recent"])
        except ValueError as exc:
            raise QFileError(f"{path}: the change detector's arrays: {exc}") from None
        retuner.current = retuner._choose()
        return retuner


def sweep_observations(data: dict[str, list], baseline: StartBaseline | None = None) -> list[tuple[Gains, float]]:
    """A prior sweep (``{"candidates": [gains as dicts], "returns": [[return per start] per candidate], "starts":
    [release state per start]}``) as (gains, return) observations; with a ``baseline``, adjusted for the starts
    (ValueError if the sweep does not say what they were)."""
    if baseline is None:
        return [(Gains(**g), float(r)) for g, returns in zip(data["candidates"], data["returns"], strict=True)
                for r in returns]
    if "starts" not in data:
        raise ValueError("a baseline needs the prior sweep's starts, and this one has none")
    states = np.asarray(data["starts"], float)
    return [(Gains(**g), baseline.adjust(r, s)) for g, returns in zip(data["candidates"], data["returns"],
                                                                       strict=True)
            for r, s in zip(returns, states, strict=True)]


def sweep_prior(path: Path, baseline: StartBaseline | None = None) -> list[tuple[Gains, float]]:
    """A prior sweep written by ``hopper adapt`` (JSON: candidates, their returns on the healthy robot and the
    starts), adjusted for the starts with a ``baseline``."""
    try:
        return sweep_observations(json.loads(Path(path).read_text()), baseline)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise QFileError(f"{path}: not a prior sweep ({type(exc).__name__}: {exc})") from None

"""The report's Q-function over (state, gains): N isotropic Gaussian kernels on standardised data.

    x = standardise((s, a))                      9-D: the 6-D scheduler state and the 3 gains
    k_i(x) = exp(-|x - mu_i|^2 / (2 sigma^2))    centres mu_i by K-means on standardised training data
    Q(s, a) = sum_i k_i(x) Q_i

Defaults are the report's: N = 200 kernels, sigma^2 = 25, and its normalising constant
1 / sqrt((2 pi)^9 sigma^2) in front of every kernel (``kernel_norm="report"``). Two other scalings:
``"none"`` (the bare Gaussian, k_i in (0, 1]) and ``"partition"`` (each k_i divided by sum_j k_j, a normalised
RBF network: Q(s, a) is then a weighted average of the Q_i). Why it matters: the bootstrap of a Q-learning
target grows by gamma * sum_i k_i. With sigma^2 = 25 in 9 standardised dimensions every kernel is wide, so
sum_i k_i is far above 1 with ``"none"`` (the report's rule diverges) and far below 1 with ``"report"`` (stable,
but Q is almost myopic); ``"partition"`` makes sum_i k_i = 1 exactly, so the report's rule is a contraction (an
"averager", Gordon 1995) that still bootstraps with the full gamma. docs/learning.md has the measured sums.

Two update rules, both with a per-kernel step ``alpha * k_i``:

* :func:`kernel_weighted_update`, the report's and the default: ``Q_i <- Q_i + alpha k_i (target - Q_i)``.
  Each kernel moves its own value toward the target; it is not a gradient step on any loss.
* :func:`semi_gradient_update`, the textbook one (Sutton & Barto sec. 9.3): ``Q_i <- Q_i + alpha k_i
  (target - Q(s, a))``, gradient descent on the squared TD error with the target held fixed. Its effective
  step is alpha |k|^2, so with ``"report"`` scaling (|k|^2 ~ 3e-7) it does not move; use it with
  ``"none"`` (alpha |k|^2 < 2 for stability) or ``"partition"``.

The kernels factorise over the state and gains parts (isotropic Gaussian), so the Q-values of all C
candidate gains in one state cost one N-vector of state kernels and a cached (C, N) matrix of gains kernels.

Nothing here imports ROS or PyBullet.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import GainsPolicy

STATE_DIM = 6
ACTION_DIM = 3
FORMAT_VERSION = 2
UpdateRule = Literal["kernel_weighted", "semi_gradient"]
KernelNorm = Literal["report", "none", "partition"]
Algorithm = Literal["sarsa", "q_learning"]
UPDATE_RULES: tuple[UpdateRule, ...] = get_args(UpdateRule)
KERNEL_NORMS: tuple[KernelNorm, ...] = get_args(KernelNorm)


class QFileError(ValueError):
    """A Q-function file cannot be used; the message names the file and the problem."""


def write_npz_atomically(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write one .npz through a temporary file in the same folder and a rename: a crash never leaves half a file
    where a good one was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_npz(path: Path, kind: str) -> dict[str, np.ndarray]:
    """Every array of an .npz file (no pickles); :class:`QFileError` naming the file if it cannot be read."""
    if not path.is_file():
        raise QFileError(f"{path}: no such {kind} file")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # a truncated or foreign file raises many kinds of errors
        raise QFileError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") from None


# --- the math, one function each ---
def fit_scaler(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of each column (a constant column gets scale 1, not a division by 0)."""
    data = np.asarray(data, dtype=float)
    mean = data.mean(axis=0)
    scale = data.std(axis=0)
    return mean, np.where(scale > 1e-12, scale, 1.0)


def standardise(x: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Each dimension to mean 0 and unit variance of the data the scaler was fitted on."""
    return (np.asarray(x, dtype=float) - mean) / scale


def kmeans_centres(data_std: np.ndarray, n_kernels: int = 200, seed: int = 0) -> np.ndarray:
    """Kernel centres: K-means (scikit-learn) on standardised training data."""
    from sklearn.cluster import KMeans

    data_std = np.asarray(data_std, dtype=float)
    if len(data_std) < n_kernels:
        raise ValueError(f"K-means needs at least n_kernels={n_kernels} samples, got {len(data_std)}")
    return KMeans(n_clusters=n_kernels, n_init=4, random_state=seed).fit(data_std).cluster_centers_


def gaussian_kernels(x_std: np.ndarray, centres: np.ndarray, sigma2: float = 25.0) -> np.ndarray:
    """exp(-|x - mu_i|^2 / (2 sigma^2)) for every row of ``x_std`` (M, D) and centre (N, D): (M, N)."""
    x_std = np.atleast_2d(x_std)
    sq = (x_std**2).sum(1)[:, None] + (centres**2).sum(1)[None, :] - 2.0 * x_std @ centres.T
    return np.exp(-np.maximum(sq, 0.0) / (2.0 * sigma2))


def report_constant(dim: int, sigma2: float) -> float:
    """The report's normalising constant 1 / sqrt((2 pi)^dim sigma^2)."""
    return 1.0 / math.sqrt((2 * math.pi) ** dim * sigma2)


def scale_kernels(k: np.ndarray, dim: int, sigma2: float, kernel_norm: KernelNorm = "report") -> np.ndarray:
    """Apply a kernel scaling (see the module docstring) to raw Gaussian kernels (M, N)."""
    if kernel_norm == "report":
        return k * report_constant(dim, sigma2)
    if kernel_norm == "partition":
        return k / np.maximum(k.sum(axis=1, keepdims=True), 1e-300)
    if kernel_norm == "none":
        return k
    raise ValueError(f"kernel_norm must be one of {KERNEL_NORMS}, got {kernel_norm!r}")


def kernel_features(x_std: np.ndarray, centres: np.ndarray, sigma2: float = 25.0, kernel_norm: KernelNorm = "report"
                    ) -> np.ndarray:
    """k_i(x) for every row of ``x_std`` (M, D) and every centre (N, D): an (M, N) array, no Python loop."""
    return scale_kernels(gaussian_kernels(x_std, centres, sigma2), centres.shape[1], sigma2, kernel_norm)


def kernel_weighted_update(weights: np.ndarray, k: np.ndarray, target: float, alpha: float) -> np.ndarray:
    """The report's rule: Q_i <- Q_i + alpha k_i (target - Q_i)."""
    return weights + alpha * k * (target - weights)


def semi_gradient_update(weights: np.ndarray, k: np.ndarray, target: float, alpha: float) -> np.ndarray:
    """Semi-gradient TD: Q_i <- Q_i + alpha k_i (target - Q(s, a)), with Q(s, a) = k . Q."""
    return weights + alpha * k * (target - float(k @ weights))


def apply_rule(rule: UpdateRule, weights: np.ndarray, k: np.ndarray, target: float, alpha: float) -> np.ndarray:
    """One update of either rule, by name."""
    if rule == "kernel_weighted":
        return kernel_weighted_update(weights, k, target, alpha)
    if rule == "semi_gradient":
        return semi_gradient_update(weights, k, target, alpha)
    raise ValueError(f"update rule must be one of {UPDATE_RULES}, got {rule!r}")


def semi_mdp_discount(gamma: float, steps: int, per_step: bool = False) -> float:
    """Discount of one decision: gamma per decision (the report), or gamma^tau over tau reward steps."""
    return gamma**steps if per_step else gamma


def sarsa_target(reward: float, discount: float, q_next: float, terminal: bool) -> float:
    """r + discount * Q(s', a') for the action actually taken next (on-policy)."""
    return reward if terminal else reward + discount * q_next


def q_learning_target(reward: float, discount: float, q_next_values: np.ndarray, terminal: bool) -> float:
    """r + discount * max_a' Q(s', a') over the candidate actions (off-policy)."""
    return reward if terminal else reward + discount * float(np.max(q_next_values))


def candidate_actions(centres: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The default candidate gains: the gains parts of the centres, de-standardised, plus the hand-tuned
    gains, clipped to the safe ranges, duplicates removed."""
    gains = centres[:, STATE_DIM:] * scale[STATE_DIM:] + mean[STATE_DIM:]
    low, high = gain_bounds()
    gains = np.clip(np.vstack([gains, HAND_TUNED.as_array()]), low, high)
    return np.unique(gains, axis=0)


# --- the Q-function ---
@dataclass
class RBFQFunction:
    """Everything needed to act and learn: scaler, centres, Q_i, candidate gains, settings."""

    mean: np.ndarray  # (9,)
    scale: np.ndarray  # (9,)
    centres: np.ndarray  # (N, 9), standardised
    weights: np.ndarray  # (N,), the Q_i
    candidates: np.ndarray  # (C, 3), gains
    sigma2: float = 25.0
    kernel_norm: KernelNorm = "report"
    settings: dict[str, float | str] = field(default_factory=dict)
    _cache: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.kernel_norm not in KERNEL_NORMS:
            raise ValueError(f"kernel_norm must be one of {KERNEL_NORMS}, got {self.kernel_norm!r}")
        if not self.sigma2 > 0:
            raise ValueError(f"sigma2 must be > 0, got {self.sigma2!r}")

    @classmethod
    def fit(cls, states: np.ndarray, actions: np.ndarray, n_kernels: int = 200, sigma2: float = 25.0,
            seed: int = 0, kernel_norm: KernelNorm = "report") -> RBFQFunction:
        """Scaler and centres from training (state, action) pairs; Q_i start at 0."""
        data = np.hstack([np.asarray(states, float), np.asarray(actions, float)])
        if data.shape[1] != STATE_DIM + ACTION_DIM:
            raise ValueError(f"expected {STATE_DIM} state + {ACTION_DIM} action columns, got {data.shape[1]}")
        mean, scale = fit_scaler(data)
        centres = kmeans_centres(standardise(data, mean, scale), n_kernels, seed)
        return cls(mean, scale, centres, np.zeros(n_kernels), candidate_actions(centres, mean, scale), sigma2,
                   kernel_norm)

    @property
    def n_kernels(self) -> int:
        return len(self.weights)

    def features(self, state: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """k(s, a) for one state and each row of ``actions``: (len(actions), N)."""
        actions = np.atleast_2d(actions)
        x = np.hstack([np.broadcast_to(state, (len(actions), STATE_DIM)), actions])
        return kernel_features(standardise(x, self.mean, self.scale), self.centres, self.sigma2, self.kernel_norm)

    def pair_features(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """k(s_m, a_m) for paired rows of ``states`` (M, 6) and ``actions`` (M, 3): (M, N)."""
        x = np.hstack([np.atleast_2d(states), np.atleast_2d(actions)])
        return kernel_features(standardise(x, self.mean, self.scale), self.centres, self.sigma2, self.kernel_norm)

    def state_kernels(self, states: np.ndarray) -> np.ndarray:
        """The state factor of the raw Gaussian kernels, exp(-|s - mu_i^s|^2 / 2 sigma^2): (M, N)."""
        s_std = standardise(np.atleast_2d(states), self.mean[:STATE_DIM], self.scale[:STATE_DIM])
        return gaussian_kernels(s_std, self.centres[:, :STATE_DIM], self.sigma2)

    @property
    def candidate_kernels(self) -> np.ndarray:
        """The gains factor of the raw kernels for every candidate, (C, N); cached until ``candidates`` is
        replaced by another array."""
        if self._cache is None or self._cache[0] is not self.candidates:
            a_std = standardise(self.candidates, self.mean[STATE_DIM:], self.scale[STATE_DIM:])
            self._cache = (self.candidates, gaussian_kernels(a_std, self.centres[:, STATE_DIM:], self.sigma2))
        return self._cache[1]

    def candidate_values(self, states: np.ndarray) -> np.ndarray:
        """Q(s_m, c) for every state row and every candidate: (M, C), through the factorised kernels."""
        ks = self.state_kernels(states)  # (M, N)
        ka = self.candidate_kernels  # (C, N)
        q = (ks * self.weights) @ ka.T
        if self.kernel_norm == "partition":
            return q / np.maximum(ks @ ka.T, 1e-300)
        if self.kernel_norm == "report":
            return q * report_constant(STATE_DIM + ACTION_DIM, self.sigma2)
        return q

    def values(self, state: np.ndarray, actions: np.ndarray | None = None) -> np.ndarray:
        """Q(s, a) for each candidate (or each given action)."""
        if actions is None:
            return self.candidate_values(np.asarray(state, float)[None, :])[0]
        return self.features(state, actions) @ self.weights

    def greedy(self, state: np.ndarray) -> int:
        """Index of the candidate with the highest Q(s, a)."""
        return int(np.argmax(self.values(state)))

    def update(self, state: np.ndarray, action: np.ndarray, target: float, alpha: float,
               rule: UpdateRule = "kernel_weighted") -> float:
        """One step toward ``target`` at (s, a); returns the TD error before the step."""
        k = self.features(state, action)[0]
        error = target - float(k @ self.weights)
        self.weights = apply_rule(rule, self.weights, k, target, alpha)
        return error

    # --- files ---
    def save(self, path: Path) -> Path:
        """Write one .npz atomically (a temporary file in the same folder, then a rename).

        Refuses (:class:`QFileError`, nothing written) a Q-function with non-finite values: :meth:`load`
        would refuse the file, so writing it over a good one would lose what was learned."""
        path = Path(path)
        bad = [name for name in ("mean", "scale", "centres", "weights", "candidates")
               if not np.all(np.isfinite(getattr(self, name)))]
        if bad or not math.isfinite(self.sigma2):
            raise QFileError(f"{path}: refusing to save a Q-function with non-finite {', '.join(bad or ['sigma2'])}; "
                             "the file on disk is left as it was")
        arrays = {"version": np.array(FORMAT_VERSION), "mean": self.mean, "scale": self.scale,
                  "centres": self.centres, "weights": self.weights, "candidates": self.candidates,
                  "sigma2": np.array(self.sigma2), "kernel_norm": np.array(self.kernel_norm),
                  "settings_keys": np.array(list(self.settings), dtype=str),
                  "settings_values": np.array([str(v) for v in self.settings.values()], dtype=str)}
        return write_npz_atomically(path, arrays)

    @classmethod
    def load(cls, path: Path) -> RBFQFunction:
        """Read a file written by :meth:`save`; raises :class:`QFileError` naming what is wrong."""
        path = Path(path)
        data = read_npz(path, "Q-function")
        required = {"version", "mean", "scale", "centres", "weights", "candidates", "sigma2", "kernel_norm"}
        missing = required - set(data)
        if missing:
            raise QFileError(f"{path}: missing {', '.join(sorted(missing))}")
        version = data["version"]
        if version.shape != () or version.dtype.kind not in "iu":
            raise QFileError(f"{path}: the format version must be one integer, got {version!r}")
        if int(version) != FORMAT_VERSION:
            raise QFileError(f"{path}: format version {int(version)}, this code reads {FORMAT_VERSION}")
        n, dim = data["centres"].shape if data["centres"].ndim == 2 else (0, 0)
        shapes_ok = (dim == STATE_DIM + ACTION_DIM and data["mean"].shape == (dim,) and data["scale"].shape == (dim,)
                     and data["weights"].shape == (n,) and data["candidates"].ndim == 2
                     and data["candidates"].shape[1] == ACTION_DIM)
        if not shapes_ok:
            raise QFileError(f"{path}: mismatched dimensions (centres {data['centres'].shape}, weights "
                             f"{data['weights'].shape}, candidates {data['candidates'].shape})")
        if not all(np.all(np.isfinite(data[k])) for k in ("mean", "scale", "centres", "weights", "candidates")):
            raise QFileError(f"{path}: non-finite values")
        keys, values = (data.get(k, np.array([], str)) for k in ("settings_keys", "settings_values"))
        if keys.ndim != 1 or values.ndim != 1 or len(keys) != len(values):
            raise QFileError(f"{path}: settings_keys {keys.shape} and settings_values {values.shape} do not pair up")
        settings = dict(zip(keys.tolist(), values.tolist(), strict=True))
        if data["sigma2"].shape != () or data["kernel_norm"].shape != ():
            raise QFileError(f"{path}: sigma2 and kernel_norm must be single values")
        try:
            return cls(data["mean"], data["scale"], data["centres"], data["weights"].astype(float),
                       data["candidates"], float(data["sigma2"]), str(data["kernel_norm"]), settings)
        except (TypeError, ValueError) as exc:  # e.g. a sigma2 that is text, or a kernel_norm of another name
            raise QFileError(f"{path}: {exc}") from None


# --- acting on it ---
class GreedyQPolicy(GainsPolicy):
    """The candidate gains with the highest Q(s, a): a learned schedule, acting without exploring."""

    def __init__(self, q: RBFQFunction) -> None:
        self.q = q

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return Gains.from_array(self.q.candidates[self.q.greedy(state)])

    def __repr__(self) -> str:
        return f"GreedyQPolicy({self.q.n_kernels} kernels, {len(self.q.candidates)} candidates)"

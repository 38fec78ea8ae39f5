"""What the start of an episode says about its return, whatever the gains: a baseline for the retuner.

An episode's return depends on its start far more than on the gains (most of the spread of one gain vector's
returns is the start's: docs/learning.md). A retuner that plays one gain vector per episode sees that spread as
noise. But the start is known when the episode begins, in the scheduler's state at the release (horizontal speed,
pitch, roll), so its share can be predicted and taken out. The prediction depends on the start only, never on the
gains played, so the difference between two candidates' adjusted means is that of their raw means (a control
variate, as a state-dependent baseline in policy gradients).

    adjusted return = return - (b(release state) - mean return of the episodes it was fitted on)

``b`` is a ridge regression on a few features of the release state (the speeds and angles, their squares, the
speed and tilt magnitudes and a product and a cube of those), fitted in simulation on the healthy robot. No PyBullet,
no ROS.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hopper_core.learning.qfunction import QFileError

FEATURES = "hopper_core.learning.baseline.release_features"  # what a baseline file's weights weigh


def release_features(states: np.ndarray) -> np.ndarray:
    """(n, 12) features of (n, 4+) release states, the first four entries of the scheduler's state at an episode's
    first decision (vx, vy m/s, pitch, roll rad): the four, their squares, |v|, tilt, |v| tilt and tilt^3."""
    s = np.atleast_2d(np.asarray(states, float))
    if s.ndim != 2 or s.shape[1] < 4:
        raise ValueError(f"release states need (vx, vy, pitch, roll) each, got shape {np.shape(states)}")
    s = s[:, :4]
    speed, tilt = np.hypot(s[:, 0], s[:, 1]), np.hypot(s[:, 2], s[:, 3])
    return np.column_stack([s, s**2, speed, tilt, speed * tilt, tilt**3])


@dataclass(frozen=True)
class StartBaseline:
    """b(s) = intercept + weights . (features(s) - mean) / scale; the intercept is the mean return it was fitted on
    (the features are centred there)."""

    intercept: float
    weights: np.ndarray
    mean: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        n = release_features(np.zeros(4)).shape[1]
        arrays = (self.weights, self.mean, self.scale)
        if any(np.shape(a) != (n,) for a in arrays):
            raise ValueError(f"StartBaseline needs weights, mean and scale of {n} features each, got "
                             f"{[np.shape(a) for a in arrays]}")
        if not (all(np.all(np.isfinite(a)) for a in arrays) and np.isfinite(self.intercept)
                and np.all(np.asarray(self.scale) > 0)):
            raise ValueError("StartBaseline needs finite values and scales > 0")

    @classmethod
    def fit(cls, states: np.ndarray, returns: np.ndarray, ridge: float = 10.0) -> StartBaseline:
        """Least squares with an L2 penalty ``ridge`` on the standardised features' weights (not the intercept).
        10 by measurement: with 1,200 episodes, 1 and 10 took the worn robots' variance to within 6% of each
        other, 10 the lower (docs/learning.md)."""
        features, y = release_features(states), np.asarray(returns, float)
        if len(y) != len(features) or len(y) < 2 or not np.all(np.isfinite(y)) or not np.all(np.isfinite(features)):
            raise ValueError(f"StartBaseline.fit needs as many finite returns as states (>= 2), got {len(y)} and "
                             f"{len(features)}")
        mean, scale = features.mean(axis=0), np.maximum(features.std(axis=0), 1e-12)
        z = (features - mean) / scale
        weights = np.linalg.solve(z.T @ z + ridge * np.eye(z.shape[1]), z.T @ (y - y.mean()))
        return cls(float(y.mean()), weights, mean, scale)

    def predict(self, states: np.ndarray) -> np.ndarray:
        """b at each release state (return units)."""
        return self.intercept + ((release_features(states) - self.mean) / self.scale) @ self.weights

    def adjust(self, episode_return: float, release_state: np.ndarray) -> float:
        """The return with the start's predicted share taken out (on the scale of returns)."""
        return float(episode_return - (self.predict(release_state)[0] - self.intercept))

    # --- as a file: JSON, for the node's retune_baseline_file and the retuner's checkpoint ---
    def as_dict(self) -> dict[str, object]:
        return {"features": FEATURES, "intercept": self.intercept,
                "weights": np.asarray(self.weights).tolist(), "mean": np.asarray(self.mean).tolist(),
                "scale": np.asarray(self.scale).tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> StartBaseline:
        """ValueError (or KeyError, TypeError) if ``data`` is not what :meth:`as_dict` gives."""
        if data.get("features") != FEATURES:
            raise ValueError(f"features {data.get('features')!r}, this code computes {FEATURES!r}")
        return cls(float(data["intercept"]), np.array(data["weights"], float), np.array(data["mean"], float),
                   np.array(data["scale"], float))

    def save(self, path: Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.as_dict()) + "\n")
        return path

    @classmethod
    def load(cls, path: Path) -> StartBaseline:
        """The baseline in a JSON file; QFileError naming what is wrong with it."""
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise QFileError(f"{path}: not a start baseline ({type(exc).__name__}: {exc})") from None

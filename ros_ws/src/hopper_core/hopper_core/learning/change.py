"""Telling that the robot has changed from how it hops, long before its returns show it.

Under the default wear the gains in use lose about 30 return points, all of it in falls a start decides: their
returns cannot tell that from the healthy robot within 100 episodes (about 320 episodes per arm for 80% power),
while the hops change at once (docs/learning.md). An episode's *hop signature* is the mean, over its complete
bounds after the start's transient, of the hop period and of the liftoff state's attitude and hip angles; a
change is flagged when the mean signature of the last ``window`` episodes leaves that of the ``reference``
episodes after the last change by more than ``threshold`` standard errors on any feature. No PyBullet, no ROS.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

SIGNATURE_NAMES = ("hop_period", "pitch", "roll", "hip_pitch", "hip_roll")
"""s, then rad at liftoff: body pitch and roll, hip pitch (q1) and hip roll (q0) joint angles."""

DURATION_QUANTUM_S = 1e-6  # durations rounded to this, so seconds in-process and nanoseconds on the graph agree


@dataclass(frozen=True)
class Hop:
    """One complete bound as the signature sees it."""

    index: int  # bound index in the episode (0 = from release to the first liftoff)
    duration: float  # s, from its decision to the next
    state: np.ndarray  # 6-D scheduler state at its decision (vx, vy, pitch, roll, q1, q0)

    @classmethod
    def of(cls, index: int, duration_s: float, state: Sequence[float]) -> Hop:
        return cls(index, round(duration_s / DURATION_QUANTUM_S) * DURATION_QUANTUM_S, np.asarray(state, float))


def hop_signature(hops: Iterable[Hop], skip: int = 3, min_hops: int = 4) -> np.ndarray | None:
    """The mean (hop period, pitch, roll, q1, q0) over the hops from bound ``skip`` on; None if fewer than
    ``min_hops`` (an episode that fell early says nothing of the robot's steady hopping)."""
    rows = [(h.duration, *h.state[2:6]) for h in hops if h.index >= skip]
    return np.mean(rows, axis=0) if len(rows) >= min_hops else None


@dataclass(frozen=True)
class ChangeConfig:
    threshold: float = 0.0  # standard errors on any feature that flag a change; 0 = never flag
    window: int = 3  # recent episodes averaged against the reference
    reference: int = 20  # episodes after a change (or the start) that set the normal level and spread

    def __post_init__(self) -> None:
        if not self.threshold >= 0 or self.window < 1 or self.reference < 3:
            raise ValueError(f"ChangeConfig needs threshold >= 0, window >= 1, reference >= 3; got {self}")


class ChangeDetector:
    """Flags the episode at which the hop signatures left their reference; then collects a new reference."""

    SD_FLOOR = 1e-6  # of a feature's spread in the reference, so a feature that never moved does not divide by 0

    def __init__(self, config: ChangeConfig = ChangeConfig()) -> None:
        self.config = config
        self.reference: list[np.ndarray] = []
        self.recent: list[tuple[int, np.ndarray]] = []  # (episode, signature)

    def z_scores(self, signatures: list[np.ndarray]) -> np.ndarray:
        """The mean of these signatures against the reference, per feature, in standard errors of that mean."""
        ref = np.array(self.reference)
        spread = np.maximum(ref.std(axis=0, ddof=1), self.SD_FLOOR) / np.sqrt(len(signatures))
        return (np.mean(signatures, axis=0) - ref.mean(axis=0)) / spread

    def update(self, episode: int, signature: np.ndarray | None) -> int | None:
        """One episode's signature (None: nothing to go by). When the window's mean leaves the reference, returns
        the first episode of the changed robot: the start of the window's most deviant tail (the window's first
        episodes may still be of the old robot), whose signatures start the new reference. Else None."""
        c = self.config
        if signature is None or c.threshold == 0:
            return None
        if len(self.reference) < c.reference:
            self.reference.append(np.asarray(signature, float))
            return None
        self.recent = [*self.recent, (episode, np.asarray(signature, float))][-c.window:]
        signatures = [s for _, s in self.recent]
        if len(self.recent) < c.window or np.max(np.abs(self.z_scores(signatures))) <= c.threshold:
            return None
        tail = max(range(len(signatures)), key=lambda i: np.max(np.abs(self.z_scores(signatures[i:]))))
        first = self.recent[tail][0]
        self.reference, self.recent = signatures[tail:], []
        return first

    def arrays(self) -> dict[str, np.ndarray]:
        """Its state for a checkpoint."""
        return {"reference": np.array(self.reference).reshape(-1, len(SIGNATURE_NAMES)),
                "recent_episodes": np.array([e for e, _ in self.recent], dtype=int),
                "recent": np.array([s for _, s in self.recent]).reshape(-1, len(SIGNATURE_NAMES))}

    def restore(self, reference: np.ndarray, recent_episodes: np.ndarray, recent: np.ndarray) -> None:
        self.reference = [np.array(r) for r in reference]
        self.recent = [(int(e), np.array(s)) for e, s in zip(recent_episodes, recent, strict=True)]

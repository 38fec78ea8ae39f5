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
    """Flags the episode at which the hop signatures of the same gains left their reference.

    A signature depends on the gains as much as on the robot (a softer attitude servo leans more), so each gain
    vector has its own reference and a change is the same gains hopping differently; a retuner's own switches
    raise no alarm. After an alarm every reference is stale: the window's tail starts the new one."""

    SD_FLOOR = 1e-6  # of a feature's spread in the reference, so a feature that never moved does not divide by 0

    def __init__(self, config: ChangeConfig = ChangeConfig()) -> None:
        self.config = config
        self.reference: dict[int, list[np.ndarray]] = {}  # per gain vector (its index among the candidates)
        self.recent: dict[int, list[tuple[int, np.ndarray]]] = {}  # per gain vector: (episode, signature)

    def z_scores(self, gains: int, signatures: list[np.ndarray]) -> np.ndarray:
        """The mean of these signatures against the gains' reference, per feature, in standard errors of it."""
        ref = np.array(self.reference[gains])
        spread = np.maximum(ref.std(axis=0, ddof=1), self.SD_FLOOR) / np.sqrt(len(signatures))
        return (np.mean(signatures, axis=0) - ref.mean(axis=0)) / spread

    def update(self, episode: int, gains: int, signature: np.ndarray | None) -> int | None:
        """One episode's signature with these gains (None: nothing to go by). When the mean of the gains' last
        ``window`` signatures leaves their reference, returns the first episode of the changed robot: the start of
        the window's most deviant tail (its first episodes may still be of the old robot). Else None."""
        c = self.config
        if signature is None or c.threshold == 0:
            return None
        reference = self.reference.setdefault(gains, [])
        if len(reference) < c.reference:
            reference.append(np.asarray(signature, float))
            return None
        recent = self.recent[gains] = [*self.recent.get(gains, []), (episode, np.asarray(signature, float))][
            -c.window:]
        signatures = [sig for _, sig in recent]
        if len(recent) < c.window or np.max(np.abs(self.z_scores(gains, signatures))) <= c.threshold:
            return None
        tail = max(range(len(signatures)), key=lambda i: np.max(np.abs(self.z_scores(gains, signatures[i:]))))
        self.reference, self.recent = {gains: signatures[tail:]}, {}
        return recent[tail][0]

    def arrays(self) -> dict[str, np.ndarray]:
        """Its state for a checkpoint: rows of (gains, signature) and (gains, episode, signature)."""
        width = len(SIGNATURE_NAMES)
        return {"reference": np.array([[g, *sig] for g, rows in self.reference.items() for sig in rows]
                                      ).reshape(-1, 1 + width),
                "recent": np.array([[g, e, *sig] for g, rows in self.recent.items() for e, sig in rows]
                                   ).reshape(-1, 2 + width)}

    def restore(self, reference: np.ndarray, recent: np.ndarray) -> None:
        """The state :meth:`arrays` gave (ValueError if the arrays are not of that shape)."""
        width = len(SIGNATURE_NAMES)
        if reference.ndim != 2 or reference.shape[1] != 1 + width or recent.ndim != 2 or recent.shape[1] != 2 + width:
            raise ValueError(f"shapes {reference.shape} and {recent.shape}, expected (n, {1 + width}) and "
                             f"(n, {2 + width})")
        self.reference, self.recent = {}, {}
        for row in reference:
            self.reference.setdefault(int(row[0]), []).append(np.array(row[1:]))
        for row in recent:
            self.recent.setdefault(int(row[0]), []).append((int(row[1]), np.array(row[2:])))

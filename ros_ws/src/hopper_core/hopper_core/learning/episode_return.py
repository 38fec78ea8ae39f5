"""The return of the episode being played, summed from its bounds' rewards: what learners that compare whole
episodes (the retuner, the table bandit) learn from, fed in-process by ``end_bound`` or in the node by the
/hopper/bound messages."""

from __future__ import annotations


def closes_a_bound(bound: int, done: bool) -> bool:
    """Whether a /hopper/bound message carries the reward of a bound it closes (the decision at bound 0 closes
    none; the episode's end closes its last bound)."""
    return bound > 0 or done


class EpisodeReturn:
    """Open from the episode's first decision until it is taken at the end (or dropped, if the episode is not one
    to learn from); rewards outside an open episode are ignored."""

    def __init__(self) -> None:
        self.total: float | None = None

    @property
    def is_open(self) -> bool:
        return self.total is not None

    def start(self) -> None:
        self.total = 0.0

    def add(self, reward: float) -> None:
        if self.total is not None:
            self.total += reward

    def take(self) -> float | None:
        """The episode's return (None if none was open); the next episode must be started."""
        total, self.total = self.total, None
        return total

    def drop(self) -> None:
        self.total = None

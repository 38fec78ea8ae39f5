"""Which gains are in force, when gains arrive as messages.

A scheduler answers the decision at the start of a bound with gains *tagged* with that bound's start time
(integer ns of simulated time): they are in force from exactly that tick. A tag already in the past means
"in force since then", so such gains apply at once (a late answer, or a latched message seen by a node that
starts late). Gains sent without a tag (a person at a terminal, a test) apply from the next bound. The
simulation node and the controller node each keep one of these, fed by the same messages, so they agree on
what was in force in every bound.
"""

from __future__ import annotations

from typing import Literal

from hopper_core.control.gains import Gains

Applies = Literal["next bound", "tagged", "now"]
"""When offered gains apply: from the next bound (untagged), at their tagged bound start, or at once (a tag
already in the past)."""

UNTAGGED = -1
"""Tag of gains that apply from the next bound."""


class GainSchedule:
    def __init__(self, initial: Gains) -> None:
        self.current = initial
        self._tagged: dict[int, Gains] = {}
        self._next: Gains | None = None
        self.now_ns = 0

    def offer(self, gains: Gains, tag_ns: int = UNTAGGED) -> Applies:
        """Take gains from a message; returns when they apply: "next bound", "tagged" or "now"."""
        if tag_ns == UNTAGGED:
            self._next = gains
            return "next bound"
        self._tagged[tag_ns] = gains  # kept even if past: simulated time may restart at a new episode
        if tag_ns < self.now_ns:
            self.current = gains
            return "now"
        return "tagged"

    def has_gains_for(self, start_ns: int) -> bool:
        """Whether the gains tagged for a bound starting at ``start_ns`` have arrived."""
        return start_ns in self._tagged

    def begin_bound(self, start_ns: int) -> Gains:
        """A bound starts: switch to its tagged gains, else to pending untagged ones, else keep the current."""
        self.advance(start_ns)
        if start_ns in self._tagged:
            self.current = self._tagged.pop(start_ns)
            self._next = None
        elif self._next is not None:
            self.current, self._next = self._next, None
        return self.current

    def advance(self, now_ns: int) -> None:
        """Time moved on: tags for bounds that started earlier can no longer apply."""
        self.now_ns = now_ns
        self._tagged = {t: g for t, g in self._tagged.items() if t >= now_ns}

    def restart(self, now_ns: int = 0) -> None:
        """A new episode began (simulated time went back): drop tags from the old episode's future."""
        self.now_ns = now_ns
        self._tagged = {t: g for t, g in self._tagged.items() if t == now_ns}

"""At most one publication of the latest state per period: bursts of changes cost one.

No ROS here: the node hands a `Coalescer` the function that publishes, and the clock is
injectable, so the rule is tested without a node and without waiting.
"""
from __future__ import annotations

import time
from typing import Callable, Optional


class Coalescer:
    """Publishes the latest state at most once per `period` seconds.

    `changed()` publishes at once when the last publication is at least a period old (a
    lone report is answered without delay); otherwise the change is pending and goes out,
    as whatever the state is by then, when the period since the last publication ends
    (`publish_if_due`, called by the node's report worker, which sleeps until `due_in()`).
    The default clock is the steady one: a simulated ROS clock that stands still must not
    hold the state back.
    """

    def __init__(self, period: float, publish: Callable[[], None],
                 clock: Callable[[], float] = time.monotonic):
        self.period = period
        self._publish = publish
        self._clock = clock
        self._last = -float('inf')
        self.pending = False

    def changed(self) -> None:
        """The state changed: publish now, or mark it pending until the period ends."""
        if not self.pending:
            if self._clock() - self._last >= self.period:
                self.flush()
            else:
                self.pending = True

    def due_in(self) -> Optional[float]:
        """Seconds until the pending change is due (<= 0: now), None when none is."""
        return self._last + self.period - self._clock() if self.pending else None

    def publish_if_due(self) -> None:
        """Publish the pending change if its time has come."""
        due = self.due_in()
        if due is not None and due <= 0:
            self.flush()

    def flush(self) -> None:
        """Publish now, pending or not, and start a new period."""
        self.pending = False
        self._last = self._clock()
        self._publish()

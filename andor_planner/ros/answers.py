"""The answers on ~/events, with flow control: the node's own writer never drops one.

A reliable keep-last writer that has `depth` samples some subscriber has not acknowledged
drops the oldest to make room, acknowledged or not. A burst of reports is a burst of
answers, and a subscriber that takes them more slowly than the node gives them (a busy
Python process, a dashboard) would lose the oldest: a review counted 3346 answers lost in
a burst of 21 800 reports. So the node never has more than `window` answers that are not
acknowledged by every reliable subscriber: before it sends more, it waits for them
(`Publisher.wait_for_all_acked`). A reliable keep-all subscriber acknowledges only what
it has room for, so it gets every answer however long the burst; the node slows to its
pace meanwhile (reports wait in the node's queue, then in DDS, and beyond the queue's
limit are refused as overloaded, each refusal an answer like the others).

A subscriber that has not acknowledged the answers after `patience` seconds (a stopped
process, a hung one) is not waited for any longer: one broken client must not stop the
cell. The node says so once in its log, and goes on; that subscriber may then miss
answers.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

from rclpy.duration import Duration
from rclpy.publisher import Publisher
from std_msgs.msg import String

#: Seconds of one wait for acknowledgements, between two looks at whether the node is
#: stopping (SIGTERM must end a node that waits).
WAIT_SLICE = 0.1


class AnswerChannel:
    """Publishes the node's answers, never more than `window` unacknowledged at once.

    Thread-safe: the worker (answers to reports) and the executor (overload refusals,
    undo and reset, the node's own events) publish through one channel, one at a time.
    `stopping()` tells a wait to give up because the node is going down.
    """

    def __init__(self, publisher: Publisher, window: int, patience: float,
                 stopping: Callable[[], bool], warn: Callable[[str], None],
                 inform: Callable[[str], None]):
        self._publisher = publisher
        self._window = window
        self._patience = patience
        self._stopping = stopping
        self._warn = warn
        self._inform = inform
        self._lock = threading.Lock()
        self._unconfirmed = 0
        #: Times the channel waited for subscribers, and for how long in all (seconds).
        self.waits = 0
        self.waited = 0.0
        #: True while the answers wait for the subscribers.
        self.waiting = False
        self._gave_up = False

    @property
    def has_room(self) -> bool:
        """An answer sent now would not wait for the subscribers."""
        return self._unconfirmed < self._window

    def publish(self, data: str) -> None:
        """Send one answer, after waiting for the subscribers if the window is full."""
        with self._lock:
            if self._unconfirmed >= self._window:
                self._wait_for_subscribers()
            self._publisher.publish(String(data=data))
            self._unconfirmed += 1

    def _wait_for_subscribers(self) -> None:
        """Wait until every answer sent is acknowledged (or the node stops, or patience
        runs out); then the window starts again."""
        start = time.monotonic()
        self.waits += 1
        self.waiting = True
        # Once given up on, a silent subscriber is not waited for again (until all
        # acknowledge once more): each window would stop the node for `patience`.
        patience = WAIT_SLICE if self._gave_up else self._patience
        acknowledged = self._acknowledged()
        if not acknowledged:
            self._inform(f'~/events: {self._unconfirmed} answers not acknowledged yet; '
                         'waiting for the subscribers before sending more')
        while not acknowledged:
            if self._stopping():
                break
            if time.monotonic() - start >= patience:
                if not self._gave_up:
                    self._warn(f'~/events: a subscriber has not acknowledged the answers '
                               f'for {self._patience:.0f} s; the node goes on without '
                               'waiting for it (it may miss answers)')
                self._gave_up = True
                break
            acknowledged = self._acknowledged()
        else:
            self._gave_up = False
        self.waited += time.monotonic() - start
        self.waiting = False
        self._unconfirmed = 0

    def _acknowledged(self) -> bool:
        """Wait up to WAIT_SLICE for every subscriber to have acknowledged everything.
        Subscribers acknowledge when the writer's heartbeat asks them: every 50 ms with
        the node's profiles (config/fastdds_node.xml), every 3 s by Fast DDS's default."""
        return self._publisher.wait_for_all_acked(Duration(seconds=WAIT_SLICE))

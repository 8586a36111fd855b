"""The answers on ~/events, with flow control: the node's own writer never drops one.

A reliable keep-last writer that has `depth` samples some subscriber has not acknowledged
drops the oldest to make room, acknowledged or not. A burst of reports is a burst of
answers, and a subscriber that takes them more slowly than the node gives them (a busy
Python process, a dashboard) would lose the oldest: a review counted 3346 answers lost in
a burst of 21 800 reports. So the node never has more than a window of answers that are
not acknowledged by every reliable subscriber: before it sends more, it waits for them
(`Publisher.wait_for_all_acked`). A reliable keep-all subscriber acknowledges only what
it has room for, so it gets every answer however long the burst; the node slows to its
pace meanwhile (reports wait in the node's queue, then in DDS, and beyond the queue's
limit are refused as overloaded, each refusal an answer like the others).

A subscriber that has not acknowledged the answers after `patience` seconds (a stopped
process, a hung one) is not waited for any longer: one broken client must not stop the
cell. The node says so once in its log, and goes on; that subscriber may then miss
answers (and, as DDS tells only whether all have acknowledged, so may the others while
it is silent).

A slow subscriber is not a hung one, and DDS says only whether all subscribers have
acknowledged everything: a wait lasts as long as the slowest takes to make room for the
answers sent since the last one. With one window of 9000, a live subscriber taking fewer
than 900 answers a second (a loaded machine) outlasted the patience, was given up on, and
lost answers as the writer ran ahead of it (a CI run: 21 707 of 22 000). So the window
adapts. It starts at `FIRST_WINDOW`, small enough for a subscriber taking 25 answers a
second to make room for it within the patience. A wait that ends quickly proves only that
the subscribers had room (a keep-all reader holds thousands it has not taken: its pace is
hidden until it is full); once more answers than any reader holds (`PROOF`) were
acknowledged in quick waits, the pace is proven and the window doubles, up to the writer's
safe `window`. A slow wait shows the pace: the next window is what that pace takes in
`WAIT_AIM` of the patience (at most `FIRST_WINDOW`, at least `SMALLEST_WINDOW`), and the
proof starts over.

No ROS here: the node hands the channel a function that sends and one that waits for the
acknowledgements; the clock is injectable, so the rule is tested without DDS.
"""
from __future__ import annotations

from dataclasses import dataclass
import threading
import time
from typing import Callable, Collection, Optional

from ..core.documents import dumps, event_document
from ..core.outcomes import Outcome, Rejection, RejectionCode
from ..core.session import Session
from .node_log import RejectionLog

#: Seconds of one wait for acknowledgements, between two looks at whether the node is
#: stopping (SIGTERM must end a node that waits).
WAIT_SLICE = 0.1
#: The window while the subscribers' pace is not known: one taking 25 answers a second
#: makes room for it within the node's patience of 10 s (with 1000, a test's subscriber
#: sharing two loaded cores fell below 100 a second and was given up on).
FIRST_WINDOW = 250
#: The smallest window: the node gives up on a subscriber only when it takes fewer than
#: SMALLEST_WINDOW / patience answers a second (5/s with the node's 10 s).
SMALLEST_WINDOW = 50
#: A wait at most this long (s) is quick: a heartbeat or two (interface.HEARTBEAT_PERIOD
#: with the node's profiles), the subscribers had room.
QUICK_WAIT = 0.5
#: Answers acknowledged in quick waits after which the subscribers' pace is proven: more
#: than the deepest reader holds (interface.EVENTS_QUEUE_DEPTH; Fast DDS's default: 5000).
PROOF = 10_000
#: A slow wait's next window is aimed at this share of the patience: margin for a
#: subscriber that slows down further.
WAIT_AIM = 1 / 3


class AnswerChannel:
    """Sends the node's answers, never more than a window unacknowledged at once.

    `send(text)` publishes one answer; `all_acked(seconds)` waits up to that long for every
    reliable subscriber to acknowledge everything sent, and says whether they did.
    `window`: the most answers ever unacknowledged (below the writer's depth).
    Thread-safe: the worker (answers to reports) and the executor (overload refusals,
    undo and reset, the node's own events) publish through one channel, one at a time.
    `stopping()` tells a wait to give up because the node is going down.
    """

    def __init__(self, send: Callable[[str], None], all_acked: Callable[[float], bool],
                 window: int, patience: float, stopping: Callable[[], bool],
                 warn: Callable[[str], None], inform: Callable[[str], None],
                 clock: Callable[[], float] = time.monotonic):
        self._send = send
        self._all_acked = all_acked
        self._most = window
        self._patience = patience
        self._stopping = stopping
        self._warn = warn
        self._inform = inform
        self._clock = clock
        self._lock = threading.Lock()
        self._unconfirmed = 0
        #: The answers that may go out before the next wait (adapts, see the module).
        self.window = min(FIRST_WINDOW, window)
        #: Times the channel waited for subscribers, and for how long in all (seconds).
        self.waits = 0
        self.waited = 0.0
        #: True while the answers wait for the subscribers.
        self.waiting = False
        self._gave_up = False
        self._told_waiting = False
        self._proven = 0

    @property
    def has_room(self) -> bool:
        """An answer sent now would not wait for the subscribers."""
        return self._unconfirmed < self.window

    def publish(self, data: str) -> None:
        """Send one answer, after waiting for the subscribers if the window is full."""
        with self._lock:
            if self._unconfirmed >= self.window:
                self._wait_for_subscribers()
            self._send(data)
            self._unconfirmed += 1

    def _wait_for_subscribers(self) -> None:
        """Wait until every answer sent is acknowledged (or the node stops, or patience
        runs out); then size the next window and start it."""
        start = self._clock()
        self.waits += 1
        self.waiting = True
        # Once given up on, a silent subscriber is not waited for again (until all
        # acknowledge once more): each window would stop the node for `patience`.
        patience = WAIT_SLICE if self._gave_up else self._patience
        acknowledged = self._all_acked(0.0)
        if not acknowledged and not self._told_waiting:
            # Once: with small windows a slow subscriber makes the node wait often.
            self._told_waiting = True
            self._inform(f'~/events: {self._unconfirmed} answers not acknowledged yet; '
                         'waiting for the subscribers before sending more (said once)')
        while not acknowledged:
            if self._stopping():
                break
            if self._clock() - start >= patience:
                if not self._gave_up:
                    self._warn(f'~/events: a subscriber has not acknowledged the answers '
                               f'for {self._patience:.0f} s; the node goes on without '
                               'waiting for it (it may miss answers)')
                self._gave_up = True
                break
            acknowledged = self._all_acked(WAIT_SLICE)
        else:
            self._gave_up = False
        took = self._clock() - start
        if acknowledged:
            self._resize(took)
        self.waited += took
        self.waiting = False
        self._unconfirmed = 0

    def _resize(self, took: float) -> None:
        """The next window, after a wait that was acknowledged in `took` seconds."""
        if took <= QUICK_WAIT:
            self._proven += self.window
            if self._proven > PROOF:
                self.window = min(self.window * 2, self._most)
            return
        self._proven = 0
        paced = int(self.window * self._patience * WAIT_AIM / took)
        self.window = max(SMALLEST_WINDOW, min(paced, FIRST_WINDOW, self._most))


@dataclass(slots=True)
class ReportCounts:
    """Reports the node answered since it started: neither undo, reset nor a graph switch
    takes a count back (replayed journal entries are not counted: this process did not
    answer them)."""

    accepted: int = 0
    rejected: int = 0


#: The `source` of the event that says the journal cannot be written.
JOURNAL_SOURCE = 'journal'


class Answers:
    """Every event the node sends on ~/events: the answers to reports, undo and reset
    (counted, and each rejection logged through a `RejectionLog`), and the node's own
    announcements (not counted). `counted`: the actions that are reports.

    Needs no session lock: the executor refuses a report under overload without waiting
    for the worker's batch; the answers' own lock keeps the counts and the log in step.
    """

    def __init__(self, channel: AnswerChannel, counted: Collection[str],
                 rejections: RejectionLog, error: Callable[[str], None]):
        self.channel = channel
        self.counts = ReportCounts()
        self._counted = frozenset(counted)
        self._rejections = rejections
        self._error = error
        self._lock = threading.Lock()
        self._journal_error_told: Optional[str] = None

    def answer(self, outcomes: list[Outcome], source: str, revision: int) -> None:
        """One event per outcome of a message; `revision`: the planner's once the message
        was handled."""
        with self._lock:
            for outcome in outcomes:
                if not outcome.accepted:
                    self.counts.rejected += 1
                    self._rejections.rejected(source, outcome)
                elif outcome.action in self._counted:
                    self.counts.accepted += 1
                self.channel.publish(dumps(event_document(outcome, revision, source)))

    def announce(self, outcome: Outcome, source: str, revision: int) -> None:
        """An event the node sends of its own accord (a graph switch, a journal that
        failed): on ~/events like the answers, but no report is counted."""
        self.channel.publish(dumps(event_document(outcome, revision, source)))

    def tell_journal_error(self, session: Session) -> None:
        """Say once, on the log and on ~/events, that the journal cannot be written: from
        now on every report is refused. Called under the session's lock."""
        error = session.journal_error
        if error is None or error == self._journal_error_told:
            return
        self._journal_error_told = error
        reason = (f'the journal cannot be written ({error}); every report, undo and reset '
                  'is refused until the node is restarted with a journal it can write')
        self._error(reason)
        self.announce(Outcome.rejected('journal', session.journal_file or '', None,
                                       Rejection(RejectionCode.JOURNAL_ERROR, reason)),
                      JOURNAL_SOURCE, session.planner.revision)

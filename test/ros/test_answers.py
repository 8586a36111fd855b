"""The answers' flow control (answers.py) without DDS: a simulated writer and subscriber on
a clock the test moves.

The simulation keeps what matters of Fast DDS: the node's writer is keep-last (an answer
more than `WRITER_DEPTH` behind is dropped, acknowledged or not), the subscriber is a
reliable keep-all reader that holds at most `READER_ROOM` answers it has not taken yet
(Fast DDS's default) and acknowledges only what it holds, when the writer's heartbeat
asks (every HEARTBEAT_PERIOD, the node's profiles), and its process takes them at its own pace.
Time passes while the node produces answers and while it waits.
"""
from __future__ import annotations

import math

import pytest

from andor_planner.ros import answers
from andor_planner.ros.answers import AnswerChannel, FIRST_WINDOW, SMALLEST_WINDOW

WRITER_DEPTH = 10_000           # interface.EVENTS_QUEUE_DEPTH
WINDOW = WRITER_DEPTH * 9 // 10     # interface.ANSWER_WINDOW
PATIENCE = 10.0                 # interface.ANSWER_PATIENCE
READER_ROOM = 5000
#: Seconds the node takes to produce one answer (2000 answers a second).
PRODUCE = 0.0005
HEARTBEAT = 0.05


class Cell:
    """One writer, one subscriber taking `rate` answers a second (0: stuck)."""

    def __init__(self, rate: float) -> None:
        self.now = 0.0
        self.rate = rate
        self.sent = 0           # answers 0 .. sent-1 were published
        self.delivered = 0      # the reader has had (or skipped) answers 0 .. delivered-1
        self.held = 0           # in the reader, not taken yet
        self.taken = 0.0
        self.got: list[int] = []
        self.lost = 0
        self.warnings: list[str] = []

    def clock(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds
        take = min(self.held, int(self.taken + self.rate * seconds) - int(self.taken))
        self.taken += self.rate * seconds
        self.held -= take
        self._deliver()

    def _deliver(self) -> None:
        oldest_kept = max(0, self.sent - WRITER_DEPTH)
        while self.delivered < self.sent and self.held < READER_ROOM:
            if self.delivered < oldest_kept:
                self.lost += 1          # dropped by the writer before the reader had it
            else:
                self.got.append(self.delivered)
                self.held += 1
            self.delivered += 1

    def send(self, data: str) -> None:
        self.sent += 1
        self._deliver()

    def all_acked(self, timeout: float) -> bool:
        """Acknowledgements come when a heartbeat asks for them."""
        end = self.now + timeout
        while True:
            beat = (math.floor(self.now / HEARTBEAT + 1e-9) + 1) * HEARTBEAT
            if beat > end:
                self.advance(end - self.now)
                return False
            self.advance(max(beat - self.now, 1e-9))
            if self.delivered == self.sent:
                return True

    def channel(self) -> AnswerChannel:
        return AnswerChannel(self.send, self.all_acked, WINDOW, PATIENCE, lambda: False,
                             self.warnings.append, lambda text: None, clock=self.clock)

    def burst(self, channel: AnswerChannel, count: int) -> None:
        for i in range(count):
            channel.publish(str(i))
            self.advance(PRODUCE)

    def drain(self) -> None:
        """The burst is over: the subscriber takes the rest at its pace."""
        while self.rate and (self.delivered < self.sent or self.held):
            self.advance(1.0)


@pytest.mark.parametrize('rate, count', [(1000, 22_000), (300, 22_000), (100, 22_000),
                                         (30, 8000)])
def test_a_slow_live_subscriber_gets_every_answer_of_a_long_burst(rate, count):
    cell = Cell(rate)
    channel = cell.channel()
    cell.burst(channel, count)
    cell.drain()
    assert cell.lost == 0 and cell.got == list(range(count))
    assert cell.warnings == [], 'a slow subscriber is not a hung one'
    assert channel.waits > 0


def test_with_the_fixed_window_of_before_a_slow_subscriber_lost_answers(monkeypatch):
    """The defect the adaptive window fixes (a CI run counted 21 707 of 22 000): one
    window of 9000 takes a subscriber at 300 answers a second longer than the patience,
    the node gives up on it, runs ahead of its writer's depth and the oldest are lost."""
    monkeypatch.setattr(answers, 'FIRST_WINDOW', WINDOW)
    monkeypatch.setattr(AnswerChannel, '_resize', lambda self, took: None)
    cell = Cell(300)
    channel = cell.channel()
    cell.burst(channel, 40_000)
    cell.drain()
    assert len(cell.warnings) == 1
    assert cell.lost > 0 and len(cell.got) == 40_000 - cell.lost


def test_a_fast_subscriber_has_the_whole_window_once_its_pace_is_proven():
    cell = Cell(100_000)
    channel = cell.channel()
    cell.burst(channel, answers.PROOF)
    assert channel.window == FIRST_WINDOW, 'quick waits prove only that it had room'
    cell.burst(channel, 30_000)
    assert channel.window == WINDOW and cell.lost == 0 and cell.warnings == []
    assert channel.waits <= answers.PROOF // FIRST_WINDOW + 8
    assert channel.waited <= channel.waits * HEARTBEAT + 1e-6


def test_a_stuck_subscriber_holds_the_node_back_once_for_the_patience():
    cell = Cell(0)
    channel = cell.channel()
    cell.burst(channel, 2 * WRITER_DEPTH)
    assert len(cell.warnings) == 1 and 'has not acknowledged the answers for 10 s' \
        in cell.warnings[0]
    # Once given up on, it is not waited for again (each wait ends after one look).
    assert channel.waited < PATIENCE + 1.0 + channel.waits * answers.WAIT_SLICE
    assert cell.now < (2 * WRITER_DEPTH * PRODUCE + PATIENCE
                       + channel.waits * (answers.WAIT_SLICE + HEARTBEAT))
    assert cell.got == list(range(READER_ROOM))


def test_the_window_shrinks_to_the_pace_of_a_slow_subscriber():
    cell = Cell(20)
    channel = cell.channel()
    cell.burst(channel, 7000)
    # 20 answers a second: a third of the patience is about 67 answers.
    assert SMALLEST_WINDOW <= channel.window < FIRST_WINDOW
    assert abs(channel.window - 20 * PATIENCE / 3) < 20
    assert cell.lost == 0 and cell.warnings == []


def test_a_wait_ends_when_the_node_stops():
    cell = Cell(0)
    stopping = []
    channel = AnswerChannel(cell.send, cell.all_acked, WINDOW, PATIENCE,
                            lambda: bool(stopping), cell.warnings.append, lambda text: None,
                            clock=cell.clock)
    cell.burst(channel, READER_ROOM)
    stopping.append(True)
    cell.burst(channel, 5 * channel.window)
    # Without the stop, the wait for the stuck one would have lasted the patience.
    assert cell.warnings == []
    assert cell.now < (READER_ROOM + 5 * channel.window) * PRODUCE + 1.0 < PATIENCE

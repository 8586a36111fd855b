"""The reports' queue, worker and fast path, without ROS: reports are strings, the batches
applied are recorded, the worker's other work is a clock the test sets."""
from __future__ import annotations

import subprocess
import sys
import threading
from typing import Optional

from andor_planner.ros.report_queue import Admission, MAX_BATCH, ReportQueue

#: Seconds any wait of these tests may take before it counts as a hang.
TIMEOUT = 10.0


class Recorder:
    """The node's side: what was applied, by which thread, with the lock held or not."""

    def __init__(self, lock: threading.Lock) -> None:
        self.lock = lock
        self.batches: list[list[str]] = []
        self.threads: list[str] = []
        self.after = 0
        self.changed = threading.Condition()
        self.gate = threading.Event()       # cleared: the next batch waits in apply
        self.gate.set()
        self.entered = threading.Event()
        self.fail_on: Optional[str] = None
        self.errors: list[str] = []

    def error(self, err: Exception, go_on: bool) -> bool:
        with self.changed:
            self.errors.append(str(err))
            self.changed.notify_all()
        return go_on

    def apply(self, batch: list[str]) -> None:
        assert self.lock.locked(), 'a batch is applied under the session lock'
        self.entered.set()
        assert self.gate.wait(TIMEOUT)
        if self.fail_on in batch:
            raise RuntimeError(f'a bug on {self.fail_on}')
        with self.changed:
            self.batches.append(list(batch))
            self.threads.append(threading.current_thread().name)
            self.changed.notify_all()

    def after_batch(self) -> None:
        assert self.lock.locked()
        with self.changed:
            self.after += 1
            self.changed.notify_all()

    def applied(self) -> list[str]:
        return [report for batch in self.batches for report in batch]

    def wait_for(self, condition, what: str) -> None:
        with self.changed:
            assert self.changed.wait_for(condition, TIMEOUT), what


def make(limit: int = 1000, inline: bool = True, **options) -> tuple[ReportQueue, Recorder]:
    lock = threading.Lock()
    recorder = Recorder(lock)
    queue = ReportQueue(lock, recorder.apply, limit=limit, after=recorder.after_batch,
                        inline_ok=lambda: inline, **options)
    return queue, recorder


def test_a_report_that_finds_the_node_idle_is_applied_at_once_on_the_callers_thread():
    queue, recorder = make()
    queue.start()
    try:
        assert queue.offer('r1') is Admission.APPLIED
        assert recorder.batches == [['r1']]
        assert recorder.threads == [threading.current_thread().name]
        assert recorder.after == 0, 'the worker publishes what is due, not the fast path'
        assert not recorder.lock.locked() and len(queue) == 0
    finally:
        queue.stop()


def test_without_the_fast_path_the_worker_applies_each_report_then_publishes():
    queue, recorder = make(inline=False)
    queue.start()
    try:
        assert queue.offer('r1') is Admission.QUEUED
        recorder.wait_for(lambda: recorder.after == 1, 'the worker took the report')
        assert recorder.batches == [['r1']]
        assert recorder.threads == ['andor_planner reports']
    finally:
        queue.stop()


def test_reports_that_come_while_a_batch_is_applied_wait_and_keep_their_order():
    queue, recorder = make()
    queue.start()
    try:
        recorder.gate.clear()
        first = threading.Thread(target=queue.offer, args=('r0',))
        first.start()                       # applied inline, held in apply
        assert recorder.entered.wait(TIMEOUT)
        offers = [queue.offer(f'r{i}') for i in range(1, 2 * MAX_BATCH + 6)]
        assert set(offers) == {Admission.QUEUED}, 'never inline while a batch is applied'
        assert len(queue) == 2 * MAX_BATCH + 5
        recorder.gate.set()
        first.join(TIMEOUT)
        recorder.wait_for(lambda: len(recorder.applied()) == 2 * MAX_BATCH + 6, 'all applied')
        assert recorder.applied() == [f'r{i}' for i in range(2 * MAX_BATCH + 6)]
        assert [len(b) for b in recorder.batches] == [1, MAX_BATCH, MAX_BATCH, 5]
        assert recorder.threads[1:] == ['andor_planner reports'] * 3
    finally:
        queue.stop()


def test_the_fast_path_never_waits_for_the_lock():
    queue, recorder = make()
    queue.start()
    try:
        with recorder.lock:                 # a service call holds the session
            assert queue.offer('r1') is Admission.QUEUED
            assert recorder.batches == []
        recorder.wait_for(lambda: recorder.batches == [['r1']], 'applied once the lock is free')
    finally:
        queue.stop()


def test_beyond_the_limit_a_report_is_refused_and_nothing_waits():
    queue, recorder = make(limit=3)
    queue.start()
    try:
        with recorder.lock:
            offers = [queue.offer(f'r{i}') for i in range(5)]
        assert offers == [Admission.QUEUED] * 3 + [Admission.REFUSED] * 2
        recorder.wait_for(lambda: recorder.applied() == ['r0', 'r1', 'r2'], 'the three')
    finally:
        queue.stop()


def test_a_bug_costs_one_batch_and_the_worker_goes_on():
    queue, recorder = make(inline=False, on_error=lambda err: recorder.error(err, True))
    recorder.fail_on = 'bad'
    queue.start()
    try:
        assert queue.offer('bad') is Admission.QUEUED
        recorder.wait_for(lambda: recorder.errors, 'the bug was told')
        assert recorder.after == 0, 'nothing published after a batch that failed'
        assert queue.offer('good') is Admission.QUEUED
        recorder.wait_for(lambda: recorder.batches == [['good']], 'the next batch applied')
        assert recorder.errors == ['a bug on bad']
    finally:
        queue.stop()


def test_a_bug_on_the_fast_path_is_told_and_the_lock_released():
    queue, recorder = make(on_error=lambda err: recorder.error(err, True))
    recorder.fail_on = 'bad'
    assert queue.offer('bad') is Admission.APPLIED
    assert recorder.errors == ['a bug on bad'] and not recorder.lock.locked()
    assert queue.offer('good') is Admission.APPLIED
    assert recorder.batches == [['good']]


def test_the_worker_stops_when_on_error_says_so():
    queue, recorder = make(inline=False, on_error=lambda err: recorder.error(err, False))
    recorder.fail_on = 'bad'
    queue.start()
    queue.offer('bad')
    recorder.wait_for(lambda: recorder.errors, 'the bug was told')
    queue._worker.join(TIMEOUT)
    assert not queue._worker.is_alive()
    assert queue.offer('good') is Admission.QUEUED and recorder.batches == []


def test_the_worker_publishes_a_held_back_state_when_it_is_due_without_a_report():
    due: list[Optional[float]] = [None]
    queue, recorder = make(due_in=lambda: due[0])
    queue.start()
    try:
        due[0] = 0.0                        # a pending publication became due
        queue.wake()
        recorder.wait_for(lambda: recorder.after >= 1, 'published without a report')
        due[0] = None
        assert recorder.batches == []
    finally:
        queue.stop()


def test_a_due_time_ahead_is_slept_until_then_looked_at_again():
    looked = threading.Condition()
    calls: list[int] = []

    def due_in() -> Optional[float]:
        with looked:
            calls.append(1)
            looked.notify_all()
        return 0.05 if len(calls) == 1 else None
    queue, recorder = make(due_in=due_in)
    queue.start()
    try:
        with looked:
            assert looked.wait_for(lambda: len(calls) >= 2, TIMEOUT)
        # Nothing was due on the second look: it sleeps until woken, publishing nothing.
        assert recorder.after == 0 and len(calls) == 2
    finally:
        queue.stop()


def test_stop_ends_an_idle_worker_and_nothing_is_applied_after():
    queue, recorder = make()
    queue.start()
    assert queue.offer('r1') is Admission.APPLIED
    stopper = threading.Thread(target=queue.stop)
    stopper.start()
    stopper.join(TIMEOUT)
    assert not stopper.is_alive() and not queue._worker.is_alive()
    assert queue.offer('r2') is Admission.QUEUED, 'no fast path once stopped'
    assert recorder.applied() == ['r1']


def test_the_report_queue_loads_without_ros():
    code = ('import sys, andor_planner.ros.report_queue, andor_planner.ros.answers, '
            'andor_planner.ros.node_log, andor_planner.ros.long_lived; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "std_msgs", "rcl_interfaces", "diagnostic_msgs")))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == '[]', result.stdout

"""The reports waiting for the planner, the worker thread that applies them, and the fast
path that applies a lone report at once.

No ROS here: the node hands a `ReportQueue` the lock that guards its session, a function
that applies a batch, and one that tells when something else is due; the executor's report
callbacks `offer` reports, the worker applies them. Tested without a node (a report is any
value), like `coalescer`.

The rules, whatever thread a report arrives on:
* Reports are applied in arrival order, one batch at a time (at most `max_batch`: one
  journal fsync and one state publication per batch, and a bound on the delay a batch adds
  to the answer of its first report).
* `offer` never waits for the worker nor for the session's lock: a report that finds the
  node idle (nothing queued, nothing being applied, the lock free and `inline_ok()`) is
  applied at once on the caller's thread, since the hand-over to the worker would be most
  of its latency; otherwise it is queued; beyond `limit` queued it is refused, and the
  caller answers it as overloaded.
"""
from __future__ import annotations

import collections
import enum
import threading
from typing import Callable, Generic, Optional, TypeVar

#: Reports the worker applies in one go.
MAX_BATCH = 100

Report = TypeVar('Report')


class Admission(enum.Enum):
    """What `ReportQueue.offer` did with a report."""

    APPLIED = 'applied'     # applied at once, on the caller's thread
    QUEUED = 'queued'       # waits for the worker
    REFUSED = 'refused'     # the queue is full: the caller refuses it as overloaded


class ReportQueue(Generic[Report]):
    """Reports in arrival order, applied by a worker thread (or at once, when idle).

    `apply(batch)` is called with the session's `lock` held, for a batch of one or more
    reports (by the worker, or inline by `offer`); the worker then calls `after()`, under
    the lock too. `due_in()` says in how many seconds the worker has other work (<= 0: now;
    None: none): then it calls `after()` alone, without waiting for a report, so
    a held-back publication goes out. `inline_ok()` (called without the lock) says whether a lone
    report may be applied on the offering thread. An exception out of `apply` costs that
    batch: `on_error(err)` is told, and the worker goes on unless it returns False.
    """

    def __init__(self, lock: threading.Lock, apply: Callable[[list[Report]], None], *,
                 limit: int, max_batch: int = MAX_BATCH,
                 after: Callable[[], None] = lambda: None,
                 due_in: Callable[[], Optional[float]] = lambda: None,
                 inline_ok: Callable[[], bool] = lambda: True,
                 on_error: Callable[[Exception], bool] = lambda err: True):
        self.limit = limit
        self._lock = lock
        self._apply = apply
        self._max_batch = max_batch
        self._after = after
        self._due_in = due_in
        self._inline_ok = inline_ok
        self._on_error = on_error
        self._queue: collections.deque[Report] = collections.deque()
        self._changed = threading.Condition()
        # A batch is being applied (by the worker, or inline): the next one waits for it,
        # so reports keep their order.
        self._applying = False
        self._stopping = False
        self._worker: Optional[threading.Thread] = None

    def __len__(self) -> int:
        """Reports waiting for the worker."""
        return len(self._queue)

    def start(self, name: str = 'andor_planner reports') -> None:
        """Start the worker thread."""
        self._worker = threading.Thread(target=self._work, name=name, daemon=True)
        self._worker.start()

    def stop(self) -> None:
        """Stop the worker (reports still queued are dropped, unapplied) and wait for it
        to finish the batch it is applying."""
        with self._changed:
            self._stopping = True
            self._changed.notify()
        if self._worker is not None:
            self._worker.join()

    def wake(self) -> None:
        """Something became due earlier than `due_in()` said: the worker looks again."""
        with self._changed:
            self._changed.notify()

    def offer(self, report: Report) -> Admission:
        """Take one report; never waits for the worker nor for the lock."""
        with self._changed:
            inline = (not self._queue and not self._applying and not self._stopping
                      and self._inline_ok() and self._lock.acquire(blocking=False))
            if inline:
                self._applying = True
            elif len(self._queue) < self.limit:
                self._queue.append(report)
                self._changed.notify()
                return Admission.QUEUED
            else:
                return Admission.REFUSED
        try:
            self._apply([report])
        except Exception as err:  # noqa: B902 - a bug must cost one report, not the node
            self._on_error(err)
        finally:
            self._lock.release()
            self._done_applying()
        return Admission.APPLIED

    def _work(self) -> None:
        while True:
            batch = self._next_batch()
            if batch is None:
                return
            try:
                with self._lock:
                    if batch:
                        self._apply(batch)
                    self._after()
            except Exception as err:  # noqa: B902 - a bug must cost one batch, not the node
                if not self._on_error(err):
                    return
            finally:
                self._done_applying()

    def _done_applying(self) -> None:
        """A turn is over: reports queued meanwhile go to the worker."""
        with self._changed:
            self._applying = False
            self._changed.notify()

    def _next_batch(self) -> Optional[list[Report]]:
        """Wait until reports are queued or other work is due; take up to max_batch
        reports (maybe none). None: stopping."""
        with self._changed:
            while not self._stopping:
                due: Optional[float] = None
                if not self._applying:      # else the one applying notifies when done
                    if self._queue:
                        break
                    due = self._due_in()
                    if due is not None and due <= 0:
                        break
                self._changed.wait(due)
            if self._stopping:
                return None
            self._applying = True
            return [self._queue.popleft()
                    for _ in range(min(len(self._queue), self._max_batch))]

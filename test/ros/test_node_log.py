"""The node's log lines about the run and its garbage-collector freezing, without ROS: the
lines go to lists, the clock is the test's."""
from __future__ import annotations

import gc

from andor_planner.core.outcomes import Outcome, Rejection, RejectionCode
from andor_planner.ros.long_lived import LongLivedFreezer
from andor_planner.ros.node_log import RejectionLog


class Clock:
    def __init__(self) -> None:
        self.now = 1000.2

    def __call__(self) -> float:
        return self.now


def rejected(name: str) -> Outcome:
    return Outcome.rejected('node', name, None, Rejection(RejectionCode.UNKNOWN_NAME,
                                                          'no such node'))


def test_rejections_beyond_the_rate_are_counted_in_one_line_the_next_second():
    clock, lines = Clock(), []
    log = RejectionLog(lines.append, per_second=3, clock=clock)
    for i in range(10):
        log.rejected('solved_nodes', rejected(f'n{i}'))
    assert lines == [f"solved_nodes: rejected 'n{i}' [unknown_name]: no such node"
                     for i in range(3)]
    clock.now += 1.0
    log.rejected('solved_nodes', rejected('late'))
    assert lines[3:] == ['7 more rejected report(s) in one second, not logged one by one '
                         '(each is on ~/events)',
                         "solved_nodes: rejected 'late' [unknown_name]: no such node"]


def test_a_quiet_second_says_nothing_of_skipped_rejections():
    clock, lines = Clock(), []
    log = RejectionLog(lines.append, per_second=3, clock=clock)
    log.rejected('undo', rejected('a'))
    clock.now += 5.0
    log.rejected('undo', rejected('b'))
    assert len(lines) == 2 and 'more rejected' not in ' '.join(lines)


def test_the_freezer_freezes_a_run_once_and_collects_the_old_one_on_a_switch():
    gc.unfreeze()
    try:
        freezer, run, other = LongLivedFreezer(), object(), object()
        freezer.hold(run)
        frozen = gc.get_freeze_count()
        assert frozen > 0
        garbage = [[i] for i in range(1000)]
        freezer.hold(run)                   # the same run: nothing new is frozen
        assert gc.get_freeze_count() == frozen
        del garbage
        freezer.hold(other)                 # a switch: thawed, collected, frozen again
        assert 0 < gc.get_freeze_count() <= frozen + 10
    finally:
        gc.unfreeze()

"""The example executor in this process, beside a real planner node: it follows the answers
to its reports by their codes, and sends again what the planner refused as overloaded."""
from __future__ import annotations

import json

from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import NODE
from andor_planner.ros.example_executor import ExampleExecutor, report_payload
from andor_planner.ros.planner_node import MAX_BATCH

from reliability_harness import add_to, EventLog
from ros_harness import TIMEOUT


def test_reports_refused_as_overloaded_are_sent_again_and_the_task_is_done(ros):
    # A queue of one; /diagnostics rarely, as its timer would wait for the lock held below.
    node = ros.planner(report_queue_limit=1, diagnostics_period=60.0)
    log = add_to(ros, EventLog(context=ros.context))
    probe = ros.probe()
    # The worker is busy (held off by taking the node's session lock, as a long batch or a
    # slow journal disk holds it) and its queue is full of junk.
    with node._lock:
        for i in range(MAX_BATCH + 3):
            probe.send(NODE, f'absent_{i}')
        executor = add_to(ros, ExampleExecutor(['robot'], 0.01, exit_when_solved=True,
                                               context=ros.context))
        # It confirms the offered leaves; all are refused, and sent again, and refused.
        leaves = {report_payload(item['name'], item['graph'])
                  for item in probe.feasible['feasible'] if item['kind'] == NODE}
        assert len(leaves) == 3

        def refused_twice():
            refused = [e['name'] for e in log.events
                       if e['code'] == RejectionCode.OVERLOADED]
            return all(refused.count(leaf) >= 2 for leaf in leaves)
        with log.changed:
            assert log.changed.wait_for(refused_twice, TIMEOUT), log.events[-10:]
        assert executor.resent >= 3
    # The worker is free: the executor's reports get through and it plays to the end.
    probe.wait_for(lambda: probe.feasible['solved'], 'the executor solving the task',
                   timeout=3 * TIMEOUT)
    probe.wait_for(lambda: executor.done, 'the executor seeing it solved')
    accepted = [e for e in log.events if e['accepted']]
    assert {e['name'] for e in accepted if e['action'] == NODE} >= {
        json.loads(leaf)['name'] for leaf in leaves}
    assert all(e['agent'] == 'robot' for e in accepted if e['action'] == 'hyperarc')


def test_a_failed_action_is_tried_again_until_the_planner_blocks_it(ros):
    # Three failures block a hyper-arc; every action of this executor fails.
    ros.planner(failures_to_block=3)
    log = add_to(ros, EventLog(context=ros.context))
    probe = ros.probe()
    executor = add_to(ros, ExampleExecutor(['robot'], 0.01, fail_probability=1.0,
                                           context=ros.context))

    def failures() -> list[tuple[str, str]]:
        return [(e['graph'], e['name']) for e in log.events
                if e['action'] == 'failed' and e['accepted']]
    with log.changed:
        assert log.changed.wait_for(lambda: len(failures()) >= 3, TIMEOUT), log.events[-10:]
    first = failures()[0]
    # The planner kept offering it, so the executor tried it again, twice; then it was
    # blocked, and never failed a fourth time.
    assert failures()[:3] == [first] * 3
    graph, name = first
    probe.wait_for(lambda: any((b['graph'], b['name'], b['failures']) == (graph, name, 3)
                               for b in probe.feasible['blocked']), f'{name} blocked')
    assert executor.retried >= 2
    probe.wait_for(lambda: probe.next_action['robot'] != f'{graph}:{name}',
                   'the next action moving on from the blocked arc')
    assert failures().count(first) == 3


def test_with_exit_when_solved_a_dead_end_ends_the_executor(ros):
    ros.planner()
    probe = ros.probe()
    # Every action of both agents fails, and one failure blocks an arc: a dead end.
    executor = add_to(ros, ExampleExecutor(['robot', 'human'], 0.01, exit_when_solved=True,
                                           fail_probability=1.0, context=ros.context))
    probe.wait_for(lambda: probe.feasible['dead_end'], 'the dead end')
    probe.wait_for(lambda: executor.done, 'the executor giving up')
    assert executor.dead_end == probe.feasible['dead_end_reason']
    assert not probe.feasible['solved']

"""The rejections the node makes itself carry their codes on ~/events, through real DDS.

The core's codes (unknown_name, ambiguous, not_feasible, unknown_agent, ...) are checked in
test_ros_node.py's rejection table; journal_error, which needs a journal that fails while the
node runs, in test_reliability_journal.py. Here: a message the node cannot read (malformed)
and a report queue that is full (overloaded).
"""
from __future__ import annotations

import json

from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import NODE
from andor_planner.core.reports import MAX_REPORT_BYTES
from andor_planner.core.session import Session
from andor_planner.ros.planner_node import MAX_BATCH
from andor_planner.ros.share import default_graph_path
from andor_planner.ros.wire import serialized_string

from reliability_harness import add_to, EventLog
from ros_harness import assert_probe_matches, ExpectedState, SOURCE

SEED = default_graph_path()


def test_messages_the_node_cannot_read_are_malformed(ros):
    ros.planner()
    log = add_to(ros, EventLog(context=ros.context))
    probe = ros.probe()
    expected = ExpectedState(Session(load_graph(SEED)))
    unreadable = [b'\x07\x07',                                             # not CDR
                  b'\x00\x01\x00\x00\xff\xff\xff\x7fLeg1_T\x00',           # length past end
                  serialized_string(b'a' * (MAX_REPORT_BYTES + 1))]        # above the limit
    for number, serialized in enumerate(unreadable, start=1):
        probe.publishers_by_kind[NODE].publish(serialized)
        [event] = log.wait_count(number, 'the answer')[number - 1:]
        assert event['accepted'] is False and event['code'] == RejectionCode.MALFORMED, event
        assert event['source'] == SOURCE[NODE] and event['revision'] == 1, event
    assert json.loads(probe.call('get_plan').message) == expected.plan()
    assert_probe_matches(probe, expected, 'after the unreadable messages')


def test_a_full_report_queue_refuses_with_overloaded_and_applies_nothing(ros):
    # A queue of one; /diagnostics rarely, as its timer would wait for the lock held below.
    node = ros.planner(report_queue_limit=1, diagnostics_period=60.0)
    log = add_to(ros, EventLog(context=ros.context))
    probe = ros.probe()
    expected = ExpectedState(Session(load_graph(SEED)))
    # Enough unknown names to fill whatever batch the worker takes and the queue behind
    # it; the good report after them then finds the queue full.
    junk = [f'absent_{i}' for i in range(MAX_BATCH + 3)]
    good = 'Plate_initialPose'
    # The worker is busy: held off here by taking the node's session lock, as a long batch
    # or a slow journal disk holds it. The executor must refuse without waiting for it.
    with node._lock:
        for name in junk + [good]:
            probe.send(NODE, name)
        with log.changed:
            assert log.changed.wait_for(
                lambda: any(e['name'] == good for e in log.events), 20.0), \
                f'no answer to {good} while the worker was busy: {log.events}'
        [refused] = [e for e in log.events if e['name'] == good]
    assert refused['accepted'] is False and refused['code'] == RejectionCode.OVERLOADED
    assert 'overloaded' in refused['reason'] and refused['revision'] == 1, refused

    # Every message answered exactly once; the ones the queue took, by the core.
    events = log.wait_count(len(junk) + 1, 'an answer per message')
    assert sorted(e['name'] for e in events) == sorted(junk + [good])
    overloaded = [e for e in events if e['code'] == RejectionCode.OVERLOADED]
    assert all(e['accepted'] is False for e in events)
    assert len(overloaded) >= 3 and refused in overloaded
    assert json.loads(probe.call('get_plan').message) == expected.plan()
    assert_probe_matches(probe, expected, 'nothing applied')

    # Sent again once the worker is free, it is accepted.
    [outcome] = expected.session.submit(NODE, good)
    assert probe.send_and_wait_event(NODE, good) == expected.event(outcome, SOURCE[NODE])
    assert_probe_matches(probe, expected, 'the report sent again')

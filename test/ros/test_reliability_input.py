"""Hostile input on the report topics: whatever bytes arrive, the answer is an event with a
code and a reason, and the state moves only by the reports the core accepts.

Messages are published serialized (`Publisher.publish(bytes)`), so the node gets exactly the
bytes chosen here: invalid UTF-8, broken CDR, strings far above the size limit. A parallel
core session, fed the same payloads, says what the node must answer.
"""
from __future__ import annotations

import json

import pytest

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import NODE
from andor_planner.core.problems import ReportFormatError
from andor_planner.core.reports import MAX_REPORT_BYTES, MAX_REPORT_ITEMS
from andor_planner.core.session import Session
from andor_planner.ros.wire import report_payload, serialized_string as cdr

from reliability_harness import add_to, EventLog
from ros_harness import assert_code, assert_probe_matches, ExpectedState, Probe, SOURCE


class Bench:
    """A planner node with a journal, a probe, an event log and the core's parallel run."""

    def __init__(self, ros, tmp_path):
        self.top = write_table(str(tmp_path / 'graph'), 2, hierarchical=True)
        ros.planner(graph_file=self.top, journal_file=str(tmp_path / 'journal.jsonl'))
        self.log = add_to(ros, EventLog(context=ros.context))
        self.probe: Probe = ros.probe()
        self.log.wait_count(0, 'connected')
        self.expected = ExpectedState(Session(load_graph(self.top)))

    def core_answer(self, kind: str, serialized: bytes):
        """What the core makes of the message: its outcomes, or the reason the node's
        translation refuses it before the core sees it."""
        try:
            payload = report_payload(serialized)
        except ReportFormatError as err:
            return f'malformed report: {err}'
        return self.expected.session.submit(kind, payload)

    def send(self, kind: str, serialized: bytes) -> list[dict]:
        """Send one message; return its events once all have come, after checking them and
        the state against the core."""
        before = len(self.log.events)
        revision = self.expected.planner.revision
        published = self.probe.feasible_count
        answer = self.core_answer(kind, serialized)
        self.probe.publishers_by_kind[kind].publish(serialized)
        count = 1 if isinstance(answer, str) else len(answer)
        events = self.log.wait_count(before + count, f'the events of {serialized[:80]!r}')
        events = events[before:before + count]
        if isinstance(answer, str):
            [event] = events
            assert event['accepted'] is False and event['reason'] == answer, event
            assert event['code'] == RejectionCode.MALFORMED, event
        else:
            assert events == [self.expected.event(o, SOURCE[kind]) for o in answer]
        accepted = sum(e['accepted'] for e in events)
        # Unchanged, or moved by exactly the accepted report(s): one revision each.
        assert self.expected.planner.revision == revision + accepted
        plan = json.loads(self.probe.call('get_plan').message)
        assert plan == self.expected.plan(), 'get_plan differs from the core'
        if accepted:
            assert_probe_matches(self.probe, self.expected, f'after {serialized[:80]!r}')
        else:
            assert self.probe.feasible_count == published, 'a rejection republished'
            assert self.probe.feasible == self.expected.feasible()
        return events


@pytest.fixture
def bench(ros, tmp_path) -> Bench:
    return Bench(ros, tmp_path)


def unread(serialized: bytes) -> bool:
    """Whether the node refuses the message before the core sees it."""
    try:
        report_payload(serialized)
    except ReportFormatError:
        return True
    return False


# ----------------------------------------------------------------------------------------
MALFORMED, UNKNOWN_NAME = RejectionCode.MALFORMED, RejectionCode.UNKNOWN_NAME
HOSTILE = [
    ('binary junk', cdr(bytes(range(128, 256))), MALFORMED),
    ('a NUL inside', cdr(b'Leg1_T\x00Leg2_T'), MALFORMED),
    ('not CDR at all', b'\x07\x07', MALFORMED),
    ('a CDR length past the end', b'\x00\x01\x00\x00\xff\xff\xff\x7fLeg1_T\x00', MALFORMED),
    ('one byte above the limit', cdr(b'a' * (MAX_REPORT_BYTES + 1)), MALFORMED),
    ('a megabyte', cdr(b'[' * (1 << 20)), MALFORMED),
    ('deeply nested lists', cdr(b'[' * 30000 + b']' * 30000), MALFORMED),
    ('deeply nested objects', cdr(b'{"name":' * 6000 + b'"x"' + b'}' * 6000), MALFORMED),
    ('a number', cdr(b'5'), UNKNOWN_NAME),
    ('JSON null in a list', cdr(b'[null]'), MALFORMED),
    ('a name that is a list', cdr(b'{"name": ["Leg1_T"]}'), MALFORMED),
    ('an unknown key', cdr(b'{"name": "Leg1_T", "scope": "TableAssembly"}'), MALFORMED),
    ('a graph that is an object', cdr(b'{"name": "Leg1_T", "graph": {}}'), MALFORMED),
    ('an empty list', cdr(b'[]'), MALFORMED),
    ('a list above the item limit',
     cdr(json.dumps(['Leg1_T'] * (MAX_REPORT_ITEMS + 1)).encode()), MALFORMED),
    ('a name with a space', cdr(b'Leg1 T'), MALFORMED),
    ('a name with a newline', cdr(b'"Leg1_T\\n"'), MALFORMED),
    ('a zero-width space', cdr('Leg1_T\u200b'.encode()), MALFORMED),
    ('a lone surrogate', cdr(b'"\\ud800"'), MALFORMED),
    ('a unicode name', cdr('Tisch_f\u00fc\u00dfe_\U0001f916'.encode()), UNKNOWN_NAME),
    ('a name above the name limit', cdr(b'L' * 600), MALFORMED),
]


@pytest.mark.parametrize('case, serialized, code', HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_messages_are_rejected_with_a_code_and_change_nothing(bench, case,
                                                                      serialized, code):
    [event] = bench.send(NODE, serialized)
    assert event['accepted'] is False and event['reason'], case
    if unread(serialized):
        assert event['code'] == code, case          # the node's own rejection
    else:
        assert_code(event, code)                    # the core's
    # ... and the node still takes a good report.
    [event] = bench.send(NODE, cdr(b'Leg1_T'))
    assert event['accepted'], event


def test_a_list_of_a_thousand_unknown_names_is_a_thousand_rejections(bench):
    names = [f'no_such_node_{i}' for i in range(MAX_REPORT_ITEMS)]
    events = bench.send(NODE, cdr(json.dumps(names).encode()))
    assert [e['name'] for e in events] == names
    assert not any(e['accepted'] for e in events)
    for event in events:
        assert_code(event, UNKNOWN_NAME)

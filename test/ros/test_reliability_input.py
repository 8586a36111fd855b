"""Hostile input on the report topics: whatever bytes arrive, the answer is an event with a
code and a reason, and the state moves only by the reports the core accepts.

Messages are published serialized (`Publisher.publish(bytes)`), so the node gets exactly the
bytes chosen here: invalid UTF-8, broken CDR, strings far above the size limit. A parallel
core session, fed the same payloads, says what the node must answer.
"""
from __future__ import annotations

import json

from hypothesis import given, HealthCheck, Phase, settings, strategies as st
import pytest

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import HYPERARC, NODE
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


# ----------------------------------------------------------------------------------------
# Property: any message, any moment.
def _names(top: str) -> list[str]:
    graph = load_graph(top)
    return sorted({n.name for n in graph.nodes} | {a.name for a in graph.arcs})


def _json_values(names: list[str]) -> st.SearchStrategy:
    leaves = (st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
              | st.text(max_size=12) | st.sampled_from(names))
    keys = st.sampled_from(['name', 'graph', 'agent', 'scope']) | st.text(max_size=6)
    return st.recursive(leaves, lambda children: st.lists(children, max_size=6)
                        | st.dictionaries(keys, children, max_size=4), max_leaves=12)


def _wrong_but_plausible(names: list[str], scopes: list[str]) -> st.SearchStrategy:
    """Objects made of the graph's own names, scopes and agents, in any combination."""
    return st.fixed_dictionaries({'name': st.sampled_from(names)}, optional={
        'graph': st.sampled_from(scopes) | st.text(max_size=8),
        'agent': st.sampled_from(['robot', 'human', 'nobody'])}).map(json.dumps)


@st.composite
def messages(draw, bench: Bench) -> tuple[str, bytes]:
    """A message for either topic: a quarter of them the right report (on the right topic
    or not), the rest junk and wrong reports. What is offered depends on the run so far:
    Hypothesis wants the same draws whatever the state, so everything is drawn every time
    and the state only picks among what was drawn."""
    names = _names(bench.top)
    scopes = [inst.scope for inst in load_graph(bench.top).instances]
    kind = draw(st.sampled_from([NODE, HYPERARC]))
    right, pick, right_topic = draw(st.integers(0, 3)) == 0, draw(st.integers(0, 63)), \
        draw(st.booleans())
    junk = draw(st.one_of(
        st.binary(max_size=48),                                          # not CDR
        st.binary(max_size=48).map(cdr),                                 # not UTF-8
        st.text(max_size=30).map(lambda t: cdr(t.encode('utf-8', 'surrogatepass'))),
        _json_values(names).map(lambda v: cdr(json.dumps(v).encode())),
        _wrong_but_plausible(names, scopes).map(lambda t: cdr(t.encode())),
        st.sampled_from(names).map(lambda n: cdr(n.encode())),
        st.integers(MAX_REPORT_BYTES - 12, MAX_REPORT_BYTES + 12).map(
            lambda n: cdr(b'[' * (n - 2) + b'[]')),                    # at the size limit
        st.integers(MAX_REPORT_ITEMS + 1, 3 * MAX_REPORT_ITEMS).map(    # over the item limit
            lambda n: cdr(json.dumps(['?'] * n).encode())),
    ))
    offered = [item for item, _ in bench.expected.planner.feasible()]
    if right and offered:
        item = offered[pick % len(offered)]
        return (item.kind if right_topic else kind,
                cdr(json.dumps({'name': item.name, 'graph': item.scope}).encode()))
    return kind, junk


def test_any_message_is_answered_and_moves_the_state_by_exactly_what_it_accepted(bench):
    accepted = []

    # The node's state carries over from one example to the next, so an example cannot be
    # replayed or shrunk: generate only, and report the failing example as it came.
    @settings(max_examples=200, deadline=None, derandomize=True, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(st.data())
    def throw(data):
        for _ in range(data.draw(st.integers(1, 3))):
            if data.draw(st.integers(0, 15)) == 0:       # now and then, start over
                assert bench.probe.call('reset').success
                bench.expected.session.reset()
                continue
            kind, serialized = data.draw(messages(bench))
            accepted.extend(e for e in bench.send(kind, serialized) if e['accepted'])

    throw()
    assert accepted, 'no example moved the state: the property was never put to the test'

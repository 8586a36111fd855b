"""Property: any message, at any moment, is answered and moves the state by exactly what the
core accepts (Hypothesis; skipped with a message where Hypothesis is not installed, so a
`colcon test` without it still runs every other test)."""
from __future__ import annotations

import json

import pytest

pytest.importorskip('hypothesis', reason='the property tests need the hypothesis module '
                    '(pip install hypothesis, or apt install python3-hypothesis)')

from hypothesis import given, HealthCheck, Phase, settings, strategies as st  # noqa: E402

from andor_planner.core.graph import load_graph  # noqa: E402
from andor_planner.core.planner import HYPERARC, NODE  # noqa: E402
from andor_planner.core.reports import MAX_REPORT_BYTES, MAX_REPORT_ITEMS  # noqa: E402
from andor_planner.ros.wire import serialized_string as cdr  # noqa: E402

from test_reliability_input import Bench  # noqa: E402


@pytest.fixture(name='bench')
def bench_fixture(ros, tmp_path) -> Bench:
    return Bench(ros, tmp_path)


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

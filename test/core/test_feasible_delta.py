"""The feasible document written item by item, and its deltas.

`FeasibleWriter.text` must be the very text of ``dumps(feasible_document(planner))``, and
every delta applied to the document before it must give the document after it, whatever
the run goes through: reports off the cheapest path, failures, an absent agent, a dead
end, undo and reset, decimal costs.
"""
from __future__ import annotations

import json
import random

import pytest

from andor_planner.core.agents import AgentConfig
from andor_planner.core.documents import dumps, feasible_document, plan_summary
from andor_planner.core.feasible_delta import (apply_delta, FeasibleWriter,
                                               SCHEMA_FEASIBLE_DELTA, STATUS_KEYS)
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.items import HYPERARC
from andor_planner.core.planner import Planner
from andor_planner.core.policy import cheapest

# Dyadic decimals: exact as JSON floats, so a client's sums are exact too.
DECIMAL_GRAPH = """Decimal 5 Goal
Goal 0.5
A 0.25
B 1.5
C 0.75
D 0
h1 2 Goal 1.25 - A B
h2 2 Goal 0.5 - C D
h3_human 2 Goal 2.5 - A D
"""


def write(planner: Planner, writer: FeasibleWriter) -> str:
    return writer.text(plan_summary(planner, planner.plan()))


def step(planner: Planner, rng: random.Random) -> None:
    """One change a client could make: mostly the cheapest report, sometimes another
    offered item, a failure, an agent leaving or coming back, an undo or a reset."""
    offers = planner.feasible()
    roll = rng.random()
    if roll < 0.05 and planner.history:
        planner.undo()
    elif roll < 0.07:
        planner.reset()
    elif roll < 0.1:
        agent = rng.choice(planner.agents.agents)
        planner.set_availability(agent, not planner.agent_available(agent), 'break')
    elif offers:
        best = cheapest(offers)
        item = best[0] if best is not None and roll < 0.8 else rng.choice(offers)[0]
        if item.kind == HYPERARC and rng.random() < 0.1:
            planner.report_failure(item.name, item.scope, None, 'slipped')
        else:
            planner.report(item.kind, item.name, item.scope)
    elif planner.history:
        planner.undo()


def graphs(tmp_path) -> list[str]:
    decimal = tmp_path / 'Decimal.txt'
    decimal.write_text(DECIMAL_GRAPH)
    return [write_table(str(tmp_path / 'flat'), 6),
            write_table(str(tmp_path / 'hier'), 4, hierarchical=True), str(decimal)]


@pytest.mark.parametrize('which', range(3))
@pytest.mark.parametrize('seed', range(4))
def test_text_is_the_document_and_deltas_lead_from_each_to_the_next(tmp_path, which, seed):
    planner = Planner(load_graph(graphs(tmp_path)[which]))
    writer = FeasibleWriter(planner)
    rng = random.Random(seed)
    shown = json.loads(write(planner, writer))
    first = json.loads(writer.delta())
    assert first['base_revision'] is None, 'no document before the first'
    assert apply_delta({}, first) == shown
    for _ in range(60):
        step(planner, rng)
        text = write(planner, writer)
        assert text == dumps(feasible_document(planner))
        delta = json.loads(writer.delta())
        assert delta['schema'] == SCHEMA_FEASIBLE_DELTA
        assert delta['base_revision'] == shown['revision']
        shown_next = json.loads(text)
        assert apply_delta(shown, delta) == shown_next
        shown = shown_next


@pytest.mark.parametrize('options', [
    {}, {'auto_solve_parents': True}, {'lower_leaves': 'report'},
    {'agents': AgentConfig(human=None)}, {'agents': AgentConfig(human='robot')}])
@pytest.mark.parametrize('which', range(3))
def test_the_summary_counted_without_the_plan_is_the_plans(tmp_path, which, options):
    """~/feasible's progress and human_needed, counted from the plan's order without its
    steps, say what the plan itself says, all through a run that goes off the cheapest
    path, fails, loses an agent, undoes, resets and gets solved."""
    planner = Planner(load_graph(graphs(tmp_path)[which]), **options)
    rng = random.Random(which)
    for _ in range(80):
        plan = planner.plan()
        assert plan_summary(planner) == plan_summary(planner, plan)
        if planner.solved:
            planner.reset()
        step(planner, rng)


def test_solving_a_step_of_the_best_plan_changes_few_items_of_a_delta(tmp_path):
    """Every cost falls with the remaining cost, but regrets stay: the delta of a report on
    a 200-leg table names the items it touched, not the 200 others."""
    planner = Planner(load_graph(write_table(str(tmp_path / 'flat'), 200)))
    writer = FeasibleWriter(planner)
    write(planner, writer)
    item, _ = cheapest(planner.feasible())
    assert planner.report(item.kind, item.name, item.scope).accepted
    full = write(planner, writer)
    delta = json.loads(writer.delta())
    assert len(delta['removed']) + len(delta['added']) + len(delta['changed']) <= 3
    assert len(json.dumps(delta)) * 20 < len(full)


def test_a_delta_that_does_not_follow_the_document_is_refused(tmp_path):
    planner = Planner(load_graph(graphs(tmp_path)[0]))
    writer = FeasibleWriter(planner)
    before = json.loads(write(planner, writer))
    item, _ = cheapest(planner.feasible())
    planner.report(item.kind, item.name, item.scope)
    write(planner, writer)
    item, _ = cheapest(planner.feasible())
    planner.report(item.kind, item.name, item.scope)
    write(planner, writer)
    skipped = json.loads(writer.delta())
    with pytest.raises(ValueError, match='delta from revision'):
        apply_delta(before, skipped)
    with pytest.raises(ValueError, match='not a feasible delta'):
        apply_delta(before, before)


def test_a_full_delta_replaces_everything_and_status_keys_are_the_documents(tmp_path):
    planner = Planner(load_graph(graphs(tmp_path)[1]))
    writer = FeasibleWriter(planner)
    write(planner, writer)
    item, _ = cheapest(planner.feasible())
    planner.report(item.kind, item.name, item.scope)
    doc = json.loads(write(planner, writer))
    full = json.loads(writer.delta(full=True))
    assert full['base_revision'] is None and not full['removed'] and not full['changed']
    assert apply_delta({'revision': -5, 'feasible': [{'kind': 'node'}]}, full) == doc
    assert set(doc) == {'schema', 'feasible', *STATUS_KEYS}

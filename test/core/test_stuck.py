"""A dead end told as it is: ~/feasible's ``stuck`` object and its progress.

On the shipped table assembly: the robot fails the first leg's ways and the human is marked
away (only waiting for the human), or the human's way fails too (a dead end as things
stand). No completion is claimed at a dead end; the headline is one plain sentence in the
task's words; the chain holds the whole reason; the remedies are what really helps (each is
tried here on the planner itself).
"""
from __future__ import annotations

import json
import random
import re
import tempfile

import pytest

from andor_planner.core.documents import dumps, feasible_document
from andor_planner.core.feasible_delta import apply_delta, FeasibleWriter
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.items import HYPERARC, NODE
from andor_planner.core.plan import plan_extent
from andor_planner.core.planner import Planner
from andor_planner.core.policy import cheapest

from planner_snapshots import LEG1, SHIPPED

#: Up to the first leg's connection, where the robot's h2 and h3 and the human's h4_human
#: are the ways left (h2 and h5_human need Leg_initialPose, which h1 consumed).
TO_THE_LEG = [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'), (HYPERARC, 'h0'),
              (NODE, 'Plate_assemblyPose'), (HYPERARC, 'h1', LEG1),
              (NODE, 'Leg_middlePose', LEG1)]
#: A name with a scope (``Graph:arc``, ``TableAssembly:h1:...``).
SCOPED = re.compile(r'\w:\w')


def at_the_leg(failures_to_block: int = 1) -> Planner:
    p = Planner(load_graph(SHIPPED), failures_to_block=failures_to_block)
    for report in TO_THE_LEG:
        assert p.report(*report).accepted, report
    for _ in range(failures_to_block):
        assert p.report_failure('h3', LEG1, 'robot', 'grasp slipped').accepted
    assert not p.dead_end
    return p


def nesting(text: str) -> int:
    """The deepest level of brackets in text."""
    depth = deepest = 0
    for ch in text:
        depth += ch == '('
        deepest = max(deepest, depth)
        depth -= ch == ')'
    return deepest


def assert_plain(text: str) -> None:
    assert not SCOPED.search(text), text
    assert nesting(text) <= 1, text


def stuck(p: Planner) -> dict:
    return feasible_document(p)['stuck']


def test_not_stuck_no_stuck_object_and_a_true_fraction():
    p = at_the_leg()
    doc = feasible_document(p)
    assert doc['stuck'] is None and not doc['dead_end']
    progress = doc['progress']
    assert 0 < progress['fraction'] < 1
    total = progress['done'] + progress['remaining']
    assert progress['fraction'] == round(progress['done'] / total, 4)


@pytest.mark.parametrize('failures_to_block', [1, 2])
def test_the_human_away_is_waiting_for_the_human_not_a_dead_end(failures_to_block):
    p = at_the_leg(failures_to_block)
    assert p.set_availability('human', False, 'on a call').accepted
    doc = feasible_document(p)
    assert doc['dead_end'] is True                     # clients read these as before
    assert doc['dead_end_reason'] == p.dead_end_reason()
    assert doc['progress']['fraction'] is None         # no completion claimed
    assert doc['progress']['done'] == p.accepted_count and doc['progress']['remaining'] == 0
    s = doc['stuck']
    assert s['kind'] == 'waiting_for_agent'
    assert s['agent'] == 'human' and s['away_reason'] == 'on a call'
    assert s['waiting'] == 'waiting for the human: away, on a call'
    assert s['headline'] == ('ConnectLegPlate for h1 can no longer be finished: the robot '
                             'could not do h3, h2 and h5_human need Leg_initialPose, which '
                             'h1 used up, and the human is away (on a call).')
    assert_plain(s['headline'])
    assert s['remedies'][0] == {'action': 'agent_back', 'agent': 'human',
                                'text': 'the human comes back'}
    assert s['remedies'][-1]['action'] == 'reset'
    # The remedy is real: with the human back the task can be finished.
    assert p.set_availability('human', True).accepted
    assert not p.dead_end and stuck(p) is None


def test_the_whole_chain_in_plain_lines_from_the_table_down_to_the_leg():
    p = at_the_leg()
    assert p.set_availability('human', False, 'on a call').accepted
    chain = stuck(p)['chain']
    assert chain == [
        'Table_FinalPose can no longer be produced: h3 needs Leg2_Plate_connected.',
        'Leg2_Plate_connected can no longer be produced: h2 needs Leg1_Plate_connected.',
        'Leg1_Plate_connected can no longer be produced: h1 needs ConnectLegPlate for h1 '
        'to be finished.',
        'ConnectLegPlate for h1 can no longer be finished: the robot could not do h3; h2 and '
        'h5_human need Leg_initialPose, which h1 used up; the human is away (on a call), and '
        'h4_human is theirs.']
    for line in chain:
        assert_plain(line)


@pytest.mark.parametrize('failures_to_block', [1, 2])
def test_the_human_failing_too_is_a_dead_end_with_undo_and_reset(failures_to_block):
    p = at_the_leg(failures_to_block)
    for _ in range(failures_to_block):
        assert p.report_failure('h4_human', LEG1, 'human', 'no glue').accepted
    doc = feasible_document(p)
    assert doc['dead_end'] and doc['progress']['fraction'] is None
    s = doc['stuck']
    assert s['kind'] == 'dead_end' and 'agent' not in s and 'waiting' not in s
    assert s['headline'] == ('ConnectLegPlate for h1 can no longer be finished: the robot '
                             'could not do h3, the human could not do h4_human, and h2 and '
                             'h5_human need Leg_initialPose, which h1 used up.')
    assert_plain(s['headline'])
    assert [r['action'] for r in s['remedies']] == ['undo_failure', 'reset']
    undo = s['remedies'][0]
    assert (undo['graph'], undo['name'], undo['agent']) == (LEG1, 'h4_human', 'human')
    assert_plain(undo['text'])
    # Undo takes back the failure the remedy names: no dead end any more.
    assert p.undo().accepted and not p.dead_end and stuck(p) is None


def test_away_and_failed_both_a_dead_end_the_agents_return_would_not_end():
    p = at_the_leg()
    assert p.report_failure('h4_human', LEG1, 'human', 'no glue').accepted
    assert p.set_availability('human', False, 'break').accepted
    s = stuck(p)
    assert s['kind'] == 'dead_end'
    assert all(r['action'] != 'agent_back' for r in s['remedies'])
    # Availability is no report: the failure is still the last one, and undo can take it.
    assert [r['action'] for r in s['remedies']] == ['undo_failure', 'reset']
    assert p.set_availability('human', True).accepted and p.dead_end


def test_asking_whether_an_agent_would_help_leaves_the_state_as_it_was():
    p = at_the_leg()
    assert p.set_availability('human', False, 'on a call').accepted
    assert p.set_availability('robot', False, 'battery').accepted
    before = dumps(feasible_document(p, p.plan()))
    revision, offers = p.revision, list(p.feasible())
    assert p.dead_end_if_available(['human']) is True      # the robot is away too
    assert p.dead_end_if_available(['robot']) is True      # h4_human is the human's
    assert p.dead_end_if_available(['human', 'robot']) is False
    assert p.revision == revision and p.feasible() == offers
    assert p.unavailable_agents == {'human': 'on a call', 'robot': 'battery'}
    assert list(p.unavailable_agents) == ['human', 'robot']
    assert dumps(feasible_document(p, p.plan())) == before
    assert stuck(p)['kind'] == 'dead_end'      # no one agent's return is enough


def test_the_node_s_writer_and_the_delta_carry_the_stuck_object():
    """The node publishes FeasibleWriter.text (state_out): the same document."""
    p = at_the_leg()
    writer = FeasibleWriter(p)
    summary = {'progress': {'done': p.accepted_count, 'remaining': 0, 'fraction': 1.0},
               'human_needed': False}
    before = json.loads(writer.text(summary))
    assert before['stuck'] is None
    assert p.set_availability('human', False, 'on a call').accepted
    remaining, human = plan_extent(p, p.agents.human)
    summary = {'progress': {'done': p.accepted_count, 'remaining': remaining,
                            'fraction': 1.0}, 'human_needed': human}
    text = json.loads(writer.text(summary))
    assert text['stuck'] == stuck(p) and text['progress']['fraction'] is None
    delta = json.loads(writer.delta())
    assert delta['stuck']['kind'] == 'waiting_for_agent'
    assert apply_delta(before, delta)['stuck'] == text['stuck']


def test_a_long_chain_names_the_first_cause_deep_below_the_reason_s_depth():
    """A 200-leg table: the first leg's trouble is 200 levels below the final node (the
    one-line reason stops after 3); the headline still names it, and the chain ends with it."""
    with tempfile.TemporaryDirectory() as folder:
        graph = load_graph(write_table(folder, 200, hierarchical=True))
    p = Planner(graph)
    while not p.dead_end:
        item, _ = cheapest(p.feasible())
        if item.kind == HYPERARC and p.arc_agent[item.id] == 'robot' and ':' in item.scope:
            assert p.report_failure(item.name, item.scope, 'robot', 'slipped').accepted
        else:
            assert p.report(item.kind, item.name, item.scope).accepted
        if p.accepted_count == 3 and p.agent_available('human'):
            assert p.set_availability('human', False, 'on a call').accepted
    s = stuck(p)
    assert s['kind'] == 'waiting_for_agent'
    assert s['headline'].startswith('ConnectLegPlate for h1 can no longer be finished: ')
    assert_plain(s['headline'])
    assert s['chain'][0].startswith('Table_FinalPose can no longer be produced')
    assert s['chain'][-1].startswith('ConnectLegPlate for h1 can no longer be finished')
    assert len(s['chain']) <= 42 and any(line.startswith('… ') for line in s['chain'])
    for line in s['chain']:
        assert_plain(line)


def test_random_runs_stuck_exactly_at_a_dead_end_and_its_kind_holds():
    """Whenever the run is at a dead end the document says so and no completion; a
    waiting_for_agent's agent, marked available, ends it; a dead_end's unavailable agents,
    each marked available, do not."""
    graph = load_graph(SHIPPED)
    checked = {'dead_end': 0, 'waiting_for_agent': 0}
    for seed in range(120):
        rng = random.Random(seed)
        p = Planner(graph, failures_to_block=rng.choice([1, 2]))
        for _ in range(60):
            if p.solved:
                break
            doc = feasible_document(p)
            assert (doc['stuck'] is not None) == p.dead_end
            if p.dead_end:
                s = doc['stuck']
                assert doc['progress']['fraction'] is None
                assert_plain(s['headline'])
                assert s['remedies'][-1] == {'action': 'reset',
                                             'text': 'reset the task and start again'}
                checked[s['kind']] += 1
                away = p.unavailable_agents
                if s['kind'] == 'waiting_for_agent':
                    assert s['agent'] in away
                    assert p.set_availability(s['agent'], True).accepted and not p.dead_end
                    break
                for agent, why in away.items():
                    assert p.set_availability(agent, True).accepted and p.dead_end
                    assert p.set_availability(agent, False, why).accepted
                break
            offers = p.feasible()
            item, _ = rng.choice(offers)
            roll = rng.random()
            if roll < 0.3 and item.kind == HYPERARC:
                p.report_failure(item.name, item.scope, None, 'slipped')
            elif roll < 0.4:
                agent = rng.choice(p.agents.agents)
                p.set_availability(agent, not p.agent_available(agent), 'a break')
            else:
                p.report(item.kind, item.name, item.scope)
    assert checked['dead_end'] > 5 and checked['waiting_for_agent'] > 5, checked


def test_names_stay_as_the_graph_writes_them(tmp_path):
    """A line starts with a node's name: not capitalised (names are case-sensitive)."""
    path = tmp_path / 'Shared.txt'
    path.write_text('Shared 4 r\nr 0\na 0\nb 0\nc 0\nh1 2 r 1 -\na\nb\nh2 1 a 1 -\nc\n'
                    'h3 1 b 1 -\nc\n')
    p = Planner(load_graph(str(path)))
    assert p.report(NODE, 'c').accepted and p.report(HYPERARC, 'h2').accepted
    s = stuck(p)
    assert s['kind'] == 'dead_end'
    assert s['headline'] == 'b can no longer be produced: h3 needs c, which h2 used up.'
    assert s['chain'] == ['r can no longer be produced: h1 needs b.',
                          'b can no longer be produced: h3 needs c, which h2 used up.']
    assert s['remedies'] == [{'action': 'reset', 'text': 'reset the task and start again'}]

"""Failures and agent availability: the plan moves to the best remaining alternative.

The golden trace of issue 8 on the shipped table assembly: the cheapest-first client's robot
fails h2 and then h3 in the first leg's ConnectLegPlate, the human is assigned h4_human
there, every cost is what exhaustive enumeration says, and the table gets finished.
"""
from __future__ import annotations

import random

import pytest

from andor_planner.core.documents import feasible_document
from andor_planner.core.graph import load_graph
from andor_planner.core.items import HYPERARC, NODE
from andor_planner.core.outcomes import RejectionCode as Code
from andor_planner.core.planner import FAILED, Planner
from andor_planner.core.policy import cheapest
from andor_planner.core.session import Session

from planner_snapshots import LEG1, LEG2, SHIPPED, snapshot
from test_costs_bruteforce import check_state

TOP = 'TableAssembly'


@pytest.fixture
def shipped() -> Planner:
    return Planner(load_graph(SHIPPED))


def assigned(planner: Planner) -> dict:
    return {agent: None if arc is None else planner.arc_item(arc).scoped_name
            for agent, arc in planner.assignments().items()}


def offered(planner: Planner) -> list[tuple[str, str, object]]:
    return [(item.kind, item.scoped_name, cost) for item, cost in planner.feasible()]


def test_golden_trace_robot_fails_h2_then_h3_and_the_human_finishes_the_leg(shipped):
    p = shipped
    to_fail = {(LEG1, 'h2'), (LEG1, 'h3')}
    trace = []
    while not p.solved:
        assert not p.dead_end, p.dead_end_reason()
        check_state(p)                          # costs equal the brute-force enumerator
        item, cost = cheapest(p.feasible())
        if (item.scope, item.name) in to_fail:
            to_fail.discard((item.scope, item.name))
            outcome = p.report_failure(item.name, item.scope, 'robot', 'grasp slipped')
            trace.append(('failed', item.scoped_name, cost, assigned(p)))
        else:
            outcome = p.report(item.kind, item.name, item.scope)
            trace.append((item.kind, item.scoped_name, cost, assigned(p)))
        assert outcome.accepted, outcome.reason
    robot, human = 'robot', 'human'
    assert [(k, n, c) for k, n, c, _ in trace] == [
        (NODE, f'{TOP}:Plate_initialPose', 4), (NODE, f'{TOP}:Leg1_initialPose', 4),
        (NODE, f'{TOP}:Leg2_initialPose', 4), (HYPERARC, f'{TOP}:h0', 4),
        (NODE, f'{TOP}:Plate_assemblyPose', 3),
        ('failed', f'{LEG1}:h2', 3),                 # the robot's h2 (cost 1) fails
        (HYPERARC, f'{LEG1}:h1', 5),                 # next best: h1 + h3 (cost 3)
        (NODE, f'{LEG1}:Leg_middlePose', 3),
        ('failed', f'{LEG1}:h3', 3),                 # h3 fails too
        (HYPERARC, f'{LEG1}:h4_human', 4),           # the person's h4_human (cost 2)
        (NODE, f'{LEG1}:Leg_Plate_Connected', 2), (NODE, f'{TOP}:Leg1_Plate_connected', 2),
        (HYPERARC, f'{LEG2}:h2', 2),                 # the other leg: h2 is fine there
        (NODE, f'{LEG2}:Leg_Plate_Connected', 1), (NODE, f'{TOP}:Leg2_Plate_connected', 1),
        (HYPERARC, f'{TOP}:h3', 1), (NODE, f'{TOP}:Table_FinalPose', 0)]
    # Right after each failure, who is told to do what.
    assert trace[5][3] == {robot: f'{LEG1}:h1', human: None}
    assert trace[8][3] == {robot: None, human: f'{LEG1}:h4_human'}
    assert p.solved


def test_a_failed_arc_is_blocked_its_children_kept_and_undo_brings_it_back(shipped):
    p = shipped
    for kind, name in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                       (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert p.report(kind, name).accepted
    before = snapshot(p)
    outcome = p.report_failure('h2', LEG1, reason='part missing')
    assert outcome.accepted and outcome.action == FAILED and outcome.agent == 'robot'
    assert (HYPERARC, f'{LEG1}:h2', 3) not in offered(p)
    # Children not consumed: the alternatives that share them are still offered.
    assert (HYPERARC, f'{LEG1}:h1', 5) in offered(p)
    assert (HYPERARC, f'{LEG1}:h5_human', 7) in offered(p)
    doc = feasible_document(p)
    assert doc['blocked'] == [{'graph': LEG1, 'name': 'h2', 'agent': 'robot',
                               'planned_agent': 'robot', 'reason': 'part missing',
                               'failures': 1}]
    assert doc['progress']['done'] == 4, 'a failure is no step done'
    again = p.report_failure('h2', LEG1)
    assert not again.accepted and again.code == Code.BLOCKED
    assert p.undo().accepted
    assert snapshot(p) == before


def test_a_blocked_arc_that_gets_done_anyway_is_followed(shipped):
    p = shipped
    for kind, name in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                       (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert p.report(kind, name).accepted
    assert p.report_failure('h2', LEG1).accepted
    outcome = p.report(HYPERARC, 'h2', LEG1, 'robot')       # a retry that worked
    assert outcome.accepted
    assert (NODE, f'{LEG1}:Leg_Plate_Connected', 2) in offered(p)


def test_failures_to_block_counts_repeated_failures(shipped):
    p = Planner(load_graph(SHIPPED), failures_to_block=2)
    for kind, name in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                       (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert p.report(kind, name).accepted
    first = p.report_failure('h2', LEG1)
    assert first.accepted and '1 of 2 failures' in first.reason
    assert (HYPERARC, f'{LEG1}:h2', 3) in offered(p), 'one failure of two: still offered'
    assert p.report_failure('h2', LEG1).accepted
    assert all(name != f'{LEG1}:h2' for _, name, _ in offered(p))


def test_the_last_way_blocked_is_a_dead_end_naming_the_failure(shipped):
    p = shipped
    assert p.report(NODE, 'Plate_initialPose').accepted
    assert p.report(NODE, 'Leg1_initialPose').accepted
    outcome = p.report_failure('h0', agent='robot', reason='plate jammed')
    assert outcome.accepted and p.dead_end
    assert 'h0 failed (robot: plate jammed)' in p.dead_end_reason()
    assert outcome.effects and 'dead end' in outcome.effects[0]


def test_an_unavailable_human_moves_the_work_to_the_robot_or_says_dead_end(shipped):
    p = shipped
    for report in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                   (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose'), (HYPERARC, 'h1', LEG1),
                   (NODE, 'Leg_middlePose', LEG1)]:
        assert p.report(*report).accepted, report
    assert p.report_failure('h3', LEG1).accepted
    assert assigned(p)['human'] == f'{LEG1}:h4_human'
    outcome = p.set_availability('human', False, 'stepped away')
    assert outcome.accepted and p.dead_end
    assert 'h4_human is for human, who is unavailable (stepped away)' in p.dead_end_reason()
    assert assigned(p) == {'robot': None, 'human': None}
    # Still reportable: a person who does it anyway is followed.
    assert (HYPERARC, f'{LEG1}:h4_human', None) in offered(p)
    assert p.set_availability('human', True).accepted and not p.dead_end
    assert assigned(p)['human'] == f'{LEG1}:h4_human'


def test_without_the_robot_the_table_cannot_be_finished(shipped):
    p = shipped
    for report in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                   (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert p.report(*report).accepted
    assert p.set_availability('robot', False, 'battery').accepted
    # The legs could be the human's (h5_human), but the table's last step, h3, is the
    # robot's and has no alternative: without the robot the task cannot be finished.
    assert p.dead_end and assigned(p) == {'robot': None, 'human': None}
    assert 'h3 is for robot, who is unavailable (battery)' in p.dead_end_reason()
    assert p.set_availability('robot', True).accepted
    assert not p.dead_end and assigned(p) == {'robot': f'{LEG1}:h2', 'human': None}


def test_failure_rejections_have_codes(shipped):
    p = shipped
    before = snapshot(p)
    cases = [(('h0',), Code.NOT_FEASIBLE),                     # not offered yet
             (('h9',), Code.UNKNOWN_NAME),
             (('h0', None, 'nobody'), Code.UNKNOWN_AGENT),
             (('h2', LEG2), Code.INACTIVE_INSTANCE),
             (('Plate_initialPose',), Code.WRONG_KIND)]
    for args, code in cases:
        outcome = p.report_failure(*args)
        assert not outcome.accepted and outcome.code == code, (args, outcome)
    assert snapshot(p) == before
    session = Session(load_graph(SHIPPED))
    [long] = session.submit(FAILED, '{"name": "h0", "reason": "%s"}' % ('x' * 501))
    assert not long.accepted and long.code == Code.MALFORMED and 'reason' in long.reason


@pytest.mark.parametrize('seed', range(60))
def test_random_failures_and_absences_never_leave_the_planner_stuck(seed):
    """Whatever fails and whoever leaves, the planner always says one of: solved, dead
    end (with a reason), or here is an item with a cost to do next."""
    rng = random.Random(seed)
    p = Planner(load_graph(SHIPPED), lower_leaves=rng.choice(['auto', 'report']),
                auto_solve_parents=rng.random() < 0.3, failures_to_block=rng.choice([1, 2]))
    for _ in range(200):
        if p.solved:
            break
        feasible = p.feasible()
        if p.dead_end:
            assert p.dead_end_reason()
            if rng.random() < 0.5 and p.history:
                assert p.undo().accepted
                continue
            agent = rng.choice(p.agents.agents)
            if not p.agent_available(agent):
                assert p.set_availability(agent, True).accepted
                continue
            break
        assert any(cost is not None for _, cost in feasible), 'stuck: nothing to do'
        roll = rng.random()
        arcs = [item for item, _ in feasible if item.kind == HYPERARC]
        if roll < 0.2 and arcs:
            item = rng.choice(arcs)
            assert p.report_failure(item.name, item.scope).accepted
        elif roll < 0.3:
            agent = rng.choice(p.agents.agents)
            assert p.set_availability(agent, not p.agent_available(agent)).accepted
        elif roll < 0.35 and p.history:
            assert p.undo().accepted
        else:
            item, _ = rng.choice(feasible)
            assert p.report(item.kind, item.name, item.scope).accepted


def test_an_unavailable_human_moves_the_work_to_the_robot():
    from andor_planner.core.agents import AgentConfig
    p = Planner(load_graph(SHIPPED), AgentConfig(assign={'ConnectLegPlate:h2': 'human'}))
    for report in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                   (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert p.report(*report).accepted
    assert assigned(p) == {'robot': None, 'human': f'{LEG1}:h2'}
    assert p.set_availability('human', False, 'on a call').accepted
    assert assigned(p) == {'robot': f'{LEG1}:h1', 'human': None}
    assert p.remaining_cost == 3 + 3 + 1, "both legs by the robot's h1 + h3, then h3"
    check_state(p)


def test_the_journal_keeps_failures_absences_and_the_revision_across_reset_and_restart(
        tmp_path):
    journal = str(tmp_path / 'run.jsonl')
    session = Session(load_graph(SHIPPED), journal_file=journal)
    for report in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                   (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert session.report(*report).accepted
    assert session.report_failure('h2', LEG1, 'robot', 'slipped').accepted
    assert session.set_availability('human', False, 'lunch').accepted
    shown = feasible_document(session.planner)
    session.close()
    again = Session(load_graph(SHIPPED), journal_file=journal)
    assert feasible_document(again.planner) == shown, 'the restart shows what was shown'
    assert again.reset().accepted
    after_reset = feasible_document(again.planner)
    assert after_reset['blocked'] == [], 'reset clears every block'
    assert after_reset['agents']['human'] == {'available': False, 'reason': 'lunch'}
    assert after_reset['revision'] > shown['revision']
    again.close()
    third = Session(load_graph(SHIPPED), journal_file=journal)
    assert third.replayed == 0, 'a reset starts a new segment: nothing to replay'
    assert feasible_document(third.planner) == after_reset
    third.close()

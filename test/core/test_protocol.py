"""SPEC 2, 4, 5: the protocol of reports, the hierarchy, agents; the Session entry point and
its journal. Tests read like a run: load a graph, report items, look at what is offered."""
from __future__ import annotations

import functools
import json
import os
import random
import subprocess
import sys

import pytest

from andor_planner.core.agents import AgentConfig, AgentsFileError, load_agents_file
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode as Code
from andor_planner.core.planner import HYPERARC, NODE, Planner
from andor_planner.core.session import Session

from planner_snapshots import ALTERNATIVES, LEG1, LEG2, offered, SHARED, snapshot, write_file

N, H = NODE, HYPERARC
TOP = 'TableAssembly'


@pytest.fixture
def write_graph(tmp_path):
    """``write_graph('Name.txt', text)`` writes a graph file into tmp_path."""
    return functools.partial(write_file, tmp_path)


@pytest.fixture
def flat(tmp_path) -> Planner:
    return Planner(load_graph(write_table(tmp_path / 'flat', 1)))


@pytest.fixture
def table2(tmp_path):
    """The hierarchical two-leg table: two instances of the same lower graph."""
    return load_graph(write_table(tmp_path / 'hier', 2, hierarchical=True))


def names(planner: Planner) -> list[tuple[str, str]]:
    return [(kind, name) for kind, _, name, _ in offered(planner)]


def accept(planner: Planner, *reports) -> None:
    for report in reports:
        outcome = planner.report(*report)
        assert outcome.accepted, (report, outcome.reason)


def rejected(planner: Planner, kind: str, name: str, scope=None, agent=None) -> str:
    """Report something that must be refused; assert nothing changed; return the reason."""
    before, revision = snapshot(planner), planner.revision
    outcome = planner.report(kind, name, scope, agent)
    assert not outcome.accepted
    assert snapshot(planner) == before and planner.revision == revision
    assert outcome.reason
    return outcome.reason


# ----------------------------------------------------------------------------------------
# SPEC 2: state and protocol
def test_leaves_are_feasible_at_start_and_nothing_is_solved(flat):
    assert names(flat) == [(N, 'Plate_initPose'), (N, 'Leg1_T')]
    assert not any(flat.node_status(n.id) == 2 for n in flat.graph.nodes)
    assert not flat.solved and not flat.dead_end and flat.accepted_count == 0


def test_an_arc_is_feasible_when_all_its_children_are_solved(flat):
    accept(flat, (N, 'Leg1_T'))
    assert (H, 'h0') not in names(flat)          # its child Plate_initPose is not solved
    accept(flat, (N, 'Plate_initPose'))
    assert (H, 'h0') in names(flat)


def test_solving_an_arc_consumes_its_children_and_excludes_alternatives(flat):
    accept(flat, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'))
    assert names(flat) == [(H, 'h1'), (H, 'h2'), (H, 'h5_human')]
    accept(flat, (H, 'h1'))                       # to the middle pose
    assert names(flat) == [(N, 'Leg1_middlePose')]
    for alternative in ('h2', 'h5_human'):
        reason = rejected(flat, H, alternative)
        assert 'can no longer run' in reason and 'consumed by h1' in reason
    reason = rejected(flat, N, 'Leg1_T')
    assert reason == 'node Leg1_T is already solved and consumed by h1'


def test_the_parent_of_a_solved_arc_is_feasible_not_solved(flat):
    accept(flat, (N, 'Plate_initPose'), (H, 'h0'))
    parent = flat.graph.node_index[(TOP, 'Plate_assemblyPose')]
    assert flat.node_status(parent) == 1 and (N, 'Plate_assemblyPose') in names(flat)
    accept(flat, (N, 'Plate_assemblyPose'))
    assert flat.node_status(parent) == 2


def test_auto_solve_parents_solves_them_at_once(tmp_path):
    planner = Planner(load_graph(write_table(tmp_path, 1)), auto_solve_parents=True)
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'))
    assert names(planner) == [(H, 'h1'), (H, 'h2'), (H, 'h5_human')]
    accept(planner, (H, 'h2'), (H, 'h31'))
    assert planner.solved and planner.accepted_count == 5
    assert planner.feasible() == [] and planner.remaining_cost == 0


def test_alternatives_are_pruned_once_the_parent_is_produced(write_graph):
    planner = Planner(load_graph(write_graph('Alt.txt', ALTERNATIVES)))
    accept(planner, (N, 'a'), (N, 'b'))
    assert names(planner) == [(H, 'ha'), (H, 'hb')]
    accept(planner, (H, 'ha'))
    assert names(planner) == [(N, 'r')]          # hb has disjoint children, yet is gone
    assert rejected(planner, H, 'hb') == ('hyper-arc hb is not offered: its parent r is '
                                          'already feasible')
    accept(planner, (N, 'r'))
    assert planner.solved
    assert 'already solved' in rejected(planner, H, 'hb')


def test_a_solved_graph_stays_queryable_until_reset(flat):
    accept(flat, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'),
           (H, 'h2'), (N, 'Leg1_Plate_connected'), (H, 'h31'), (N, 'Table_FinalPose'))
    assert flat.solved and flat.remaining_cost == 0 and not flat.dead_end
    assert flat.feasible() == [] and flat.plan() == []
    assert all(agent is None for agent in flat.assignments().values())
    assert 'already solved' in rejected(flat, N, 'Table_FinalPose')
    flat.reset()
    assert not flat.solved and names(flat) == [(N, 'Plate_initPose'), (N, 'Leg1_T')]


def test_dead_end_is_detected_at_once_with_a_reason(write_graph):
    planner = Planner(load_graph(write_graph('Shared.txt', SHARED)))
    accept(planner, (N, 'c'))
    assert not planner.dead_end and planner.remaining_cost == 3
    accept(planner, (H, 'h2'))                    # c is consumed: h3 can never run
    assert planner.dead_end and not planner.solved
    assert planner.remaining_cost is None and planner.plan() == []
    reason = planner.dead_end_reason()
    assert reason.startswith('r, which can no longer be produced')
    assert 'h3 needs c, which h2 consumed' in reason
    # Items still offered carry no cost: no remaining solution contains them.
    assert offered(planner) == [(N, 'Shared', 'a', None)]


# ----------------------------------------------------------------------------------------
# rejections change nothing
def test_unknown_name_is_rejected_with_a_suggestion(flat):
    assert rejected(flat, N, 'Plate_initPos') == ("unknown node 'Plate_initPos'; did you "
                                                  "mean 'Plate_initPose'?")
    reason = rejected(flat, N, 'h0')
    assert "unknown node 'h0'" in reason and 'hyper-arc of that name' in reason
    assert 'unknown graph scope' in rejected(flat, N, 'Leg1_T', 'TableAsembly')
    assert "did you mean 'TableAssembly'" in rejected(flat, N, 'Leg1_T', 'TableAsembly')
    assert 'unknown report kind' in rejected(flat, 'edge', 'h0')


def test_ambiguous_name_lists_the_candidates(table2):
    planner = Planner(table2, lower_leaves='report')
    reason = rejected(planner, N, 'Leg_T')
    assert 'ambiguous' in reason and LEG1 in reason and LEG2 in reason
    assert '"graph"' in reason


def test_not_feasible_yet(flat):
    reason = rejected(flat, H, 'h0')
    assert reason == 'hyper-arc h0 is not feasible yet: child(ren) Plate_initPose not solved'
    reason = rejected(flat, N, 'Plate_assemblyPose')
    assert 'not feasible yet' in reason and 'h0' in reason


def test_already_solved_and_consumed(flat):
    accept(flat, (N, 'Plate_initPose'))
    assert rejected(flat, N, 'Plate_initPose') == 'node Plate_initPose is already solved'
    accept(flat, (H, 'h0'))
    assert rejected(flat, H, 'h0') == 'hyper-arc h0 is already solved'
    assert 'consumed by h0' in rejected(flat, N, 'Plate_initPose')


def test_report_for_an_inactive_lower_instance(table2):
    planner = Planner(table2, lower_leaves='report')
    reason = rejected(planner, N, 'Leg_T', LEG1)
    assert reason == (f'graph {LEG1} is not active: it refines hyper-arc h1 of '
                      f'{TOP}, and it is not feasible yet')
    reason = rejected(planner, H, 'h2', LEG2)
    assert reason.startswith(f'graph {LEG2} is not active')


def test_unknown_agent(flat):
    reason = rejected(flat, N, 'Leg1_T', None, 'bob')
    assert "unknown agent 'bob'" in reason and 'robot' in reason and 'human' in reason


def test_a_human_who_acts_otherwise_is_followed(flat):
    accept(flat, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'))
    plan = flat.plan()
    assert [s.name for s in plan if s.kind == H] == ['h2', 'h31']
    outcome = flat.report(H, 'h5_human', None, 'human')
    assert outcome.accepted
    assert [s.name for s in flat.plan()] == ['Leg1_Plate_connected', 'h31', 'Table_FinalPose']
    outcome = flat.report(H, 'h31', None, 'human')
    assert not outcome.accepted                  # its child is feasible, not solved yet
    accept(flat, (N, 'Leg1_Plate_connected'))
    outcome = flat.report(H, 'h31', None, 'human')
    assert outcome.accepted and outcome.reason == 'accepted (done by human, planned for ' \
        'robot)'


def test_nothing_a_client_sends_crashes_and_every_rejection_changes_nothing(table2):
    """Random reports (offered items, arbitrary names, scopes, kinds and agents), undos and
    resets on the hierarchical table."""
    rng = random.Random(7)
    words = sorted(set(table2.nodes_by_name) | set(table2.arcs_by_name)) + [
        '', 'x', 'h', 'Leg', '\u00e9', 'a' * 600]
    scopes = [i.scope for i in table2.instances] + [None, None, 'TableAssembly:h1', ':']
    kinds = [N, H, 'edge']
    agents = [None, None, 'robot', 'human', 'bob']
    accepted = rejected = 0
    for _ in range(40):
        planner = Planner(table2, auto_solve_parents=rng.random() < 0.5,
                          lower_leaves=rng.choice(['auto', 'report']))
        for _ in range(60):
            draw = rng.random()
            if draw < 0.08:
                planner.undo()
            elif draw < 0.1:
                planner.reset()
            elif draw < 0.55 and planner.feasible():
                item = rng.choice(planner.feasible())[0]
                assert planner.report(item.kind, item.name, item.scope).accepted
            else:
                before = snapshot(planner)
                outcome = planner.report(rng.choice(kinds), rng.choice(words),
                                         rng.choice(scopes), rng.choice(agents))
                accepted += outcome.accepted
                rejected += not outcome.accepted
                if not outcome.accepted:
                    assert snapshot(planner) == before, outcome
    assert accepted > 0 and rejected > 500, (accepted, rejected)


# ----------------------------------------------------------------------------------------
# batches, undo, reset
def test_batch_applies_in_order_so_an_arc_and_its_parent_leave_the_parent_solved(flat):
    outcomes = flat.report_many([(N, 'Plate_initPose'), (H, 'h0'), (N, 'Plate_assemblyPose')])
    assert [o.accepted for o in outcomes] == [True, True, True]
    assert flat.node_status(flat.graph.node_index[(TOP, 'Plate_assemblyPose')]) == 2
    # Reversed, the parent comes first: it is not feasible yet, the rest is applied.
    flat.reset()
    outcomes = flat.report_many([(N, 'Plate_assemblyPose'), (N, 'Plate_initPose'), (H, 'h0')])
    assert [o.accepted for o in outcomes] == [False, True, True]


def test_undo_takes_back_the_last_accepted_report(flat):
    states = [snapshot(flat)]
    for report in [(N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'),
                   (H, 'h1')]:
        accept(flat, report)
        states.append(snapshot(flat))
    rejected(flat, H, 'h2')                       # not recorded: undo skips it
    revision = flat.revision
    while len(states) > 1:
        states.pop()
        outcome = flat.undo()
        assert outcome.accepted
        assert snapshot(flat) == states[-1]
        assert flat.revision > revision
        revision = flat.revision
    assert not flat.undo().accepted and flat.undo().code == Code.NOTHING_TO_UNDO


def test_undo_of_a_cascade_restores_the_lower_instance(table2):
    planner = Planner(table2, auto_solve_parents=True)
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (N, 'Leg2_T'), (H, 'h0'))
    before = snapshot(planner)
    accept(planner, (H, 'h2', LEG1))              # lower root solved -> upper h1 solved
    assert planner.arc_solved(planner.graph.arc_index[(TOP, 'h1')])
    planner.undo()
    assert snapshot(planner) == before


def test_reset_returns_to_the_initial_state(flat):
    initial = snapshot(flat)
    accept(flat, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'))
    revision = flat.revision
    flat.reset()
    assert snapshot(flat) == initial
    assert flat.revision > revision and flat.history == []


# ----------------------------------------------------------------------------------------
# SPEC 4: hierarchy
def test_a_lower_instance_is_offered_in_place_of_its_upper_arc(table2):
    planner = Planner(table2, lower_leaves='report')
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (N, 'Leg2_T'), (H, 'h0'))
    assert offered(planner) == [(N, TOP, 'Plate_assemblyPose', 3)]
    outcome = planner.report(N, 'Plate_assemblyPose')
    assert outcome.effects == (f'graph {LEG1} active',)
    assert [(k, s, n) for k, s, n, _ in offered(planner)] == [
        (N, LEG1, 'Leg_T'), (N, LEG1, 'Plate')]
    # The second instance is independent: still inactive.
    assert 'not active' in rejected(planner, N, 'Leg_T', LEG2)


def test_lower_leaves_auto_solves_them_on_activation(table2):
    planner = Planner(table2)
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'))
    assert [(k, s, n) for k, s, n, _ in offered(planner)] == [
        (N, TOP, 'Leg2_T'), (H, LEG1, 'h1'), (H, LEG1, 'h2'), (H, LEG1, 'h5_human')]
    assert LEG1 in {step.scope for step in planner.plan()}
    # A bare name resolves to the one offered instance.
    outcome = planner.report(H, 'h2')
    assert outcome.accepted and outcome.scope == LEG1


def test_lower_root_solved_solves_the_upper_arc(table2):
    planner = Planner(table2)
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'),
           (H, 'h2', LEG1))
    outcome = planner.report(N, 'Leg_Plate_Connected', LEG1)
    assert outcome.effects == (f'lower graph done: hyper-arc h1 of {TOP} solved',)
    g = planner.graph
    assert planner.arc_solved(g.arc_index[(TOP, 'h1')])
    assert planner.consumer(g.node_index[(TOP, 'Leg1_T')]) == g.arc_index[(TOP, 'h1')]
    assert (N, TOP, 'Leg1_Plate_connected') in [(k, s, n) for k, s, n, _ in offered(planner)]
    assert 'not active' in rejected(planner, H, 'h1', LEG1)     # the instance is closed


def test_reporting_the_refined_upper_arc_directly_closes_its_instance(table2):
    planner = Planner(table2)
    accept(planner, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'))
    assert (H, LEG1, 'h2') in [(k, s, n) for k, s, n, _ in offered(planner)]
    outcome = planner.report(H, 'h1', TOP)
    assert outcome.accepted
    scopes = {s for _, s, _, _ in offered(planner)}
    assert scopes == {TOP}
    assert 'is already solved' in rejected(planner, H, 'h2', LEG1)
    # The whole lower graph was done at once: what is left is leg 2 (1) and the end (1).
    assert offered(planner) == [(N, TOP, 'Leg2_T', 2), (N, TOP, 'Leg1_Plate_connected', 2)]


THREE_LEVELS = {
    'First.txt': '''
        FirstLevel 3 done
        done 0
        a 1
        b 0
        h1 1 b 1 -
        a
        h2 1 done 3 Second
        b
    ''',
    'Second.txt': '''
        SecondLevel 3 s_done
        s_done 0
        s_in 0
        s_mid 0
        h1 1 s_mid 1 -
        s_in
        h2 1 s_done 2 Third
        s_mid
    ''',
    'Third.txt': '''
        ThirdLevel 2 t_done
        t_done 0
        t_in 0
        h1 1 t_done 2 -
        t_in
        h2_human 1 t_done 3 -
        t_in
    ''',
}
SECOND, THIRD = 'FirstLevel:h2:SecondLevel', 'FirstLevel:h2:SecondLevel:h2:ThirdLevel'


@pytest.fixture
def three_levels(write_graph):
    for name, text in THREE_LEVELS.items():
        write_graph(name, text)
    return load_graph(write_graph('First.txt', THREE_LEVELS['First.txt']))


def test_three_levels_scopes_and_cascade(three_levels):
    assert [i.scope for i in three_levels.instances] == ['FirstLevel', SECOND, THIRD]
    assert three_levels.warnings == ()
    planner = Planner(three_levels)
    assert planner.remaining_cost == 5
    accept(planner, (N, 'a'), (H, 'h1'), (N, 'b'), (H, 'h1', SECOND), (N, 's_mid'))
    assert [(k, s, n, c) for k, s, n, c in offered(planner)] == [
        (H, THIRD, 'h1', 2), (H, THIRD, 'h2_human', 3)]
    accept(planner, (H, 'h1', THIRD))
    outcome = planner.report(N, 't_done')
    assert outcome.effects == (f'lower graph done: hyper-arc h2 of {SECOND} solved',)
    outcome = planner.report(N, 's_done')
    assert outcome.effects == ('lower graph done: hyper-arc h2 of FirstLevel solved',)
    accept(planner, (N, 'done'))
    assert planner.solved


def test_three_levels_cascade_in_one_report_with_auto_solve_parents(three_levels):
    planner = Planner(three_levels, auto_solve_parents=True)
    accept(planner, (N, 'a'), (H, 'h1'), (H, 'h1', SECOND))
    outcome = planner.report(H, 'h2_human', THIRD)
    assert outcome.accepted and outcome.effects == (
        f'lower graph done: hyper-arc h2 of {SECOND} solved',
        'lower graph done: hyper-arc h2 of FirstLevel solved')
    assert planner.solved and planner.accepted_count == 4


def test_three_levels_under_lower_leaves_report(three_levels):
    planner = Planner(three_levels, lower_leaves='report')
    accept(planner, (N, 'a'), (H, 'h1'), (N, 'b'))
    assert offered(planner) == [(N, SECOND, 's_in', 3)]
    accept(planner, (N, 's_in'), (H, 'h1', SECOND), (N, 's_mid'), (N, 't_in'),
           (H, 'h1', THIRD), (N, 't_done'), (N, 's_done'), (N, 'done'))
    assert planner.solved


def test_lower_instance_of_a_blocked_upper_arc_is_not_offered(write_graph):
    write_graph('Low.txt', '''
        Low 2 l
        l 0
        x 0
        hl 1 l 1 -
        x
    ''')
    planner = Planner(load_graph(write_graph('Top.txt', '''
        Top 2 r
        r 0
        a 0
        h1 1 r 5 Low
        a
        h2 1 r 3 -
        a
    ''')))
    accept(planner, (N, 'a'))
    assert [(k, s, n) for k, s, n, _ in offered(planner)] == [
        (H, 'Top', 'h2'), (H, 'Top:h1:Low', 'hl')]
    accept(planner, (H, 'h2'))
    assert offered(planner) == [(N, 'Top', 'r', 0)]
    reason = rejected(planner, H, 'hl')
    assert reason == ('graph Top:h1:Low is not active: it refines hyper-arc h1 of Top, and '
                      'it can no longer run')


# ----------------------------------------------------------------------------------------
# SPEC 5: agents
def test_human_suffix_gives_arcs_to_the_human(flat):
    agents = {flat.graph.arcs[a].name: flat.arc_agent[a] for a in range(len(flat.graph.arcs))}
    assert agents == {'h0': 'robot', 'h1': 'robot', 'h2': 'robot', 'h3': 'robot',
                      'h4_human': 'human', 'h5_human': 'human', 'h31': 'robot'}


def test_custom_suffix_and_agent_names(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    planner = Planner(graph, AgentConfig(human_suffix='_human', human='operator',
                                         default='ur5'))
    assert set(planner.arc_agent) == {'ur5', 'operator'}
    planner = Planner(graph, AgentConfig(human_suffix='2'))
    agents = {graph.arcs[a].name: planner.arc_agent[a] for a in range(len(graph.arcs))}
    assert agents['h2'] == 'human' and agents['h5_human'] == 'robot'


def test_agents_file_with_scoped_names_and_three_agents(tmp_path, table2):
    path = tmp_path / 'agents.yaml'
    path.write_text(f'''
agents: [left_arm, right_arm, human]
default: left_arm
human: human
assign:
  "{LEG2}:h2": right_arm      # one instance
  "ConnectLegPlate:h3": right_arm                      # every instance of that graph
  h0: right_arm                                        # that name everywhere
''')
    config = load_agents_file(str(path))
    assert config.agents == ('left_arm', 'human', 'right_arm')
    planner = Planner(table2, config)
    g = table2

    def agent(scope: str, name: str) -> str:
        return planner.arc_agent[g.arc_index[(scope, name)]]

    assert agent(TOP, 'h0') == 'right_arm'
    assert (agent(LEG1, 'h2'), agent(LEG2, 'h2')) == ('left_arm', 'right_arm')
    assert agent(LEG1, 'h3') == agent(LEG2, 'h3') == 'right_arm'
    assert agent(LEG1, 'h4_human') == 'human' and agent(TOP, 'h1') == 'left_arm'
    assert config.unknown_assignments(g) == []


def test_agents_file_of_robots_only_has_no_human(tmp_path, table2):
    path = tmp_path / 'robots.yaml'
    path.write_text('agents: [left_arm, right_arm]\nassign:\n  h0: right_arm\n')
    config = load_agents_file(str(path))
    assert config.agents == ('left_arm', 'right_arm')
    planner = Planner(table2, config)
    # With no human in the cell, the `_human` arcs are the default agent's like any other.
    assert planner.arc_agent[table2.arc_index[(LEG1, 'h5_human')]] == 'left_arm'
    assert planner.arc_agent[table2.arc_index[(TOP, 'h0')]] == 'right_arm'
    assert set(planner.assignments()) == {'left_arm', 'right_arm'}


def test_a_closed_session_refuses_everything(tmp_path, table2):
    session = Session(table2, journal_file=str(tmp_path / 'j.jsonl'))
    session.close()
    before = snapshot(session.planner)
    for outcome in session.submit(NODE, 'Plate_initialPose') + [session.undo(),
                                                                session.reset()]:
        assert not outcome.accepted and 'closed' in outcome.reason
    assert snapshot(session.planner) == before


def test_agents_file_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('agents: [left_arm]\nassign:\n  h0: right_arm\n')
    with pytest.raises(AgentsFileError, match='not listed'):
        load_agents_file(str(bad))
    bad.write_text('agents: [left arm]\n')
    with pytest.raises(AgentsFileError, match='must start with a letter'):
        load_agents_file(str(bad))
    bad.write_text('agents: [a\n')
    with pytest.raises(AgentsFileError, match='not valid YAML'):
        load_agents_file(str(bad))
    with pytest.raises(AgentsFileError, match='cannot read'):
        load_agents_file(str(tmp_path / 'missing.yaml'))


TWO_ARMS = '''
    Arms 5 done
    done 0
    a 0
    b 0
    a_done 0
    b_done 0
    join 2 done 1 -
    a_done
    b_done
    left_a 1 a_done 1 -
    a
    right_a 1 a_done 2 -
    a
    left_b 1 b_done 1 -
    b
    right_b 1 b_done 2 -
    b
    b_human 1 b_done 3 -
    b
'''


def test_assignments_are_conflict_free_and_deterministic(write_graph):
    graph = load_graph(write_graph('Arms.txt', TWO_ARMS))
    config = AgentConfig(default='left_arm', extra_agents=('right_arm',),
                         assign={'right_a': 'right_arm', 'right_b': 'right_arm'},
                         human_suffix='_human')
    planner = Planner(graph, config)
    accept(planner, (N, 'a'), (N, 'b'))

    def named(assignments):
        return {agent: None if a is None else graph.arcs[a].name
                for agent, a in assignments.items()}

    result = named(planner.assignments())
    # left_a and left_b tie (cost 3); the first in file order wins, and right_arm gets the
    # cheapest arc that does not need what left_arm's arc consumes.
    assert result == {'left_arm': 'left_a', 'human': None, 'right_arm': 'right_b'}
    for _ in range(3):
        assert named(planner.assignments()) == result
    chosen = [graph.arcs[a] for a in planner.assignments().values() if a is not None]
    children = [c for arc in chosen for c in arc.children]
    assert len(children) == len(set(children))
    accept(planner, (H, 'right_b'))
    assert named(planner.assignments()) == {'left_arm': 'left_a', 'human': None,
                                            'right_arm': None}


def test_competing_agents_on_the_table_do_not_share_children(flat):
    accept(flat, (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'))
    assignments = flat.assignments()
    assert assignments['human'] is None          # h5_human needs what the robot's h2 uses
    assert flat.graph.arcs[assignments['robot']].name == 'h2'


# ----------------------------------------------------------------------------------------
# Session: payloads and the journal
def test_submit_payload_forms(tmp_path):
    session = Session(load_graph(write_table(tmp_path, 1)))
    (o,) = session.submit(N, 'Plate_initPose')
    assert o.accepted and o.scope == TOP
    (o,) = session.submit(N, '"Leg1_T"')
    assert o.accepted
    (o,) = session.submit(H, json.dumps({'name': 'h0', 'graph': TOP, 'agent': 'robot'}))
    assert o.accepted and o.agent == 'robot'
    outcomes = session.submit(N, json.dumps(['Plate_assemblyPose', {'name': 'Nope'}]))
    assert [o.accepted for o in outcomes] == [True, False]
    assert session.planner.accepted_count == 4


@pytest.mark.parametrize('payload, says', [
    ('{"name": ', 'not valid JSON'),
    ('[]', 'empty list'),
    ('', 'empty report'),
    ('two words', 'whitespace'),
    ('{"scope": "TableAssembly", "name": "h0"}', 'write "graph" for the scope'),
    ('{"graph": "TableAssembly"}', 'missing "name"'),
    ('[1]', 'expected a name or an object'),
    ('{"name": 3}', 'must be a string'),
    (b'\xff\xfe', 'not UTF-8'),
    ('[' * 100000 + ']' * 100000, 'above the limit'),
    ('[' * 30000 + ']' * 30000, 'nested too deeply'),
    ('[' + ', '.join(['"Leg1_T"'] * 1001) + ']', 'limit is 1000'),
])
def test_malformed_payloads_are_one_rejection_and_apply_nothing(tmp_path, payload, says):
    session = Session(load_graph(write_table(tmp_path, 1)))
    before = snapshot(session.planner)
    (o,) = session.submit(N, payload)
    assert not o.accepted and o.reason.startswith('malformed report') and says in o.reason
    assert snapshot(session.planner) == before


def test_a_list_with_one_bad_item_applies_nothing(tmp_path):
    session = Session(load_graph(write_table(tmp_path, 1)))
    (o,) = session.submit(N, '["Plate_initPose", {"nam": "Leg1_T"}]')
    assert not o.accepted and session.planner.accepted_count == 0


def test_journal_replay_resumes_where_the_last_session_was(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    journal = str(tmp_path / 'run.journal')
    first = Session(graph, journal_file=journal)
    first.submit(N, '["Plate_initPose", "Leg1_T"]')
    first.submit(H, 'h0')
    first.submit(H, 'h2')                         # rejected: not journaled
    first.submit(N, 'Plate_assemblyPose')
    first.undo()
    first.submit(N, 'Plate_assemblyPose')
    expected = snapshot(first.planner)
    first.close()
    logs = []
    second = Session(load_graph(write_table(tmp_path, 1)), journal_file=journal,
                     log=logs.append)
    assert second.replayed == 6 and logs == []
    assert snapshot(second.planner) == expected
    second.reset()
    second.submit(N, 'Leg1_T')
    second.close()
    third = Session(graph, journal_file=journal)
    assert [(k, n) for k, _, n, _ in offered(third.planner)] == [(N, 'Plate_initPose')]
    third.close()


def test_journal_torn_last_line_is_ignored_with_a_warning(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    journal = tmp_path / 'run.journal'
    first = Session(graph, journal_file=str(journal))
    first.submit(N, 'Plate_initPose')
    first.submit(N, 'Leg1_T')
    first.close()
    with open(journal, 'ab') as stream:
        stream.write(b'{"op":"report","kind":"hyperarc","gra')       # killed mid-write
    logs = []
    second = Session(graph, journal_file=str(journal), log=logs.append)
    assert second.replayed == 2 and second.planner.accepted_count == 2
    assert len(logs) == 1 and 'torn last line' in logs[0]
    second.submit(H, 'h0')
    second.close()
    lines = journal.read_bytes().split(b'\n')
    assert all(json.loads(line) for line in lines if line)       # the torn part is gone
    third = Session(graph, journal_file=str(journal))
    assert third.replayed == 3 and third.planner.accepted_count == 3
    third.close()


def test_foreign_journal_is_moved_aside_not_replayed(tmp_path):
    one = load_graph(write_table(tmp_path / 'one', 1))
    two = load_graph(write_table(tmp_path / 'two', 2))
    journal = tmp_path / 'run.journal'
    first = Session(one, journal_file=str(journal))
    first.submit(N, 'Plate_initPose')
    first.close()
    logs = []
    second = Session(two, journal_file=str(journal), log=logs.append)
    assert second.replayed == 0 and second.planner.accepted_count == 0
    assert len(logs) == 1 and 'another graph' in logs[0] and 'moved it to' in logs[0]
    aside = [f for f in os.listdir(tmp_path) if f.startswith('run.journal.foreign-')]
    assert len(aside) == 1
    second.close()
    # Other options (what a report means differs) also make a journal foreign.
    third = Session(two, journal_file=str(journal), lower_leaves='report', log=logs.append)
    assert third.replayed == 0 and 'another graph or other options' in logs[-1]
    third.close()


def test_journal_that_is_not_a_journal_is_moved_aside(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    journal = tmp_path / 'run.journal'
    journal.write_text('{"hello": "world"}\n{"op": "undo"}\n')
    logs = []
    session = Session(graph, journal_file=str(journal), log=logs.append)
    assert session.replayed == 0 and 'not an andor_planner journal' in logs[0]
    assert session.submit(N, 'Leg1_T')[0].accepted
    session.close()


def test_journal_entries_of_the_wrong_type_are_skipped_on_replay(tmp_path):
    """A hand-edited journal must not stop the planner from starting."""
    graph = load_graph(write_table(tmp_path, 1))
    journal = tmp_path / 'run.journal'
    first = Session(graph, journal_file=str(journal))
    first.submit(N, 'Plate_initPose')
    first.close()
    with open(journal, 'a') as stream:
        for entry in ({'op': 'report', 'kind': 'node', 'name': 'Leg1_T', 'graph': 5},
                      {'op': 'report', 'kind': 'node', 'name': 'Leg1_T', 'graph': [1]},
                      {'op': 'report', 'kind': 'node', 'name': ['Leg1_T']},
                      {'op': 'report', 'kind': 'node', 'name': 'Leg1_T', 'agent': {}},
                      {'op': 'report', 'kind': 'node', 'name': 'Leg1_T'}):
            stream.write(json.dumps(entry) + '\n')
    logs = []
    session = Session(graph, journal_file=str(journal), log=logs.append)
    assert session.replayed == 2 and session.planner.accepted_count == 2
    assert len(logs) == 4 and all('skipped' in line for line in logs)
    session.close()


# ----------------------------------------------------------------------------------------
# the boundary: the core never imports ROS
CORE = sorted(name[:-3] for name in os.listdir(os.path.join(
    os.path.dirname(__file__), '..', '..', 'andor_planner', 'core')) if name.endswith('.py'))


def test_the_planning_core_does_not_import_rclpy():
    code = ('import sys\n' + ''.join(f'import andor_planner.core.{m}\n' for m in CORE)
            + 'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
              '("rclpy", "std_msgs", "std_srvs", "diagnostic_msgs"))\n'
              'print(bad)\n')
    root = os.path.join(os.path.dirname(__file__), '..', '..')
    result = subprocess.run([sys.executable, '-c', code], cwd=root, capture_output=True,
                            text=True, check=True)
    assert result.stdout.strip() == '[]'


def test_depth_is_unlimited_for_the_planner(tmp_path):
    """Activation down and the cascade up through more levels than Python's recursion
    limit allows recursive calls."""
    depth = 1100
    for i in range(depth):
        lower = f'L{i + 1}' if i + 1 < depth else '-'
        (tmp_path / f'L{i}.txt').write_text(f'G{i} 2 r\nr 0\nx 0\nh 1 r 1 {lower}\nx\n')
    graph = load_graph(str(tmp_path / 'L0.txt'))
    for options, steps in (({}, depth + 2), ({'auto_solve_parents': True}, 2),
                           ({'lower_leaves': 'report', 'auto_solve_parents': True}, depth + 1)):
        planner = Planner(graph, **options)
        assert planner.remaining_cost == 1
        for _ in range(steps):
            item = planner.feasible()[0][0]
            accept(planner, (item.kind, item.name, item.scope))
        assert planner.solved
        while planner.history:
            planner.undo()
        assert names(planner) == [(N, 'x')]


def test_replay_keeps_a_report_whose_agent_left_the_agents_file(tmp_path, table2):
    journal = str(tmp_path / 'j.jsonl')
    first = Session(table2, AgentConfig(extra_agents=('helper',)), journal_file=journal)
    assert first.submit(NODE, '{"name": "Plate_initPose", "agent": "helper"}')[0].accepted
    first.close()
    notes = []
    again = Session(table2, AgentConfig(), journal_file=journal, log=notes.append)
    assert again.replayed == 1
    assert 'Plate_initPose' not in [i.name for i, _ in again.planner.feasible()]
    assert any("'helper' is no longer known" in n for n in notes)

"""SPEC 8: the golden traces of the reference, the table family's sizes, the seed example."""
from __future__ import annotations

import os
import shutil

import pytest

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core import policy
from andor_planner.core.planner import HYPERARC, NODE, Planner

GRAPHS = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs')
N, H = NODE, HYPERARC


def cheapest(planner: Planner):
    """The client policy of SPEC 8 (the one `andor simulate` and the benchmarks use)."""
    choice = policy.cheapest(planner.feasible())
    assert choice is not None, 'nothing with a cost offered before the graph is solved'
    return choice[0]


def run_cheapest(planner: Planner, limit: int = 10_000) -> list[tuple]:
    """Play the cheapest policy to the end; return the trace [(feasible, chosen)]."""
    trace = []
    while not planner.solved:
        assert not planner.dead_end, planner.dead_end_reason()
        assert len(trace) < limit
        feasible = [(i.kind, i.name, c) for i, c in planner.feasible()]
        choice = cheapest(planner)
        outcome = planner.report(choice.kind, choice.name, choice.scope)
        assert outcome.accepted, outcome.reason
        trace.append((feasible, (choice.kind, choice.name)))
    return trace


def test_golden_trace_of_the_one_leg_flat_table(tmp_path):
    planner = Planner(load_graph(write_table(tmp_path, 1)))
    assert run_cheapest(planner) == [
        ([(N, 'Plate_initPose', 3), (N, 'Leg1_T', 3)], (N, 'Plate_initPose')),
        ([(N, 'Leg1_T', 3), (H, 'h0', 3)], (N, 'Leg1_T')),
        ([(H, 'h0', 3)], (H, 'h0')),
        ([(N, 'Plate_assemblyPose', 2)], (N, 'Plate_assemblyPose')),
        ([(H, 'h1', 4), (H, 'h2', 2), (H, 'h5_human', 6)], (H, 'h2')),
        ([(N, 'Leg1_Plate_connected', 1)], (N, 'Leg1_Plate_connected')),
        ([(H, 'h31', 1)], (H, 'h31')),
        ([(N, 'Table_FinalPose', 0)], (N, 'Table_FinalPose')),
    ]
    assert planner.solved and not planner.dead_end
    assert planner.remaining_cost == 0
    # A solved graph stays queryable (the reference deletes it).
    assert planner.feasible() == [] and planner.plan() == []
    assert planner.report(NODE, 'Table_FinalPose').reason == 'node Table_FinalPose is ' \
        'already solved'


def test_one_leg_arc_costs_and_agents(tmp_path):
    planner = Planner(load_graph(write_table(tmp_path, 1)))
    planner.report_many([(N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'),
                         (N, 'Plate_assemblyPose')])
    agents = {planner.graph.arcs[i.id].name: planner.arc_agent[i.id]
              for i, _ in planner.feasible()}
    assert agents == {'h1': 'robot', 'h2': 'robot', 'h5_human': 'human'}
    # h1 goes through the middle pose: 2 + min(robot 1, human 2) + final arc 1.
    planner.report(H, 'h1')
    assert [(i.name, c) for i, c in planner.feasible()] == [('Leg1_middlePose', 2)]
    planner.report(N, 'Leg1_middlePose')
    assert [(i.name, c) for i, c in planner.feasible()] == [('h3', 2), ('h4_human', 3)]


@pytest.mark.parametrize('legs', range(1, 11))
def test_flat_table_sizes_cost_and_steps(tmp_path, legs):
    graph = load_graph(write_table(tmp_path, legs))
    assert len(graph.nodes) == 3 * legs + 3
    assert len(graph.arcs) == 5 * legs + 2
    assert graph.warnings == ()
    planner = Planner(graph)
    assert planner.remaining_cost == legs + 2
    assert len(run_cheapest(planner)) == 3 * legs + 5


@pytest.mark.parametrize('legs', range(1, 11))
def test_hierarchical_table_steps_under_both_lower_leaves_modes(tmp_path, legs):
    graph = load_graph(write_table(tmp_path, legs, hierarchical=True))
    assert len(graph.instances) == legs + 1
    assert [i.scope for i in graph.instances[1:]] == [
        f'TableAssembly:h{i}:ConnectLegPlate' for i in range(1, legs + 1)]
    reference = Planner(graph, lower_leaves='report')
    assert reference.remaining_cost == legs + 2
    assert len(run_cheapest(reference)) == 6 * legs + 5
    auto = Planner(graph, lower_leaves='auto')
    assert auto.remaining_cost == legs + 2
    assert len(run_cheapest(auto)) == 4 * legs + 5


def test_hierarchical_trace_offers_the_lower_graph_in_place_of_the_upper_arc(tmp_path):
    planner = Planner(load_graph(write_table(tmp_path, 1, hierarchical=True)),
                      lower_leaves='report')
    trace = run_cheapest(planner)
    lower = 'TableAssembly:h1:ConnectLegPlate'
    assert [c for _, c in trace] == [
        (N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose'),
        (N, 'Leg_T'), (N, 'Plate'), (H, 'h2'), (N, 'Leg_Plate_Connected'),
        (N, 'Leg1_Plate_connected'), (H, 'h21'), (N, 'Table_FinalPose')]
    # After Plate_assemblyPose the upper arc h1 is feasible; its lower leaves are offered
    # instead of it, and every item then offered belongs to the lower instance.
    planner.reset()
    planner.report_many([(N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'),
                         (N, 'Plate_assemblyPose')])
    assert [(i.kind, i.scope, i.name, c) for i, c in planner.feasible()] == [
        (N, lower, 'Leg_T', 2), (N, lower, 'Plate', 2)]


def test_seed_example_loads_with_its_two_scopes(tmp_path):
    for name in ('TableAssembly.txt', 'basic_connection.txt'):
        shutil.copy(os.path.join(GRAPHS, name), tmp_path / name)
    graph = load_graph(str(tmp_path / 'TableAssembly.txt'))
    assert [i.scope for i in graph.instances] == [
        'TableAssembly', 'TableAssembly:h1:ConnectLegPlate',
        'TableAssembly:h2:ConnectLegPlate']
    assert graph.top.scope == 'TableAssembly'
    assert len(graph.nodes) == 7 + 2 * 4 and len(graph.arcs) == 4 + 2 * 5
    planner = Planner(graph)
    # All costs 0 on nodes; h0 1 + two legs at the lower graph's best (h2: 1) + h3 1.
    assert planner.remaining_cost == 4
    assert len(run_cheapest(planner)) > 0 and planner.solved


#: The two files exactly as the seed document (the user's description of the format) gives
#: them; the package ships them as its example.
SEED_TOP = """TableAssembly 7 Table_FinalPose
Plate_initialPose 0
Plate_assemblyPose 0
Leg1_initialPose 0
Leg2_initialPose 0
Leg1_Plate_connected 0
Leg2_Plate_connected 0
Table_FinalPose 0
h0 1 Plate_assemblyPose 1 -
Plate_initialPose
h1 2 Leg1_Plate_connected 1 basic_connection
Leg1_initialPose
Plate_assemblyPose
h2 2 Leg2_Plate_connected 1 basic_connection
Leg2_initialPose
Leg1_Plate_connected
h3 1 Table_FinalPose 1 -
Leg2_Plate_connected"""
SEED_LOWER = """ConnectLegPlate 4 Leg_Plate_Connected
Leg_Plate_Connected 0
Leg_initialPose 0
Leg_middlePose 0
Plate 0
h1 2 Leg_middlePose 2 -
Leg_initialPose
Plate
h2 2 Leg_Plate_Connected 1 -
Leg_initialPose
Plate
h3 1 Leg_Plate_Connected 1 -
Leg_middlePose
h4_human 1 Leg_Plate_Connected 2 -
Leg_middlePose
h5_human 2 Leg_Plate_Connected 5 -
Leg_initialPose
Plate"""


def test_shipped_example_is_the_seed_documents(tmp_path):
    for name, text in (('TableAssembly.txt', SEED_TOP), ('basic_connection.txt', SEED_LOWER)):
        with open(os.path.join(GRAPHS, name), encoding='utf-8') as stream:
            assert stream.read().strip().splitlines() == text.splitlines(), name
    # And the seed's own text loads the same way from a fresh folder.
    (tmp_path / 'TableAssembly.txt').write_text(SEED_TOP + '\n')
    (tmp_path / 'basic_connection.txt').write_text(SEED_LOWER + '\n')
    graph = load_graph(str(tmp_path / 'TableAssembly.txt'))
    assert [i.name for i in graph.instances] == ['TableAssembly', 'ConnectLegPlate',
                                                 'ConnectLegPlate']
    assert graph.warnings == ()

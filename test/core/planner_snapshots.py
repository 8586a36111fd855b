"""What the core tests share: small graphs and graph files written into a folder, planner
snapshots, and a guard for calls that could block.

A module of its own, and test/core has no conftest.py: test/ros has one, only one module can
be imported under the name ``conftest``, and ``from conftest import ...`` in either folder
would then find the other's.
"""
from __future__ import annotations

import os
import textwrap
import threading

import pytest

from andor_planner.core.graph import load_graph
from andor_planner.core.planner import HYPERARC, NODE, Planner

#: The shipped default graph.
SHIPPED = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs', 'TableAssembly.txt')
#: The shipped graph's two lower-graph instances (the legs' connections).
LEG1, LEG2 = 'TableAssembly:h1:ConnectLegPlate', 'TableAssembly:h2:ConnectLegPlate'

#: r has two producers with disjoint children: once ha ran, hb is not offered.
ALTERNATIVES = '''
    Alt 3 r
    r 0
    a 1
    b 2
    ha 1 r 1 -
    a
    hb 1 r 1 -
    b
'''

#: Every solution needs c twice (once on each side of h1): a dead end waiting to happen.
SHARED = '''
    Shared 4 r
    r 0
    a 0
    b 0
    c 0
    h1 2 r 1 -
    a
    b
    h2 1 a 1 -
    c
    h3 1 b 1 -
    c
'''


#: The shipped example's first lower graph (the first leg's connection).
LEG1 = 'TableAssembly:h1:ConnectLegPlate'


def blocked_and_away() -> Planner:
    """The shipped example with the plate placed, the first leg's h2 failed (blocked) and
    the human away: a state that every picture must show as such."""
    planner = Planner(load_graph(SHIPPED))
    for kind, name in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                       (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
        assert planner.report(kind, name).accepted
    assert planner.report_failure('h2', LEG1, reason='grasp slipped').accepted
    assert planner.set_availability('human', False, 'on a call').accepted
    return planner


def write_file(folder, name: str, text: str) -> str:
    """Write one graph file (dedented) below folder; return its path."""
    path = os.path.join(str(folder), name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(textwrap.dedent(text).lstrip('\n'))
    return path


def offered(planner: Planner) -> list[tuple[str, str, str, object]]:
    """The feasible set as (kind, scope, name, cost) tuples, in the planner's order."""
    return [(item.kind, item.scope, item.name, cost) for item, cost in planner.feasible()]


def all_costs(planner: Planner) -> tuple[list, list, list, list]:
    """Every cost the planner keeps, through its public queries: the cost to finish each
    node and arc from below, and the cost of the best solution through each."""
    g = planner.graph
    return ([planner.below(n.id) for n in g.nodes],
            [planner.arc_below(a.id) for a in g.arcs],
            [planner.node_cost(n.id) for n in g.nodes],
            [planner.arc_cost(a.id) for a in g.arcs])


def snapshot(planner: Planner) -> tuple:
    """Everything a client can observe of a planner state, to compare before/after."""
    return (offered(planner), planner.remaining_cost, planner.solved, planner.dead_end,
            planner.dead_end_reason(), [(s.kind, s.scope, s.name, s.cost) for s in
                                        planner.plan()],
            planner.assignments(), planner.accepted_count,
            [planner.node_status(n.id) for n in planner.graph.nodes],
            all_costs(planner))


def finishes(call, seconds: float = 60.0, unblock=None):
    """Run `call` in a thread and return its value; fail (after `unblock()` lets it go) if it
    is still running after `seconds`: an open() blocked on a named pipe would be."""
    result = {}
    thread = threading.Thread(target=lambda: result.update(value=call()), daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        if unblock:
            unblock()
        pytest.fail(f'{call} was still blocked after {seconds} s')
    return result.get('value')

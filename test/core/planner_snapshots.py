"""What the core tests compare: graph files written into a folder, planner snapshots.

A module of its own, and test/core has no conftest.py: test/ros has one, only one module can
be imported under the name ``conftest``, and ``from conftest import ...`` in either folder
would then find the other's.
"""
from __future__ import annotations

import os
import textwrap

from andor_planner.core.planner import Planner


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

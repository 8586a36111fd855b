"""The task's structure as a JSON document (``~/graph``), and the state of every item in it
(``~/graph_state``): what a picture is drawn from, with no DOT to read back.

``andor_planner/graph/1`` holds what is fixed for one loaded graph: the hierarchy of
instances (each with its scope and the arc of the instance above that it refines), their
nodes (names; ``root`` and ``leaves`` number them in the instance's ``nodes``) and
hyper-arcs (``parent`` and ``children`` numbered the same way, agent, the file's cost, and
``refinement``: the scope of the lower instance that refines it, or null). It is built once
per load. Across the instances, nodes and arcs are numbered in document order (instance
0's first), and ``andor_planner/graph_state/1`` says per number what state each is in now,
as one letter each, so a state document of a big graph stays small.

    {"schema": "andor_planner/graph/1", "graph": "TableAssembly", "content_hash": "...",
     "agents": ["human", "robot"], "human": "human",
     "instances": [{"scope": "TableAssembly", "name": "TableAssembly", "depth": 0,
                    "upper": null,
                    "nodes": ["Plate_initialPose", "Plate_assemblyPose", ...],
                    "root": 6, "leaves": [0, 2, 3],
                    "arcs": [{"name": "h0", "parent": 1, "children": [0],
                              "agent": "robot", "cost": 1, "refinement": null},
                             {"name": "h1", "parent": 4, "children": [2, 1],
                              "agent": "robot", "cost": 1,
                              "refinement": "TableAssembly:h1:ConnectLegPlate"}, ...]},
                   {"scope": "TableAssembly:h1:ConnectLegPlate", ...,
                    "upper": {"graph": "TableAssembly", "arc": "h1"}, ...}]}

    {"schema": "andor_planner/graph_state/1", "graph": "TableAssembly",
     "content_hash": "...", "revision": 3, "nodes": "sfoo...", "arcs": "fobo...",
     "costs": [4, null, ...], "inactive": [1, 2], "failed": [[5, "robot", "no gripper"]],
     "away": ["human"]}

The state letters: nodes ``s`` solved, ``f`` feasible (offered now), ``c`` consumed, ``o``
not yet; arcs ``s`` solved, ``f`` feasible, ``b`` blocked (failed out, or its agent away),
``o`` not yet. ``costs`` is each arc's least remaining cost (null: no remaining solution
uses it), ``inactive`` the numbers of the lower instances not active, ``failed`` the arcs
failures block (number, agent, reason), ``away`` the agents not available.
"""
from __future__ import annotations

from typing import Optional

from .costs import cost_json
from .items import FEASIBLE, SOLVED
from .view import PlannerView

SCHEMA_GRAPH = 'andor_planner/graph/1'
SCHEMA_GRAPH_STATE = 'andor_planner/graph_state/1'

#: The state words of the letters in a graph_state document.
NODE_STATES = {'s': 'solved', 'f': 'feasible', 'c': 'consumed', 'o': 'open'}
ARC_STATES = {'s': 'solved', 'f': 'feasible', 'b': 'blocked', 'o': 'open'}


def graph_document(planner: PlannerView) -> dict:
    """The structure of the planner's loaded hierarchy (``andor_planner/graph/1``)."""
    g = planner.graph
    arc_agent = planner.arc_agent
    costs: dict = {}        # the file's cost -> its JSON value (a graph has few distinct)
    instances = []
    for inst in g.instances:
        # An instance's nodes are a range of ids: they are numbered from its start.
        first = inst.nodes.start
        nodes = [node.name for node in g.nodes[first:inst.nodes.stop]]
        arcs = []
        for arc in g.arcs[inst.arcs.start:inst.arcs.stop]:
            cost = costs.get(arc.cost, costs)
            if cost is costs:
                cost = costs[arc.cost] = cost_json(arc.cost)
            arcs.append({'name': arc.name, 'parent': arc.parent - first,
                         'children': [c - first for c in arc.children],
                         'agent': arc_agent[arc.id], 'cost': cost,
                         'refinement': None if arc.lower is None
                         else g.instances[arc.lower].scope})
        upper = None
        if inst.upper_arc is not None:
            arc = g.arcs[inst.upper_arc]
            upper = {'graph': g.instances[arc.instance].scope, 'arc': arc.name}
        instances.append({'scope': inst.scope, 'name': inst.name, 'depth': inst.depth,
                          'upper': upper, 'nodes': nodes, 'root': inst.root - first,
                          'leaves': [n - first for n in inst.leaves], 'arcs': arcs})
    return {'schema': SCHEMA_GRAPH, 'graph': g.top.scope, 'content_hash': g.content_hash,
            'agents': list(planner.agents.agents), 'human': planner.agents.human,
            'instances': instances}


def node_state(planner: PlannerView, n: int, offered: bool) -> str:
    """A node's state word (see NODE_STATES); `offered`: it is in the feasible set."""
    if planner.consumer(n) is not None:
        return 'consumed'
    status = planner.node_status(n)
    if status == SOLVED:
        return 'solved'
    return 'feasible' if status == FEASIBLE and offered else 'open'


def arc_state(planner: PlannerView, a: int, offered: bool) -> str:
    """A hyper-arc's state word (see ARC_STATES): blocked when failures keep it out or its
    agent is away (a refined arc is done by its lower graph, so never away)."""
    if planner.arc_solved(a):
        return 'solved'
    if planner.arc_failed_out(a) is not None or (
            planner.graph.arcs[a].lower is None
            and not planner.agent_available(planner.arc_agent[a])):
        return 'blocked'
    return 'feasible' if offered else 'open'


def _order(planner: PlannerView) -> tuple[list[int], list[int]]:
    """Node and arc ids in document order (instance by instance)."""
    g = planner.graph
    return ([n for inst in g.instances for n in inst.nodes],
            [a for inst in g.instances for a in inst.arcs])


def graph_state_document(planner: PlannerView) -> dict:
    """The state of every item of `graph_document`'s, by its number there
    (``andor_planner/graph_state/1``)."""
    g = planner.graph
    nodes, arcs = _order(planner)
    offered_nodes, offered_arcs = set(planner.feasible_node_ids()), set(planner.feasible_arc_ids())
    failed: list[list] = []
    number = {a: i for i, a in enumerate(arcs)}
    for a in planner.failed_arc_ids():
        out: Optional[tuple[str, str]] = planner.arc_failed_out(a)
        if out is not None and not planner.arc_solved(a):
            failed.append([number[a], out[0], out[1]])
    return {'schema': SCHEMA_GRAPH_STATE, 'graph': g.top.scope,
            'content_hash': g.content_hash, 'revision': planner.revision,
            'nodes': ''.join(node_state(planner, n, n in offered_nodes)[0] for n in nodes),
            'arcs': ''.join(arc_state(planner, a, a in offered_arcs)[0] for a in arcs),
            'costs': [cost_json(planner.arc_cost(a)) for a in arcs],
            'inactive': [i for i, inst in enumerate(g.instances)
                         if not planner.instance_active(inst.id)],
            'failed': failed, 'away': sorted(planner.unavailable_agents)}

"""Why the task can no longer be finished: the dead-end reason, in the graph's own words.

``root, which can no longer be produced (h2 needs a, which h1 consumed)``: for each way to
produce a node, the first input that cannot be had any more, followed down a few levels.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .items import INF

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView

#: Levels of producers followed below the node in question.
DEPTH = 3
#: Producers explained per node; the others are counted.
PRODUCERS_SHOWN = 4


def why_unreachable(view: 'PlannerView', n: int, depth: int = DEPTH) -> str:
    """Why node n can no longer be produced."""
    g = view.graph
    node = g.nodes[n]
    scope = g.instances[node.instance].scope
    label = node.name if node.instance == 0 else f'{scope}:{node.name}'
    reasons = []
    for a in node.producers[:PRODUCERS_SHOWN]:
        arc = g.arcs[a]
        failed = view.arc_failed_out(a)
        if failed is not None:
            agent, why = failed
            reasons.append(f'{arc.name} failed ({agent}' + (f': {why}' if why else '') + ')')
            continue
        blocked = view.arc_blocked(a)
        if blocked is not None:
            child, by = blocked
            reasons.append(f'{arc.name} needs {g.nodes[child].name}, which '
                           f'{g.arcs[by].name} consumed')
            continue
        agent = view.arc_agent[a]
        if not view.agent_available(agent) and not view.is_refined(a):
            why = view.unavailable_agents[agent]
            reasons.append(f'{arc.name} is for {agent}, who is unavailable'
                           + (f' ({why})' if why else ''))
            continue
        missing = next((i for i in view.arc_inputs(a) if view.below(i) == INF), None)
        if missing is None:
            continue
        if depth > 0:
            reasons.append(f'{arc.name} needs {why_unreachable(view, missing, depth - 1)}')
        else:
            reasons.append(f'{arc.name} needs {g.nodes[missing].name}, which can no '
                           'longer be produced')
    extra = len(node.producers) - PRODUCERS_SHOWN
    more = f' (and {extra} more)' if extra > 0 else ''
    return f'{label}, which can no longer be produced ({"; ".join(reasons)}{more})'

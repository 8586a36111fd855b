"""Who does what now: the assignment of feasible hyper-arcs to agents.

The rule: agents take arcs in order of cost (least first, then file order); each agent gets
at most one, and no two agents get arcs that share a child or a parent, since one would
consume what the other needs (they exclude each other). Arcs in no remaining solution are
never assigned.
"""
from __future__ import annotations

from typing import Optional, TYPE_CHECKING

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView


def assign(view: 'PlannerView') -> dict[str, Optional[int]]:
    """Agent -> the id of the hyper-arc it should do now (None: nothing for it)."""
    result: dict[str, Optional[int]] = {agent: None for agent in view.agents.agents}
    taken_nodes: set[int] = set()
    arcs = view.graph.arcs
    ranked = sorted((cost, a) for a in view.feasible_arc_ids()
                    if (cost := view.arc_cost(a)) is not None)
    for _, a in ranked:
        agent = view.arc_agent[a]
        if result.get(agent) is not None:
            continue
        touched = set(arcs[a].children)
        touched.add(arcs[a].parent)
        if touched & taken_nodes:
            continue
        result[agent] = a
        taken_nodes |= touched
    return result

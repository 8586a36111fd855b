"""The plan: the least-cost remaining solution, as steps in an executable order.

Children come before parents; each hyper-arc step names its agent, each node step is the
confirmation a client sends once the node is produced (left out with
``auto_solve_parents``, and for lower leaves solved on activation).
"""
from __future__ import annotations

from typing import Optional, TYPE_CHECKING

from .items import FEASIBLE, HYPERARC, NODE, PlanStep, SOLVED

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView


def least_cost_plan(view: 'PlannerView') -> list[PlanStep]:
    """The steps of the least-cost remaining solution ([] when solved or at a dead end)."""
    g = view.graph
    if view.solved or view.dead_end:
        return []
    steps: list[PlanStep] = []
    seen: set[int] = set()
    # Iterative post-order over needed nodes (hierarchies may be deeper than the recursion
    # limit); an entry (n, None) expands n, (n, arc) emits the steps that complete n.
    stack: list[tuple[int, Optional[int]]] = [(g.root, None)]
    while stack:
        n, chosen = stack.pop()
        if chosen is None:
            if n in seen:
                continue
            seen.add(n)
            status = view.node_status(n)
            if status == SOLVED:
                continue
            if status == FEASIBLE or not g.nodes[n].producers:
                if status == FEASIBLE or not view.is_free_lower_leaf(n):
                    steps.append(_node_step(view, n))
                continue
            best = view.best_producer(n)
            stack.append((n, best))
            stack.extend((i, None) for i in reversed(view.arc_inputs(best)))
        else:
            if not view.is_refined(chosen):
                item = view.arc_item(chosen)
                steps.append(PlanStep(HYPERARC, chosen, item.scope, item.name,
                                      view.arc_own_cost(chosen), view.arc_agent[chosen],
                                      view.arc_offered(chosen)))
            if not view.auto_solve_parents:
                steps.append(_node_step(view, n))
    return steps


def _node_step(view: 'PlannerView', n: int) -> PlanStep:
    item = view.node_item(n)
    return PlanStep(NODE, n, item.scope, item.name, view.node_own_cost(n), None,
                    view.node_offered(n))

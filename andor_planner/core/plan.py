"""The plan: the least-cost remaining solution, as steps in an executable order.

Children come before parents; each hyper-arc step names its agent, each node step is the
confirmation a client sends once the node is produced (left out with
``auto_solve_parents``, and for lower leaves solved on activation).
"""
from __future__ import annotations

from typing import Iterator, Optional, TYPE_CHECKING

from .items import FEASIBLE, HYPERARC, ItemKind, NODE, PlanStep, SOLVED

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView


def least_cost_plan(view: 'PlannerView') -> list[PlanStep]:
    """The steps of the least-cost remaining solution ([] when solved or at a dead end)."""
    steps: list[PlanStep] = []
    append = steps.append
    for kind, i in plan_order(view):
        if kind is NODE:
            append(_node_step(view, i))
        else:
            item = view.arc_item(i)
            append(PlanStep(HYPERARC, i, item.scope, item.name, view.arc_own_cost(i),
                            view.arc_agent[i], view.arc_offered(i)))
    return steps


def plan_extent(view: 'PlannerView', agent: Optional[str]) -> tuple[int, bool]:
    """How many steps `least_cost_plan` has, and whether one of them is `agent`'s (a node
    step's agent is None), without making the steps: the node's status fields need no
    more, and on a big graph the steps and their items are most of the plan's cost."""
    arc_agent = view.arc_agent
    count, found = 0, False
    for kind, i in plan_order(view):
        count += 1
        if not found:
            found = (None if kind is NODE else arc_agent[i]) == agent
    return count, found


def plan_order(view: 'PlannerView') -> Iterator[tuple[ItemKind, int]]:
    """The kind and id of each step of the least-cost remaining solution, in order
    (nothing when solved or at a dead end)."""
    g = view.graph
    if view.solved or view.dead_end:
        return
    # Looked up once: at 10 000 legs the walk visits 30 000 nodes.
    nodes, node_status, free_leaf = g.nodes, view.node_status, view.is_free_lower_leaf
    best_producer, arc_inputs, is_refined = view.best_producer, view.arc_inputs, \
        view.is_refined
    auto_solve_parents = view.auto_solve_parents
    seen: set[int] = set()
    # Iterative post-order over needed nodes (hierarchies may be deeper than the recursion
    # limit); an entry (n, None) expands n, (n, arc) emits the steps that complete n.
    stack: list[tuple[int, Optional[int]]] = [(g.root, None)]
    pop, push, extend = stack.pop, stack.append, stack.extend
    while stack:
        n, chosen = pop()
        if chosen is None:
            if n in seen:
                continue
            seen.add(n)
            status = node_status(n)
            if status == SOLVED:
                continue
            if status == FEASIBLE or not nodes[n].producers:
                if status == FEASIBLE or not free_leaf(n):
                    yield NODE, n
                continue
            best = best_producer(n)
            push((n, best))
            extend([(i, None) for i in reversed(arc_inputs(best))])
        else:
            if not is_refined(chosen):
                yield HYPERARC, chosen
            if not auto_solve_parents:
                yield NODE, n


def _node_step(view: 'PlannerView', n: int) -> PlanStep:
    item = view.node_item(n)
    return PlanStep(NODE, n, item.scope, item.name, view.node_own_cost(n), None,
                    view.node_offered(n))

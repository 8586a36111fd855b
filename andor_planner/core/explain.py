"""Why the task can no longer be finished: the dead-end reason, in the graph's own words.

``root, which can no longer be produced (h2 needs a, which h1 consumed)``: for each way to
produce a node, the first input that cannot be had any more, followed down a few levels.

`unreachable_tree` finds the causes once, as records; `why_unreachable` writes them as the
one-line reason of ``dead_end_reason``, and stuck.py as plain sentences for people.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, TYPE_CHECKING

from .items import INF

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView

#: Levels of producers followed below the node in question.
DEPTH = 3
#: Producers explained per node; the others are counted.
PRODUCERS_SHOWN = 4

#: The kinds of `Cause`.
FAILED, CONSUMED, AWAY, NEEDS, NEEDS_UNEXPLAINED = (
    'failed', 'consumed', 'away', 'needs', 'needs_unexplained')


@dataclass(slots=True)
class Cause:
    """Why one producing arc cannot run: `kind` says which fields are set.

    FAILED: `agent` failed it (`reason`). CONSUMED: it needs `node`, which the arc `by`
    consumed. AWAY: it is for `agent`, who is unavailable (`reason`). NEEDS: it needs
    `node`, explained in `below`. NEEDS_UNEXPLAINED: it needs `node`, not followed further.
    """

    kind: str
    arc: int
    agent: str = ''
    reason: str = ''
    node: int = -1
    by: int = -1
    below: Optional['Unreachable'] = None


@dataclass(slots=True)
class Unreachable:
    """A node that can no longer be produced, and why (for its first producers)."""

    node: int
    causes: list[Cause] = field(default_factory=list)
    #: Producers not explained (beyond PRODUCERS_SHOWN).
    more: int = 0


def unreachable_tree(view: 'PlannerView', n: int, depth: int = DEPTH) -> Unreachable:
    """The causes that keep node n from being produced, followed `depth` levels down."""
    g = view.graph
    node = g.nodes[n]
    out = Unreachable(n, more=max(0, len(node.producers) - PRODUCERS_SHOWN))
    for a in node.producers[:PRODUCERS_SHOWN]:
        cause = _cause(view, a, depth)
        if cause is not None:
            out.causes.append(cause)
    return out


def _cause(view: 'PlannerView', a: int, depth: int) -> Optional[Cause]:
    failed = view.arc_failed_out(a)
    if failed is not None:
        return Cause(FAILED, a, agent=failed[0], reason=failed[1])
    blocked = view.arc_blocked(a)
    if blocked is not None:
        return Cause(CONSUMED, a, node=blocked[0], by=blocked[1])
    agent = view.arc_agent[a]
    if not view.agent_available(agent) and not view.is_refined(a):
        return Cause(AWAY, a, agent=agent, reason=view.unavailable_agents[agent])
    missing = next((i for i in view.arc_inputs(a) if view.below(i) == INF), None)
    if missing is None:
        return None
    if depth > 0:
        return Cause(NEEDS, a, node=missing, below=unreachable_tree(view, missing, depth - 1))
    return Cause(NEEDS_UNEXPLAINED, a, node=missing)


def why_unreachable(view: 'PlannerView', n: int, depth: int = DEPTH) -> str:
    """Why node n can no longer be produced."""
    return _reason_text(view, unreachable_tree(view, n, depth))


def _reason_text(view: 'PlannerView', tree: Unreachable) -> str:
    g = view.graph
    node = g.nodes[tree.node]
    scope = g.instances[node.instance].scope
    label = node.name if node.instance == 0 else f'{scope}:{node.name}'
    reasons = []
    for c in tree.causes:
        arc = g.arcs[c.arc].name
        if c.kind == FAILED:
            reasons.append(f'{arc} failed ({c.agent}' + (f': {c.reason}' if c.reason else '')
                           + ')')
        elif c.kind == CONSUMED:
            reasons.append(f'{arc} needs {g.nodes[c.node].name}, which '
                           f'{g.arcs[c.by].name} consumed')
        elif c.kind == AWAY:
            reasons.append(f'{arc} is for {c.agent}, who is unavailable'
                           + (f' ({c.reason})' if c.reason else ''))
        elif c.kind == NEEDS:
            reasons.append(f'{arc} needs {_reason_text(view, c.below)}')
        else:
            reasons.append(f'{arc} needs {g.nodes[c.node].name}, which can no '
                           'longer be produced')
    more = f' (and {tree.more} more)' if tree.more > 0 else ''
    return f'{label}, which can no longer be produced ({"; ".join(reasons)}{more})'

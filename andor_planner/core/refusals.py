"""Why a report cannot be accepted now, in the graph's own words, with a code a program can
match on (`outcomes.RejectionCode`). Readers of the protocol state only: nothing here
changes it."""
from __future__ import annotations

from typing import Optional, TYPE_CHECKING

from .items import NODE, Status
from .outcomes import Rejection, RejectionCode as Code

if TYPE_CHECKING:   # pragma: no cover
    from .protocol import ProtocolState

OPEN, SOLVED = int(Status.OPEN), int(Status.SOLVED)


def why_rejected(state: ProtocolState, kind: str, item: int) -> Optional[Rejection]:
    """None when the item can be reported now, else the rejection."""
    # What is offered can be reported (the common case: clients report offers).
    if kind == NODE:
        return None if state.node_on[item] else _why_node(state, item)
    return None if state.arc_on[item] else _why_arc(state, item)


def _why_node(state: ProtocolState, n: int) -> Optional[Rejection]:
    g = state.graph
    node = g.nodes[n]
    if state.status[n] == SOLVED:
        if state.consumed_by[n] >= 0:
            return Rejection(Code.CONSUMED, f'node {node.name} is already solved and '
                             f'consumed by {g.arcs[state.consumed_by[n]].name}')
        return Rejection(Code.ALREADY_SOLVED, f'node {node.name} is already solved')
    if not state.instance_active(node.instance):
        return inactive_rejection(state, node.instance)
    if state.status[n] == OPEN:
        makers = ', '.join(g.arcs[a].name for a in node.producers)
        return Rejection(Code.NOT_FEASIBLE, f'node {node.name} is not feasible yet: it '
                         f'is produced by {makers}, and none of them is solved')
    return None


def _why_arc(state: ProtocolState, a: int) -> Optional[Rejection]:
    g = state.graph
    arc = g.arcs[a]
    if state.arc_solved[a]:
        return Rejection(Code.ALREADY_SOLVED, f'hyper-arc {arc.name} is already solved')
    if not state.instance_active(arc.instance):
        return inactive_rejection(state, arc.instance)
    if state.blocked[a]:
        c, by = state.consumer_of_child(a)
        return Rejection(Code.CONSUMED, f'hyper-arc {arc.name} can no longer run: its '
                         f'child {g.nodes[c].name} was consumed by {g.arcs[by].name}')
    parent = state.status[arc.parent]
    if parent != OPEN:
        return Rejection(Code.NOT_OFFERED, f'hyper-arc {arc.name} is not offered: its '
                         f'parent {g.nodes[arc.parent].name} is already '
                         f'{"solved" if parent == SOLVED else "feasible"}')
    if state.pending[a]:
        missing = [g.nodes[c].name for c in arc.children if state.status[c] != SOLVED]
        return Rejection(Code.NOT_FEASIBLE, f'hyper-arc {arc.name} is not feasible yet: '
                         'child(ren) ' + ', '.join(missing) + ' not solved')
    return None


def why_not_failable(state: ProtocolState, a: int) -> Optional[Rejection]:
    """None when arc a is offered now, so that it can be reported as failed."""
    arc = state.graph.arcs[a]
    if state.failed_out(a):
        agent, reason = state.last_failure[a] or ('', '')
        return Rejection(Code.BLOCKED, f'hyper-arc {arc.name} is already blocked: it '
                         f'failed {state.failures[a]} time(s), last by {agent}'
                         + (f' ({reason})' if reason else ''))
    rejection = _why_arc(state, a)
    if rejection is None and state.refined[a]:
        return Rejection(Code.NOT_OFFERED, f'hyper-arc {arc.name} is refined by a lower '
                         'graph; report the failure of the lower graph\'s hyper-arc')
    return rejection


def inactive_rejection(state: ProtocolState, inst: int) -> Rejection:
    g = state.graph
    scope = g.instances[inst].scope
    upper = g.instances[inst].upper_arc
    while upper is not None and g.arcs[upper].instance and not state.instance_active(
            g.arcs[upper].instance):
        upper = g.instances[g.arcs[upper].instance].upper_arc
    arc = g.arcs[upper]
    if state.arc_solved[upper]:
        state = 'it is already solved'
    elif state.blocked[upper] or state.status[arc.parent] != OPEN:
        state = 'it can no longer run'
    else:
        state = 'it is not feasible yet'
    return Rejection(Code.INACTIVE_INSTANCE, f'graph {scope} is not active: it refines '
                     f'hyper-arc {arc.name} of {g.scope_of_arc(upper)}, and {state}')

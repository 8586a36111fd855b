"""What a run offers, kept current: the activity of the lower instances and the offered
nodes and arcs (in file order, with membership by id), rebuilt at a reset and brought up to
date after every change from the items it changed (`ProtocolState.take_changes`). The
protocol state's derived part: these functions keep it, nothing else writes it.
"""
from __future__ import annotations

import bisect
import heapq
from typing import TYPE_CHECKING

from .items import Status

if TYPE_CHECKING:   # pragma: no cover
    from .protocol import ProtocolState

# Plain ints in the hot paths (an IntEnum compares more slowly than an int).
OPEN, FEASIBLE = int(Status.OPEN), int(Status.FEASIBLE)


def rebuild_offered(state: ProtocolState) -> None:
    """Instance activity and the offered items, from scratch (refilled in place, so
    that the view can hold on to them)."""
    g = state.graph
    refill = state._refill
    # Per instance: active (its upper arc, and every one above it, feasible and not
    # solved). Derived, kept current after every change.
    state.active = refill('active', [True] * len(g.instances))
    for inst in range(1, len(g.instances)):    # upper instances have smaller ids
        upper = state._upper[inst]
        state.active[inst] = state.arc_enabled(upper) and state.active[
            state._arc_instance[upper]]
    # The offered nodes and arcs, in file order, and membership by id.
    state.offered_nodes = refill('offered_nodes', sorted(
        n for n in state.feasible_nodes if state.active[state.node_instances[n]]))
    state.offered_arcs = refill('offered_arcs', sorted(
        a for a in state.enabled_arcs if _offered_now(state, a)))
    # Per node and per arc: offered now (what the lists above hold).
    state.node_on = refill('node_on', [False] * len(g.nodes))
    for n in state.offered_nodes:
        state.node_on[n] = True
    state.arc_on = refill('arc_on', [False] * len(g.arcs))
    for a in state.offered_arcs:
        state.arc_on[a] = True
    # Items whose offer started or stopped since a reader last took them (the view
    # keeps its list of offers with costs from these).
    state.toggled_nodes = refill('toggled_nodes', set())
    state.toggled_arcs = refill('toggled_arcs', set())


def _offered_now(state: ProtocolState, a: int) -> bool:
    return (a in state.enabled_arcs and state.status[state.arc_parents[a]] == OPEN
            and not state.refined[a] and state.failures[a] < state.failures_to_block
            and state.active[state._arc_instance[a]])


def refresh_offered(state: ProtocolState) -> None:
    """Bring activity and the offered items up to date after a change. Only changed
    items are looked at: an arc whose enablement or failures changed is itself marked
    changed; a changed node may change whether the arcs producing it are offered (its
    status) and, for refined ones, the activity of their lower instances."""
    dirty_nodes, dirty_arcs = state.dirty_nodes, state.dirty_arcs
    if not dirty_nodes and not dirty_arcs and not state.enabled_changed:
        return
    producers, lower, active = state.node_producers, state._lower, state.active
    arcs = dirty_arcs | state.enabled_changed
    state.enabled_changed.clear()
    for n in dirty_nodes:
        arcs.update(producers[n])
    todo = []
    for a in arcs:
        if lower[a] is not None:
            todo.append(lower[a])
    # (A refined arc changed: rare, and then the lower instances have work to do.)
    nodes = _refresh_activity(state, todo, dirty_nodes, arcs) if todo else dirty_nodes
    status, node_on, of = state.status, state.node_on, state.node_instances
    for n in nodes:
        on = status[n] == FEASIBLE and active[of[n]]
        if on != node_on[n]:
            node_on[n] = on
            _toggle(state.offered_nodes, n, on)
            state.toggled_nodes.add(n)
    arc_on, enabled, parent, refined = (state.arc_on, state.enabled_arcs, state.arc_parents,
                                        state.refined)
    failures, limit, arc_instance = state.failures, state.failures_to_block, \
        state._arc_instance
    for a in arcs:
        on = (a in enabled and status[parent[a]] == OPEN and not refined[a]
              and failures[a] < limit and active[arc_instance[a]])
        if on != arc_on[a]:
            arc_on[a] = on
            _toggle(state.offered_arcs, a, on)
            state.toggled_arcs.add(a)


def _refresh_activity(state: ProtocolState, todo: list[int], dirty_nodes: set[int],
                      arcs: set[int]) -> set[int]:
    """Bring the activity of the lower instances in `todo` (and of the ones below
    them) up to date; add the arcs of every instance whose activity changed to `arcs`,
    and return the changed nodes with the nodes of those instances."""
    nodes = set(dirty_nodes)
    g, lower, active = state.graph, state._lower, state.active
    # Upper instances first (smaller ids): a changed one passes its change on to
    # the instances refining its arcs.
    heapq.heapify(todo)
    done: set[int] = set()
    while todo:
        inst = heapq.heappop(todo)
        if inst in done:
            continue
        done.add(inst)
        upper = state._upper[inst]
        now = state.arc_enabled(upper) and active[state._arc_instance[upper]]
        if now == active[inst]:
            continue
        active[inst] = now
        instance = g.instances[inst]
        nodes.update(instance.nodes)
        arcs.update(instance.arcs)
        for a in instance.arcs:
            if lower[a] is not None:
                heapq.heappush(todo, lower[a])
    return nodes


def _toggle(offered: list[int], item: int, on: bool) -> None:
    """Insert item into, or remove it from, a sorted list of ids."""
    at = bisect.bisect_left(offered, item)
    if on:
        offered.insert(at, item)
    else:
        del offered[at]

"""The cost model's incremental update: the upward pass (``below``, inputs first) and the
downward pass (regrets, parents first) after a report, each from the items it changed.

These are `CostModel.update`'s two halves, kept in a room of their own: the model holds the
values and the formulas one item at a time (`CostModel._node_rel` and the others, used by
`CostModel.recompute_all`); here they are inlined, as these loops are the hot path of every
report. The test comparing an updated model with a fresh `recompute_all` keeps the copies
equal. The functions read the model's containers directly (they are its own passes).
"""
from __future__ import annotations

import bisect
import heapq
from typing import Iterable, TYPE_CHECKING

from .chains import Chain
from .items import INF, Number, Status

if TYPE_CHECKING:   # pragma: no cover
    from .costs import CostModel

# Plain ints in the hot paths (an IntEnum compares more slowly than an int).
OPEN, FEASIBLE, SOLVED = int(Status.OPEN), int(Status.FEASIBLE), int(Status.SOLVED)


def update_below(model: CostModel, dirty_nodes: Iterable[int], dirty_arcs: Iterable[int]
                 ) -> tuple[list[int], list[tuple[Chain, int]], list[int]]:
    """Upwards, inputs first. Returns the items whose map changed, the chain positions
    whose value may have moved, and the spines whose value became or stopped being
    INF."""
    (n_nodes, at_rank, alpha, beta, parent, frame, status, can_run, node_own, arc_own,
     producers, ext_plain, ext_chain, fin, rank) = model._below_statics
    heap = _below_seeds(model, dirty_nodes, dirty_arcs)
    heappush, heappop = heapq.heappush, heapq.heappop
    chain_value = model._chain_value
    changed, moved, inf_moved = model._changes
    changed.clear()
    moved.clear()
    inf_moved.clear()
    # An item may be pushed more than once; what it raises ranks above it, so its
    # copies pop one after the other and all but the first are skipped.
    last, count = -1, 0
    # The two formulas (`_node_rel`, `_arc_rel`) inline: this loop is the hot path.
    while heap:
        r = heappop(heap)
        if r == last:
            continue
        last = r
        count += 1
        item = at_rank[r]
        if item < n_nodes:
            st = status[item]
            if st == SOLVED:
                a, b = INF, 0
            elif st == FEASIBLE or not producers[item]:
                a, b = INF, node_own[item]
            else:
                a = b = INF
                for x in producers[item]:
                    x += n_nodes
                    if alpha[x] < a:
                        a = alpha[x]
                    if beta[x] < b:
                        b = beta[x]
                own = node_own[item]
                a, b = own + a, own + b
        else:
            arc = item - n_nodes
            if not can_run[arc]:
                a = b = INF
            else:
                b = arc_own[arc]
                for i in ext_plain[arc]:
                    b += beta[i]
                for i in ext_chain[arc]:
                    b += chain_value(i)
                a, f = INF, fin[arc]
                if f >= 0:
                    a, b = (b, INF) if f == frame[item] else (b + alpha[f], b + beta[f])
        old_a, old_b = alpha[item], beta[item]
        if a == old_a and b == old_b:
            continue
        alpha[item], beta[item] = a, b
        changed.append(item)
        f = frame[item]
        if f >= 0:
            # Count the items of f's block whose map has both parts finite.
            mixed = INF not in (a, b)
            if mixed != (INF not in (old_a, old_b)):
                model._mixed(f, (-1, 1)[mixed])
        if item >= n_nodes:
            heappush(heap, rank[parent[arc]])
        else:
            _raise_above(model, item, a, b, heap, moved, inf_moved)
    model.last_update_size = count
    return changed, moved, inf_moved


def _below_seeds(model: CostModel, dirty_nodes: Iterable[int], dirty_arcs: Iterable[int]
                 ) -> list[int]:
    """The upward pass's heap: the ranks of the changed items."""
    rank, n_nodes = model._rank, model._n
    # Plain loops: a report changes a handful of items, and builtins (map) cost more
    # to set up than they save on so few.
    heap = model._below_heap         # (empty: every pass pops it to the end)
    for n in dirty_nodes:
        heap.append(rank[n])
    for a in dirty_arcs:
        heap.append(rank[n_nodes + a])
    heapq.heapify(heap)
    return heap


def _raise_above(model: CostModel, n: int, a: Number, b: Number, heap: list[int],
                 moved: list[tuple[Chain, int]], inf_moved: list[int]) -> None:
    """Node n got a new map: push the arcs whose below it changes (its users, and for a
    chain node the arcs outside the chain that use nodes above it)."""
    n_nodes, rank, frame = model._n, model._rank, model.chains.frame
    heappush = heapq.heappush
    if model.chains.chain_of[n] is not None:
        for r in _chain_node_moved(model, n, a, b, moved, inf_moved):
            heappush(heap, r)
    for u in model._dp_users[n]:
        # Arcs framed by this node are relative to it: its change is not theirs.
        if frame[n_nodes + u] != n:
            heappush(heap, rank[n_nodes + u])


def _chain_node_moved(model: CostModel, n: int, a: Number, b: Number,
                      moved: list[tuple[Chain, int]], inf_moved: list[int]
                      ) -> tuple[int, ...]:
    """A chain node got a new map: update its chain's tree and INF flags. Returns the
    ranks of the arcs outside the chain that use nodes above it (their values moved
    too)."""
    chains = model.chains
    chain, pos = chains.chain_of[n], chains.pos_of[n]
    chain.set(pos, a, b)
    moved.append((chain, pos))
    _track_inf(model, chain, pos, inf_moved)
    ext = chain.ext
    if not ext or ext[-1] <= pos:
        return ()
    rank, n_nodes, ext_users = model._rank, model._n, chains.ext_users
    raised = []
    for i in ext[bisect.bisect_right(ext, pos):]:
        for u in ext_users[chain.nodes[i]]:
            raised.append(rank[n_nodes + u])
    return tuple(raised)


def _track_inf(model: CostModel, chain: Chain, pos: int, inf_moved: list[int]) -> None:
    """Keep `x_inf` of the chain's nodes from pos up; note the ones that changed."""
    nodes, x_inf, alpha, beta = chain.nodes, model.x_inf, model.alpha, model.beta
    below_inf = pos > 0 and x_inf[nodes[pos - 1]]
    while pos < len(nodes):
        n = nodes[pos]
        now = beta[n] == INF and (alpha[n] == INF or below_inf)
        if now == x_inf[n]:
            return
        x_inf[n] = now
        inf_moved.append(n)
        below_inf = now
        pos += 1


def update_regrets(model: CostModel, changed: list[int], dirty_nodes: Iterable[int],
                   moved: list[tuple[Chain, int]], inf_moved: list[int]) -> None:
    """Downwards, parents first. A changed below[p] changes the regret of every arc
    producing p; a changed arc_below changes that arc's regret; a moved chain value
    changes the regrets in the blocks above it that depend on its actual value."""
    heap = _regret_seeds(model, changed, dirty_nodes, moved, inf_moved)
    (n_nodes, at_rank, rank, regret, arc_regret, producers, inputs, touched_nodes,
     touched_arcs, status, parent, node_own, dp_users, alpha, beta, frame, x_inf,
     root) = model._regret_statics
    heappush, heappop = heapq.heappush, heapq.heappop
    xs = model._xs
    xs.clear()
    value_of = model._value
    last = 1       # copies pop one after the other (as in `update_below`); keys <= 0
    # The two formulas (`_node_regret`, `_arc_regret`) inline, for plain items.
    while heap:
        k = heappop(heap)
        if k == last:
            continue
        last = k
        item = at_rank[-k]
        if item < n_nodes:
            if item == root:
                continue            # its regret is 0, always
            value = INF
            for a in dp_users[item]:
                if arc_regret[a] < value:
                    value = arc_regret[a]
            if value == regret[item]:
                continue
            regret[item] = value
            touched_nodes.add(item)
            for a in producers[item]:
                heappush(heap, -rank[n_nodes + a])
        else:
            a = item - n_nodes
            p = parent[a]
            if status[p] != OPEN or regret[p] == INF:
                value = INF
            elif frame[item] < 0 > frame[p]:      # neither framed: both values are their beta
                value = INF if beta[item] == INF else \
                    regret[p] + node_own[p] + beta[item] - beta[p]
            elif frame[item] == frame[p] and beta[item] == beta[p] == INF:
                # Both shifts of one frame (not none: that was the case above): the
                # frame's value cancels out.
                value = INF if alpha[item] == INF or x_inf[frame[item]] else \
                    regret[p] + node_own[p] + alpha[item] - alpha[p]
            else:
                ab = value_of(item, xs)
                value = INF if ab == INF else \
                    regret[p] + node_own[p] + ab - value_of(p, xs)
            if value == arc_regret[a]:
                continue
            arc_regret[a] = value
            touched_arcs.add(a)
            for i in inputs[a]:
                heappush(heap, -rank[i])


def _regret_seeds(model: CostModel, changed: list[int], dirty_nodes: Iterable[int],
                  moved: list[tuple[Chain, int]], inf_moved: list[int]
                  ) -> list[int]:
    """The downward pass's heap: the items whose regret may change, as negative ranks
    (it pops parents first)."""
    n_nodes, producers, rank = model._n, model._producers, model._rank
    heap = model._regret_heap        # (empty: every pass pops it to the end)
    for item in changed:
        if item < n_nodes:
            for a in producers[item]:
                heap.append(-rank[n_nodes + a])
        else:
            heap.append(-rank[item])
    status, was_open = model._status, model._was_open
    for n in dirty_nodes:
        if (status[n] == OPEN) != was_open[n]:
            was_open[n] = not was_open[n]
            for a in producers[n]:
                heap.append(-rank[n_nodes + a])
    if moved or inf_moved:
        block_arcs = model.chains.block_arcs
        for chain, pos in moved:
            mixed = chain.mixed
            if mixed and mixed[-1] >= pos:
                for i in mixed[bisect.bisect_left(mixed, pos):]:
                    heap.extend(-rank[n_nodes + a] for a in block_arcs[chain.nodes[i]])
        for n in inf_moved:
            heap.extend(-rank[n_nodes + a] for a in block_arcs.get(n, ()))
    heapq.heapify(heap)
    return heap

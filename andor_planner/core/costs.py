"""The cost model: what is still to pay, kept current by an incremental dynamic programme.

Costs are a dynamic programme over the AND/OR DAG (never an enumeration of solution trees):

* ``below[n]``: least cost still to pay to have node n solved (0 once solved, its own cost
  while feasible, else its cost plus the best producing arc).
* ``arc_below[a]``: the arc's cost plus ``below`` of its inputs (its children, and for a
  refined arc the root of its lower graph, which is what the arc then costs).
* ``regret[n]``: how much more than the best remaining solution (``below[root]``) the best
  complete solution that needs n costs; ``arc_regret[a]`` the same for solutions using arc a.
  So an item's cost is ``below[root] + regret``.

Regrets are relative to the root on purpose: solving a step of the best solution lowers the
root's cost, and with absolute values every item of the graph would change; relative to the
root almost nothing does. After a change only the items whose values change are recomputed:
upwards (by topological rank) for ``below``, then downwards for the regrets.

The same two formulas (`node_value`, `arc_value`) give the static best cost of a single
graph file, which the loader compares with the cost a refining arc states.
"""
from __future__ import annotations

import bisect
from fractions import Fraction
import heapq
import itertools
from typing import Callable, Iterable, Optional, TYPE_CHECKING

from .chains import Chain, decompose
from .graph_file import bottom_up, Cost, GraphDescription, producers_by_parent
from .items import INF, LowerLeaves, Number, Status

if TYPE_CHECKING:   # pragma: no cover
    from .graph import TaskGraph
    from .protocol import ProtocolState

# Plain ints in the hot paths (an IntEnum compares more slowly than an int).
OPEN, FEASIBLE, SOLVED = int(Status.OPEN), int(Status.FEASIBLE), int(Status.SOLVED)


# ---------------------------------------------------------------------------------------
# the formulas, and how costs are written
def node_value(own: Number, best_producer: Number) -> Number:
    """Cost to have a node that still needs producing: its own cost plus its best arc."""
    return INF if best_producer == INF else own + best_producer


def arc_value(base: Number, inputs: Iterable[Number]) -> Number:
    """Cost to run an arc: its own cost plus what its inputs still cost."""
    total = base
    for value in inputs:
        total += value
    return total


def cost_json(value) -> Optional[float]:
    """A cost as JSON: exact ints stay ints, decimals become floats, no solution is null."""
    if value is None or value == INF:
        return None
    if isinstance(value, Fraction):
        return int(value) if value.denominator == 1 else float(value)
    return value


def format_cost(value) -> str:
    """A cost for people: ``3``, ``2.5``, or ``none`` where no solution remains. Sums of
    decimals can be whole (0.5 + 1.5 is written 2)."""
    value = cost_json(value)
    if value is None:
        return 'none'
    return f'{value:.10g}' if isinstance(value, float) else str(value)


def static_best_cost(desc: GraphDescription, arc_cost: dict[str, Optional[Cost]]
                     ) -> Optional[Cost]:
    """Least cost of a solution of one (clean) file from its initial state; `arc_cost`
    gives each arc's cost (a refined arc: its lower graph's; None: cannot be done)."""
    producers = producers_by_parent(desc)
    own = {n.name: n.cost for n in desc.nodes}
    memo: dict[str, Number] = {}
    for top in bottom_up(desc.root, producers):
        makers = producers.get(top)
        if not makers:
            memo[top] = own[top]
            continue
        options = [arc_value(INF if arc_cost.get(a.name) is None else arc_cost[a.name],
                             (memo[c] for c in a.children)) for a in makers]
        memo[top] = node_value(own[top], min(options))
    best = memo[desc.root]
    return None if best == INF else best


# ---------------------------------------------------------------------------------------
class CostModel:
    """``below`` and ``regret`` for every node and arc of one run, kept current.

    It reads the protocol state (which nodes are solved or feasible, which arcs are solved
    or can no longer run) and never changes it. After protocol changes, `update` gets the
    nodes and arcs whose state changed and recomputes what they can reach.

    ``below`` is kept as (alpha, beta) per item, relative to the item's frame (see
    `chains`): the absolute value is ``min(below[frame] + alpha, beta)``, or beta where
    the item has no frame. Regrets are kept as plain numbers.
    """

    def __init__(self, graph: 'TaskGraph', state: 'ProtocolState', lower_leaves: str):
        g = graph
        self._state = state
        n_nodes = len(g.nodes)
        self._n = n_nodes
        self._root = g.root
        # Leaves of a lower instance stand for the upper arc's children; under 'auto' they
        # are solved for free on activation, so they cost nothing.
        free = state.lower_leaves_set if lower_leaves == LowerLeaves.AUTO else frozenset()
        self.node_own: tuple[Cost, ...] = tuple(0 if n.id in free else n.cost
                                                for n in g.nodes)
        self.arc_own: tuple[Cost, ...] = tuple(0 if a.lower is not None else a.cost
                                               for a in g.arcs)
        self.inputs = state.inputs
        self._dp_users = state.dp_users
        self._parent = tuple(a.parent for a in g.arcs)
        self._producers = tuple(n.producers for n in g.nodes)
        self._users = tuple(n.users for n in g.nodes)
        order = self._topological_order(g)
        # The propagation heaps hold bare ranks (int comparisons are cheaper than tuples).
        self._at_rank = order
        self._rank = [0] * len(order)
        for r, item in enumerate(order):
            self._rank[item] = r
        self.chains = decompose(n_nodes, g.root, self._producers, self._dp_users,
                                self.inputs, self._parent,
                                tuple(n.instance for n in g.nodes), order)
        total = len(order)
        self.alpha: list[Number] = [INF] * total
        self.beta: list[Number] = [INF] * total
        #: Per chain node: below is INF (kept so that regrets need no chain query).
        self.x_inf: list[bool] = [False] * n_nodes
        #: Per spine: how many items of the block it frames have alpha and beta finite.
        self.mixed_count: list[int] = [0] * n_nodes
        self.regret: list[Number] = [INF] * n_nodes
        self.arc_regret: list[Number] = [INF] * len(g.arcs)
        #: Items whose below was recomputed by the last `update` (a measure of its work).
        self.last_update_size = 0

    def _topological_order(self, g: 'TaskGraph') -> list[int]:
        """Items (nodes 0..N-1, arcs N..) with inputs before arcs and arcs before their
        parents; leaves first, then breadth-first, so that nodes a change cannot reach
        tend to come before it."""
        n_nodes = self._n
        total = n_nodes + len(g.arcs)
        indegree = [len(p) for p in self._producers] + [len(i) for i in self.inputs]
        order = [i for i in range(total) if indegree[i] == 0]
        k = 0
        while k < len(order):
            item = order[k]
            k += 1
            if item < n_nodes:
                for a in self._dp_users[item]:
                    indegree[n_nodes + a] -= 1
                    if indegree[n_nodes + a] == 0:
                        order.append(n_nodes + a)
            else:
                p = self._parent[item - n_nodes]
                indegree[p] -= 1
                if indegree[p] == 0:
                    order.append(p)
        if len(order) != total:  # pragma: no cover - the loader rejects cycles
            raise ValueError('the graph has a cycle')
        return order

    # ------------------------------------------------------------------------------------
    # queries
    @property
    def remaining(self) -> Number:
        """Least cost of a complete remaining solution (INF: none is left)."""
        return self.node_below(self._root)

    def node_cost(self, n: int) -> Number:
        """Least remaining cost of a complete solution that needs node n."""
        return self.remaining + self.regret[n]

    def arc_cost(self, a: int) -> Number:
        """Least remaining cost of a complete solution that uses arc a."""
        return self.remaining + self.arc_regret[a]

    def node_below(self, n: int) -> Number:
        """Least cost still to pay to have node n solved."""
        if self.chains.chain_of[n] is not None:
            return self._chain_value(n)
        return self._value(n)

    def arc_below(self, a: int) -> Number:
        """Least cost still to pay to run arc a."""
        return self._value(self._n + a)

    def _value(self, item: int, xs: Optional[dict[int, Number]] = None) -> Number:
        """The absolute below of an item (nodes 0..N-1, arcs N..); `xs` caches the values
        of frames."""
        f = self.chains.frame[item]
        alpha, beta = self.alpha[item], self.beta[item]
        if f < 0 or alpha == INF or self.x_inf[f]:
            return beta
        x = xs.get(f) if xs is not None else None
        if x is None:
            x = self._chain_value(f)
            if xs is not None:
                xs[f] = x
        v = x + alpha
        return v if v < beta else beta

    def _chain_value(self, n: int) -> Number:
        chains = self.chains
        chain = chains.chain_of[n]
        if chain is None:
            return self.beta[n]
        pos = chains.pos_of[n]
        return chain.top() if pos == len(chain.nodes) - 1 else chain.value(pos)

    def below_values(self) -> tuple[list[Number], list[Number]]:
        """below of every node and of every arc (O(graph): for checks and pictures)."""
        xs: dict[int, Number] = {}
        for chain in self.chains.chains:
            xs.update(zip(chain.nodes, chain.values()))
        value = self._value
        total = len(self.alpha)
        return ([value(i, xs) for i in range(self._n)],
                [value(i, xs) for i in range(self._n, total)])

    def best_producer(self, n: int, xs: Optional[dict[int, Number]] = None) -> int:
        """The producing arc of n that the least-cost solution uses (file order on ties)."""
        value, base = self._value, self._n
        if xs is None:
            xs = {}
        return min(self._producers[n], key=lambda a: (value(base + a, xs), a))

    def frame_values(self) -> dict[int, Number]:
        """below of every chain node (O(graph)), for many `best_producer` calls."""
        xs: dict[int, Number] = {}
        for chain in self.chains.chains:
            xs.update(zip(chain.nodes, chain.values()))
        return xs

    def representation(self) -> tuple:
        """Everything the model keeps, for comparing an incremental model with a fresh
        one on the same protocol state."""
        return (self.alpha, self.beta, self.x_inf, self.mixed_count, self.regret,
                self.arc_regret, [(c.ta, c.tb, c.mixed) for c in self.chains.chains])

    # ------------------------------------------------------------------------------------
    # the programme, one item at a time
    def _node_rel(self, n: int) -> tuple[Number, Number]:
        status = self._state.status[n]
        if status == SOLVED:
            return INF, 0
        producers = self._producers[n]
        if status == FEASIBLE or not producers:
            return INF, self.node_own[n]
        alpha, beta, base = self.alpha, self.beta, self._n
        ba = bb = INF
        for a in producers:
            x = alpha[base + a]
            if x < ba:
                ba = x
            x = beta[base + a]
            if x < bb:
                bb = x
        own = self.node_own[n]
        # own + INF is INF: no special case (node_value's rule).
        return own + ba, own + bb

    def _arc_rel(self, a: int, chain_value: Callable[[int], Number]
                 ) -> tuple[Number, Number]:
        """`chain_value` gives below of a chain node used as a plain input."""
        if not self._state.can_run[a]:
            return INF, INF
        chains = self.chains
        beta = self.beta
        total = self.arc_own[a]
        for i in chains.ext_plain[a]:
            total += beta[i]
        for i in chains.ext_chain[a]:
            total += chain_value(i)
        f = chains.fin[a]
        if f < 0:
            return INF, total
        if f == chains.frame[self._n + a]:       # the spine itself: below[spine] = x
            return total, INF
        return total + self.alpha[f], total + beta[f]

    def _arc_regret(self, a: int, xs: dict[int, Number]) -> Number:
        """regret[parent] plus how much worse a is than the parent's best arc."""
        p = self._parent[a]
        if self._state.status[p] != OPEN:
            return INF
        up = self.regret[p]
        if up == INF:
            return INF
        item = self._n + a
        frame = self.chains.frame
        f = frame[item]
        alpha, beta = self.alpha, self.beta
        if f >= 0 and f == frame[p] and beta[item] == INF and beta[p] == INF:
            # Both shifts of one frame: the frame's value cancels out.
            ab = alpha[item]
            if ab == INF or self.x_inf[f]:
                return INF
            return up + self.node_own[p] + ab - alpha[p]
        ab = self._value(item, xs)
        if ab == INF:
            return INF
        return up + self.node_own[p] + ab - self._value(p, xs)

    # ------------------------------------------------------------------------------------
    def recompute_all(self) -> None:
        """Every value from scratch (at the start and after a reset)."""
        n_nodes = self._n
        chains = self.chains
        frame = chains.frame
        alpha, beta = self.alpha, self.beta
        absolute: list[Number] = [INF] * len(alpha)
        # Chain values come from `absolute` while the trees are not built yet.
        chain_value = absolute.__getitem__
        for item in self._at_rank:
            if item < n_nodes:
                a, b = self._node_rel(item)
            else:
                a, b = self._arc_rel(item - n_nodes, chain_value)
            alpha[item], beta[item] = a, b
            f = frame[item]
            if f < 0 or a == INF:
                absolute[item] = b
            else:
                v = absolute[f] + a
                absolute[item] = v if v < b else b
        for chain in chains.chains:
            chain.build(alpha, beta)
            chain.mixed = []
        self.mixed_count = [0] * n_nodes
        for item, f in enumerate(frame):
            if f >= 0 and alpha[item] != INF and beta[item] != INF:
                self._mixed(f, 1)
        self.x_inf = [chains.chain_of[n] is not None and absolute[n] == INF
                      for n in range(n_nodes)]
        xs = {n: absolute[n] for n in range(n_nodes)}
        for item in reversed(self._at_rank):
            if item < n_nodes:
                self.regret[item] = self._node_regret(item)
            else:
                self.arc_regret[item - n_nodes] = self._arc_regret(item - n_nodes, xs)

    def _node_regret(self, n: int) -> Number:
        # No test of below[n] == INF: then every arc using n has arc_below INF, so its
        # arc_regret is INF too.
        if n == self._root:
            return 0
        arc_regret = self.arc_regret
        best = INF
        for a in self._dp_users[n]:
            r = arc_regret[a]
            if r < best:
                best = r
        return best

    def _mixed(self, f: int, delta: int) -> None:
        """Count an item of f's block whose map has both parts finite (or stop counting)."""
        count = self.mixed_count[f] + delta
        self.mixed_count[f] = count
        if count == (1 if delta > 0 else 0):
            chain = self.chains.chain_of[f]
            pos = self.chains.pos_of[f]
            at = bisect.bisect_left(chain.mixed, pos)
            if delta > 0:
                chain.mixed.insert(at, pos)
            else:
                del chain.mixed[at]

    def update(self, dirty_nodes: Iterable[int], dirty_arcs: Iterable[int]) -> None:
        """Recompute only what changes of these nodes' and arcs' state can reach."""
        dirty_nodes, dirty_arcs = list(dirty_nodes), list(dirty_arcs)
        changed, moved, inf_moved = self._update_below(dirty_nodes, dirty_arcs)
        self._update_regrets(changed, dirty_nodes, dirty_arcs, moved, inf_moved)

    def _update_below(self, dirty_nodes: list[int], dirty_arcs: list[int]
                      ) -> tuple[list[int], list[tuple[Chain, int]], list[int]]:
        """Upwards, inputs first. Returns the items whose map changed, the chain positions
        whose value may have moved, and the spines whose value became or stopped being
        INF."""
        n_nodes, rank, at_rank = self._n, self._rank, self._at_rank
        heappush, heappop = heapq.heappush, heapq.heappop
        alpha, beta, dp_users, parent = self.alpha, self.beta, self._dp_users, self._parent
        chains = self.chains
        frame, chain_of, pos_of, ext_users = (chains.frame, chains.chain_of, chains.pos_of,
                                              chains.ext_users)
        node_rel, arc_rel, chain_value = self._node_rel, self._arc_rel, self._chain_value
        heap: list[int] = []
        queued: set[int] = set()
        for n in dirty_nodes:
            for item in (n, *(n_nodes + a for a in self._users[n])):
                r = rank[item]
                if r not in queued:
                    queued.add(r)
                    heappush(heap, r)
        for a in dirty_arcs:
            r = rank[n_nodes + a]
            if r not in queued:
                queued.add(r)
                heappush(heap, r)
        changed: list[int] = []
        moved: list[tuple[Chain, int]] = []
        inf_moved: list[int] = []
        while heap:
            item = at_rank[heappop(heap)]
            if item < n_nodes:
                a, b = node_rel(item)
            else:
                a, b = arc_rel(item - n_nodes, chain_value)
            old_a, old_b = alpha[item], beta[item]
            if a == old_a and b == old_b:
                continue
            alpha[item], beta[item] = a, b
            changed.append(item)
            f = frame[item]
            if f >= 0:
                was = old_a != INF and old_b != INF
                now = a != INF and b != INF
                if was != now:
                    self._mixed(f, 1 if now else -1)
            if item >= n_nodes:
                r = rank[parent[item - n_nodes]]
                if r not in queued:
                    queued.add(r)
                    heappush(heap, r)
                continue
            users = dp_users[item]
            chain = chain_of[item]
            if chain is not None:
                pos = pos_of[item]
                chain.set(pos, a, b)
                moved.append((chain, pos))
                self._track_inf(chain, pos, inf_moved)
                ext = chain.ext
                above = ext[bisect.bisect_right(ext, pos):] if ext and ext[-1] > pos else ()
                for i in above:
                    for u in ext_users[chain.nodes[i]]:
                        r = rank[n_nodes + u]
                        if r not in queued:
                            queued.add(r)
                            heappush(heap, r)
            for u in users:
                # Arcs framed by this node are relative to it: its change is not theirs.
                if frame[n_nodes + u] != item:
                    r = rank[n_nodes + u]
                    if r not in queued:
                        queued.add(r)
                        heappush(heap, r)
        self.last_update_size = len(queued)
        return changed, moved, inf_moved

    def _track_inf(self, chain: Chain, pos: int, inf_moved: list[int]) -> None:
        """Keep `x_inf` of the chain's nodes from pos up; note the ones that changed."""
        nodes, x_inf, alpha, beta = chain.nodes, self.x_inf, self.alpha, self.beta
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

    def _update_regrets(self, changed: list[int], dirty_nodes: list[int],
                        dirty_arcs: list[int], moved: list[tuple[Chain, int]],
                        inf_moved: list[int]) -> None:
        """Downwards, parents first. A changed below[p] changes the regret of every arc
        producing p; a changed arc_below changes that arc's regret; a moved chain value
        changes the regrets in the blocks above it that depend on its actual value."""
        n_nodes, rank, at_rank = self._n, self._rank, self._at_rank
        heappush, heappop = heapq.heappush, heapq.heappop
        regret, arc_regret, producers, inputs = (self.regret, self.arc_regret,
                                                 self._producers, self.inputs)
        block_arcs = self.chains.block_arcs
        heap: list[int] = []
        queued: set[int] = set()

        def push(item: int) -> None:
            r = rank[item]
            if r not in queued:
                queued.add(r)
                heappush(heap, -r)

        for item in itertools.chain(changed, dirty_nodes):
            push(item)
            if item < n_nodes:
                for a in producers[item]:
                    push(n_nodes + a)
        for a in dirty_arcs:
            push(n_nodes + a)
        for chain, pos in moved:
            mixed = chain.mixed
            if mixed and mixed[-1] >= pos:
                for i in mixed[bisect.bisect_left(mixed, pos):]:
                    for a in block_arcs[chain.nodes[i]]:
                        push(n_nodes + a)
        for n in inf_moved:
            for a in block_arcs.get(n, ()):
                push(n_nodes + a)
        xs: dict[int, Number] = {}
        arc_regret_of, node_regret_of = self._arc_regret, self._node_regret
        while heap:
            item = at_rank[-heappop(heap)]
            if item < n_nodes:
                value = node_regret_of(item)
                if value != regret[item]:
                    regret[item] = value
                    for a in producers[item]:
                        push(n_nodes + a)
            else:
                a = item - n_nodes
                value = arc_regret_of(a, xs)
                if value != arc_regret[a]:
                    arc_regret[a] = value
                    for i in inputs[a]:
                        push(i)

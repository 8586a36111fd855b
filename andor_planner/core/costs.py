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

from fractions import Fraction
import heapq
import itertools
from typing import Callable, Iterable, Optional, TYPE_CHECKING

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
        self._rank = self._topological_ranks(g)
        # The propagation heaps hold bare ranks (int comparisons are cheaper than tuples).
        self._at_rank = [0] * len(self._rank)
        for item, r in enumerate(self._rank):
            self._at_rank[r] = item
        self.below: list[Number] = [0] * n_nodes
        self.arc_below: list[Number] = [INF] * len(g.arcs)
        self.regret: list[Number] = [INF] * n_nodes
        self.arc_regret: list[Number] = [INF] * len(g.arcs)

    def _topological_ranks(self, g: 'TaskGraph') -> list[int]:
        """Ranks over nodes (ids 0..N-1) and arcs (ids N..): inputs before arcs, arcs
        before their parents."""
        n_nodes = self._n
        total = n_nodes + len(g.arcs)
        indegree = [len(p) for p in self._producers] + [len(i) for i in self.inputs]
        ready = [i for i in range(total) if indegree[i] == 0]
        rank = [0] * total
        order = 0
        while ready:
            item = ready.pop()
            rank[item] = order
            order += 1
            if item < n_nodes:
                for a in self._dp_users[item]:
                    indegree[n_nodes + a] -= 1
                    if indegree[n_nodes + a] == 0:
                        ready.append(n_nodes + a)
            else:
                p = self._parent[item - n_nodes]
                indegree[p] -= 1
                if indegree[p] == 0:
                    ready.append(p)
        if order != total:  # pragma: no cover - the loader rejects cycles
            raise ValueError('the graph has a cycle')
        return rank

    # ------------------------------------------------------------------------------------
    # queries
    @property
    def remaining(self) -> Number:
        """Least cost of a complete remaining solution (INF: none is left)."""
        return self.below[self._root]

    def node_cost(self, n: int) -> Number:
        """Least remaining cost of a complete solution that needs node n."""
        return self.below[self._root] + self.regret[n]

    def arc_cost(self, a: int) -> Number:
        """Least remaining cost of a complete solution that uses arc a."""
        return self.below[self._root] + self.arc_regret[a]

    def best_producer(self, n: int) -> int:
        """The producing arc of n that the least-cost solution uses (file order on ties)."""
        arc_below = self.arc_below
        return min(self._producers[n], key=lambda a: (arc_below[a], a))

    # ------------------------------------------------------------------------------------
    # the programme, one item at a time
    def _node_below(self, n: int) -> Number:
        status = self._state.status[n]
        if status == SOLVED:
            return 0
        if status == FEASIBLE or not self._producers[n]:
            return self.node_own[n]
        arc_below = self.arc_below
        return node_value(self.node_own[n], min(arc_below[a] for a in self._producers[n]))

    def _arc_below(self, a: int) -> Number:
        if not self._state.can_run[a]:
            return INF
        below = self.below
        return arc_value(self.arc_own[a], (below[i] for i in self.inputs[a]))

    def _node_regret(self, n: int) -> Number:
        if n == self._root:
            return 0
        if self.below[n] == INF:
            return INF
        arc_regret = self.arc_regret
        best = INF
        for a in self._dp_users[n]:
            r = arc_regret[a]
            if r < best:
                best = r
        return best

    def _arc_regret(self, a: int) -> Number:
        """regret[parent] plus how much worse a is than the parent's best arc."""
        p = self._parent[a]
        if self._state.status[p] != OPEN:
            return INF
        ab = self.arc_below[a]
        up = self.regret[p]
        bp = self.below[p]
        if ab == INF or up == INF or bp == INF:
            return INF
        return up + self.node_own[p] + ab - bp

    # ------------------------------------------------------------------------------------
    def recompute_all(self) -> None:
        """Every value from scratch (at the start and after a reset)."""
        n_nodes = self._n
        order = sorted(range(len(self._rank)), key=self._rank.__getitem__)
        for item in order:
            if item < n_nodes:
                self.below[item] = self._node_below(item)
            else:
                self.arc_below[item - n_nodes] = self._arc_below(item - n_nodes)
        for item in reversed(order):
            if item < n_nodes:
                self.regret[item] = self._node_regret(item)
            else:
                self.arc_regret[item - n_nodes] = self._arc_regret(item - n_nodes)

    def update(self, dirty_nodes: Iterable[int], dirty_arcs: Iterable[int]) -> None:
        """Recompute only what changes of these nodes' and arcs' state can reach."""
        dirty_nodes, dirty_arcs = list(dirty_nodes), list(dirty_arcs)
        changed_nodes, changed_arcs = self._update_below(dirty_nodes, dirty_arcs)
        self._update_regrets(itertools.chain(changed_nodes, dirty_nodes),
                             itertools.chain(changed_arcs, dirty_arcs))

    def _queue(self, descending: bool) -> tuple[list[int], Callable[[int], None]]:
        """A heap of items by rank (each at most once) and the function that adds one."""
        rank = self._rank
        heap: list[int] = []
        queued: set[int] = set()
        sign = -1 if descending else 1
        heappush = heapq.heappush

        def push(item: int) -> None:
            r = rank[item]
            if r not in queued:
                queued.add(r)
                heappush(heap, sign * r)
        return heap, push

    def _update_below(self, dirty_nodes: list[int], dirty_arcs: list[int]
                      ) -> tuple[list[int], list[int]]:
        """Upwards, inputs first; returns the nodes and arcs whose value changed."""
        n_nodes, at_rank, heappop = self._n, self._at_rank, heapq.heappop
        below, arc_below, dp_users, parent = (self.below, self.arc_below, self._dp_users,
                                              self._parent)
        heap, push = self._queue(descending=False)
        for n in dirty_nodes:
            push(n)
            for a in self._users[n]:
                push(n_nodes + a)
        for a in dirty_arcs:
            push(n_nodes + a)
        changed_nodes: list[int] = []
        changed_arcs: list[int] = []
        while heap:
            item = at_rank[heappop(heap)]
            if item < n_nodes:
                value = self._node_below(item)
                if value != below[item]:
                    below[item] = value
                    changed_nodes.append(item)
                    for a in dp_users[item]:
                        push(n_nodes + a)
            else:
                a = item - n_nodes
                value = self._arc_below(a)
                if value != arc_below[a]:
                    arc_below[a] = value
                    changed_arcs.append(a)
                    push(parent[a])
        return changed_nodes, changed_arcs

    def _update_regrets(self, nodes: Iterable[int], arcs: Iterable[int]) -> None:
        """Downwards, parents first. A changed below[p] changes the regret of every arc
        producing p; a changed arc_below changes that arc's regret."""
        n_nodes, at_rank, heappop = self._n, self._at_rank, heapq.heappop
        regret, arc_regret, producers, inputs = (self.regret, self.arc_regret,
                                                 self._producers, self.inputs)
        heap, push = self._queue(descending=True)
        for n in nodes:
            push(n)
            for a in producers[n]:
                push(n_nodes + a)
        for a in arcs:
            push(n_nodes + a)
        while heap:
            item = at_rank[-heappop(heap)]
            if item < n_nodes:
                value = self._node_regret(item)
                if value != regret[item]:
                    regret[item] = value
                    for a in producers[item]:
                        push(n_nodes + a)
            else:
                a = item - n_nodes
                value = self._arc_regret(a)
                if value != arc_regret[a]:
                    arc_regret[a] = value
                    for i in inputs[a]:
                        push(i)

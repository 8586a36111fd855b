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
root almost nothing does. ``below`` has the mirror problem on chain-shaped graphs (solving a
step changes it for every node above), so it is kept relative too: along chains of nodes,
each item's ``below`` is a map of a lower node's (see `chains`), and only chain nodes' values
are composed, in a segment tree, when asked for. After a change only the items whose values
change are recomputed: upwards (by topological rank) for ``below``, then downwards for the
regrets.

The same two formulas (`node_value`, `arc_value`) give the static best cost of a single
graph file, which the loader compares with the cost a refining arc states.
"""
from __future__ import annotations

import bisect
from fractions import Fraction
from itertools import compress, count, repeat
from operator import attrgetter, ge, not_
from typing import Callable, Iterable, Optional, TYPE_CHECKING

from .chains import Chain, decompose
from .cost_update import update_below, update_regrets
from .graph_file import Cost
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
    return sum(inputs, base)        # (added left to right, as a loop would)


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
        node_own = list(map(attrgetter('cost'), g.nodes))
        if lower_leaves == LowerLeaves.AUTO:
            for n in state.lower_leaves_set:
                node_own[n] = 0
        self.node_own: tuple[Cost, ...] = tuple(node_own)
        arc_own = list(map(attrgetter('cost'), g.arcs))
        for inst in g.instances[1:]:        # a refined arc's cost is its lower graph's
            arc_own[inst.upper_arc] = 0
        self.arc_own: tuple[Cost, ...] = tuple(arc_own)
        # The records' fields by id, as the protocol keeps them.
        self.inputs = state.inputs
        self._dp_users = state.dp_users
        self._parent = state.arc_parents
        self._producers = state.node_producers
        # The protocol refills these in place (never replaces them).
        self._status = state.status
        self._can_run = state.can_run
        self._users = state.node_users
        ints = list(range(n_nodes + len(g.arcs)))
        order = self._topological_order(g, ints)
        # The propagation heaps hold bare ranks (int comparisons are cheaper than tuples).
        # Ranks and item numbers come from one list of ints (on a large graph most are
        # above the small ints Python shares: 28 bytes each, per list, otherwise).
        self._at_rank = order
        self._rank = rank = ints[:]
        for r, item in zip(ints, order):
            rank[item] = r
        self.chains = decompose(n_nodes, g.root, self._producers, self._dp_users,
                                self.inputs, self._parent, state.node_instances, order)
        total = len(order)
        self.alpha: list[Number] = [INF] * total
        self.beta: list[Number] = [INF] * total
        #: Per chain node: below is INF (kept so that regrets need no chain query).
        self.x_inf: list[bool] = [False] * n_nodes
        #: Per spine: how many items of the block it frames have alpha and beta finite.
        self.mixed_count: list[int] = [0] * n_nodes
        self.regret: list[Number] = [INF] * n_nodes
        #: Per node: it was open at the last update (the regrets of the arcs producing a
        #: node depend on its state only through this).
        self._was_open: list[bool] = [True] * n_nodes
        self.arc_regret: list[Number] = [INF] * len(g.arcs)
        #: Items whose below was recomputed by the last `update` (a measure of its work).
        self.last_update_size = 0
        #: Changes with every update (readers key caches of chain values on it).
        self.version = 0
        # Scratch containers of `update`, reused (a report allocates next to nothing that
        # the garbage collector would have to scan): the two heaps, what the upward pass
        # changed (see `cost_update.update_below`), and chain values asked for by the
        # downward one.
        self._below_heap: list[int] = []
        self._regret_heap: list[int] = []
        self._changes: tuple[list[int], list[tuple[Chain, int]], list[int]] = ([], [], [])
        self._xs: dict[int, Number] = {}
        #: Nodes and arcs whose regret changed since a reader last took them.
        self.touched_nodes: set[int] = set()
        self.touched_arcs: set[int] = set()
        c = self.chains
        # What the two passes read, in one attribute (these containers are only ever
        # changed in place).
        self._below_statics = (
            n_nodes, self._at_rank, self.alpha, self.beta, self._parent, c.frame,
            self._status, self._can_run, self.node_own, self.arc_own, self._producers,
            c.ext_plain, c.ext_chain, c.fin, self._rank)
        # below[root], read before every report: the root is the top of its chain if it
        # is on one (nothing uses it), so its value is the chain tree's root.
        root_chain = c.chain_of[g.root]
        assert root_chain is None or c.pos_of[g.root] == len(root_chain.nodes) - 1
        self._remaining_in, self._remaining_at = (
            (self.beta, g.root) if root_chain is None else (root_chain.tb, 1))
        self._regret_statics = (
            n_nodes, self._at_rank, self._rank, self.regret, self.arc_regret,
            self._producers, self.inputs, self.touched_nodes, self.touched_arcs,
            self._status, self._parent, self.node_own, self._dp_users, self.alpha, self.beta,
            c.frame, self.x_inf, self._root)

    def _topological_order(self, g: 'TaskGraph', ints: list[int]) -> list[int]:
        """Items (nodes 0..N-1, arcs N..) with inputs before arcs and arcs before their
        parents; leaves first, then breadth-first, so that nodes a change cannot reach
        tend to come before it."""
        n_nodes = self._n
        total = n_nodes + len(g.arcs)
        dp_users, parent = self._dp_users, self._parent
        indegree = [len(p) for p in self._producers] + [len(i) for i in self.inputs]
        order = list(compress(ints, map(not_, indegree)))
        for item in order:           # (a list iterator also sees what is appended)
            if item < n_nodes:
                for a in dp_users[item]:
                    a += n_nodes
                    indegree[a] -= 1
                    if not indegree[a]:
                        order.append(ints[a])
            else:
                p = parent[item - n_nodes]
                indegree[p] -= 1
                if not indegree[p]:
                    order.append(p)
        if len(order) != total:  # pragma: no cover - the loader rejects cycles
            raise ValueError('the graph has a cycle')
        return order

    # ------------------------------------------------------------------------------------
    # queries
    @property
    def remaining(self) -> Number:
        """Least cost of a complete remaining solution (INF: none is left)."""
        return self._remaining_in[self._remaining_at]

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
        """The producing arc of n that the least-cost solution uses (file order on ties).
        `xs` caches below of chain nodes across calls (the plan asks for every node)."""
        base, alpha, beta, frame, x_inf = self._n, self.alpha, self.beta, self.chains.frame, \
            self.x_inf
        if xs is None:
            xs = {}
        best, best_value = -1, INF
        for a in self._producers[n]:
            i = base + a
            f, v = frame[i], beta[i]
            if f >= 0 and alpha[i] != INF and not x_inf[f]:     # _value, inline
                x = xs.get(f)
                if x is None:
                    x = xs[f] = self._chain_value(f)
                if x + alpha[i] < v:
                    v = x + alpha[i]
            if best < 0 or v < best_value:
                best, best_value = a, v
        return best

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
    # `cost_update.update_below` and `update_regrets` inline these formulas (the hot path);
    # the test comparing an updated model with a fresh `recompute_all` keeps the copies equal.
    def _node_rel(self, n: int) -> tuple[Number, Number]:
        status = self._status[n]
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
        if not self._can_run[a]:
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
        if self._status[p] != OPEN:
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
        self.version += 1
        n_nodes = self._n
        chains = self.chains
        frame = chains.frame
        alpha, beta = self.alpha, self.beta
        absolute: list[Number] = [INF] * len(alpha)
        # Chain values come from `absolute` while the trees are not built yet.
        chain_value = absolute.__getitem__
        node_rel, arc_rel = self._node_rel, self._arc_rel
        for item in self._at_rank:
            if item < n_nodes:
                a, b = node_rel(item)
            else:
                a, b = arc_rel(item - n_nodes, chain_value)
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
        self.mixed_count[:] = [0] * n_nodes
        # (C-level passes where most items have nothing to do: only framed items can be
        # mixed, only chain nodes have x_inf.)
        for item in compress(count(), map(ge, frame, repeat(0))):
            if alpha[item] != INF and beta[item] != INF:
                self._mixed(frame[item], 1)
        x_inf = self.x_inf
        x_inf[:] = [False] * n_nodes
        for chain in chains.chains:
            for n in chain.nodes:
                x_inf[n] = absolute[n] == INF
        xs = dict(zip(range(n_nodes), absolute))
        self._was_open[:] = map(OPEN.__eq__, self._status)
        regret, arc_regret = self.regret, self.arc_regret
        node_regret, arc_regret_of = self._node_regret, self._arc_regret
        for item in reversed(self._at_rank):
            if item < n_nodes:
                regret[item] = node_regret(item)
            else:
                arc_regret[item - n_nodes] = arc_regret_of(item - n_nodes, xs)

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

    def update(self, dirty_nodes: set[int], dirty_arcs: set[int]) -> None:
        """Recompute only what changes of these nodes' and arcs' state can reach (the
        protocol's sets of changed items, `ProtocolState.take_changes`).

        A node's state (solved, feasible) enters the programme through its own below and,
        whether it is open, through the regrets of the arcs producing it; an arc's state
        through its own below. So the upward pass starts at the changed items, the
        downward pass at the items whose below changed and at the producers of nodes that
        were opened or closed.
        """
        self.version += 1
        if not dirty_arcs:
            # The most common report (two in three on the Kitchen): a node that was not open
            # and whose map is a solved node's already ((INF, 0): own cost 0) is solved.
            # Both passes would find nothing to do: no map changes, and no node opens or
            # closes.
            status, alpha, beta, was_open = self._status, self.alpha, self.beta, \
                self._was_open
            for n in dirty_nodes:
                if status[n] != SOLVED or alpha[n] != INF or beta[n] != 0 or was_open[n]:
                    break
            else:
                for scratch in self._changes:
                    scratch.clear()
                self.last_update_size = len(dirty_nodes)
                return
        changed, moved, inf_moved = update_below(self, dirty_nodes, dirty_arcs)
        update_regrets(self, changed, dirty_nodes, moved, inf_moved)

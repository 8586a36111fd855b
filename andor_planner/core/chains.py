"""Chains of the cost programme: nodes whose cost is another node's cost plus a local part.

In chain-shaped graphs (the table family: leg i is connected to what legs 1..i-1 built)
solving one step changes the least cost ``below`` of every node above it, by the same
amount. Kept as absolute numbers, every report would rewrite the whole chain. So for a node
p whose producing arcs build on one input node c (its *spine*) the cost model keeps the
costs of p's *block* (its producing arcs, and the nodes only those arcs use, its
*privates*) relative to c: each one is the map ``x -> min(x + alpha, beta)`` of x =
below[c]. ``alpha`` is the cost through c, ``beta`` the cost of the ways that do not go
through c (INF where there is none); an item that does not depend on c at all has alpha =
INF and beta its plain value. These maps are closed under what the programme does (adding
a number, taking a minimum), as long as no arc has two inputs that depend on c, which the
decomposition checks.

Spines link nodes into chains c_0 -> c_1 -> ... -> c_m (c_i is the spine of c_i+1; c_0 has
none, its map is a constant). below[c_j] is the composition of the maps of c_0..c_j, kept
in a segment tree per chain (`Chain`): changing one node's map costs O(log m), and the
nodes above it are not touched at all. A node's own block is relative to its spine, so
what changes below the spine does not change the block either.

The decomposition is static (it depends on the graph, not the run); what changes during a
run is only each item's (alpha, beta).
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import compress, count, repeat
from operator import ge
from typing import Optional, Sequence

from .items import INF, Number

#: The largest block examined (the decomposition stays linear in the graph's size).
MAX_BLOCK = 64
#: Shorter chains are not kept: propagating a change through a few nodes costs less than
#: the tree bookkeeping (the Kitchen's chains are mostly 3-4 nodes long). The tests lower
#: it to 2, to check the chains on graphs small enough to enumerate.
MIN_CHAIN = 8


class Chain:
    """The nodes c_0 .. c_m of one chain and a segment tree over their maps.

    A leaf holds the (alpha, beta) of c_i as a map of below[c_i-1]; an inner node the
    composition of its range, lower positions first: (a1, b1) then (a2, b2) is
    (a1 + a2, min(b1 + a2, b2)). The identity (0, INF) pads the tree. c_0 depends on no
    spine (its alpha is INF), so a prefix composition is a constant: below[c_j].
    """

    __slots__ = ('nodes', 'size', 'ta', 'tb', 'ext', 'mixed')

    def __init__(self, nodes: list[int]):
        self.nodes = nodes
        size = 1
        while size < len(nodes):
            size *= 2
        self.size = size
        self.ta: list[Number] = [0] * (2 * size)
        self.tb: list[Number] = [INF] * (2 * size)
        #: Positions of nodes that arcs outside the next block use (their users must be
        #: recomputed when the node's value changes), sorted; static.
        self.ext: list[int] = []
        #: Positions whose next block holds an item with both alpha and beta finite (the
        #: block's regrets then depend on the value at that position), sorted.
        self.mixed: list[int] = []

    def build(self, alpha: Sequence[Number], beta: Sequence[Number]) -> None:
        """Fill the tree from every node's map."""
        size, ta, tb = self.size, self.ta, self.tb
        for i, n in enumerate(self.nodes):
            ta[size + i] = alpha[n]
            tb[size + i] = beta[n]
        for i in range(len(self.nodes), size):
            ta[size + i] = 0
            tb[size + i] = INF
        for i in range(size - 1, 0, -1):
            left, right = 2 * i, 2 * i + 1
            ar = ta[right]
            ta[i] = ta[left] + ar
            b = tb[left] + ar
            tb[i] = b if b < tb[right] else tb[right]

    def set(self, pos: int, alpha: Number, beta: Number) -> None:
        """Change the map at one position (O(log m); stops where nothing changes)."""
        ta, tb = self.ta, self.tb
        i = pos + self.size
        ta[i] = alpha
        tb[i] = beta
        i >>= 1
        while i:
            left = 2 * i
            ar = ta[left + 1]
            a = ta[left] + ar
            b = tb[left] + ar
            br = tb[left + 1]
            if br < b:
                b = br
            if a == ta[i] and b == tb[i]:
                break
            ta[i] = a
            tb[i] = b
            i >>= 1

    def value(self, pos: int) -> Number:
        """below of the node at `pos`: the composition of the maps at 0..pos."""
        if pos + 1 >= self.size:
            return self.tb[1]
        ta, tb = self.ta, self.tb
        # A prefix: only right-hand parts are collected (the range starts at the left
        # edge), each applied before what was collected so far.
        lo, hi = self.size, self.size + pos + 1
        ra, rb = 0, INF
        while lo < hi:
            if hi & 1:
                hi -= 1
                b = tb[hi] + ra
                if b < rb:
                    rb = b
                ra = ta[hi] + ra
            lo >>= 1
            hi >>= 1
        return rb

    def top(self) -> Number:
        """below of the last node of the chain."""
        return self.tb[1]

    def values(self) -> list[Number]:
        """below of every node of the chain, bottom first (O(m))."""
        size, ta, tb = self.size, self.ta, self.tb
        out = []
        x = INF
        for i in range(len(self.nodes)):
            b = x + ta[size + i]
            x = b if b < tb[size + i] else tb[size + i]
            out.append(x)
        return out


@dataclass(slots=True)
class ChainStructure:
    """The static decomposition: spines, frames and chains of one graph.

    Items are numbered as in the cost model: nodes 0..N-1, then arc a as N + a.
    """

    #: Per item: the node its (alpha, beta) are relative to (its block's spine), or -1
    #: where they are absolute (alpha INF, beta the value).
    frame: list[int]
    #: Per arc: the input that carries the frame's variable (the spine itself or a private
    #: node relative to it), or -1.
    fin: list[int]
    #: Per arc: the other inputs, whose values are added as plain numbers; split into those
    #: whose value is their beta (frame -1) and chain nodes (value from their chain).
    ext_plain: list[tuple[int, ...]]
    ext_chain: list[tuple[int, ...]]
    chains: list[Chain]
    #: Per node: its chain and position (None, -1 when it is on none).
    chain_of: list[Optional[Chain]]
    pos_of: list[int]
    #: Per chain node: the arcs using it that are not in the block it frames.
    ext_users: dict[int, tuple[int, ...]]
    #: Per spine: the arcs of the block it frames (whatever their own frame).
    block_arcs: dict[int, tuple[int, ...]]


def decompose(n_nodes: int, root: int, producers: Sequence[tuple[int, ...]],
              dp_users: Sequence[tuple[int, ...]], inputs: Sequence[tuple[int, ...]],
              parent: Sequence[int], node_instance: Sequence[int],
              order: Sequence[int]) -> ChainStructure:
    """Find spines and chains. `order` lists the items (nodes, then arcs as N + a) inputs
    first; `dp_users` are the arcs whose cost depends on a node.

    Linear in the graph's size: each node with producers proposes the input of its block
    with the most below it (its height) as its spine; only links of chains at least
    MIN_CHAIN long are then checked (`_slopes`) and kept.
    """
    n_arcs = len(inputs)
    height = _heights(n_nodes, producers, inputs, order)
    private_of, privates = _privates(n_nodes, root, producers, dp_users, parent,
                                     node_instance, order)
    spine_of, up, blocks = _proposals(n_nodes, producers, inputs, order, height,
                                      private_of, privates)
    out = ChainStructure(frame=[-1] * (n_nodes + n_arcs), fin=[-1] * n_arcs, ext_plain=[],
                         ext_chain=[], chains=[], chain_of=[None] * n_nodes,
                         pos_of=[-1] * n_nodes, ext_users={}, block_arcs={})
    for bottom in range(n_nodes):
        if up[bottom] < 0 or spine_of[bottom] >= 0:
            continue
        nodes = [bottom]
        while up[nodes[-1]] >= 0:
            nodes.append(up[nodes[-1]])
        if len(nodes) >= MIN_CHAIN:
            _keep_checked_pieces(out, nodes, n_nodes, privates, producers, inputs, blocks)
    _split_inputs(out, n_nodes, inputs, dp_users)
    _note_outside_users(out, n_nodes, dp_users)
    return out


def _heights(n_nodes: int, producers: Sequence[tuple[int, ...]],
             inputs: Sequence[tuple[int, ...]], order: Sequence[int]) -> list[int]:
    """Per item: the length of the longest path below it (leaves 0)."""
    height = [0] * (n_nodes + len(inputs))
    for item in order:
        best = -1
        if item < n_nodes:
            for a in producers[item]:
                if height[n_nodes + a] > best:
                    best = height[n_nodes + a]
        else:
            for i in inputs[item - n_nodes]:
                if height[i] > best:
                    best = height[i]
        height[item] = best + 1
    return height


def _privates(n_nodes: int, root: int, producers: Sequence[tuple[int, ...]],
              dp_users: Sequence[tuple[int, ...]], parent: Sequence[int],
              node_instance: Sequence[int], order: Sequence[int]
              ) -> tuple[list[int], dict[int, list[int]]]:
    """Privates: a node all of whose users produce the same node p, in p's graph instance,
    belongs to p's block (one level only: deeper nesting would fold a whole chain into
    one block). Returns the owner of every node (-1: none) and the privates of owners."""
    private_of = [-1] * n_nodes
    privates: dict[int, list[int]] = {}
    # Parents come first in reverse order, so p's own status is known.
    for item in reversed(order):
        if item >= n_nodes:
            continue
        users = dp_users[item]
        if item == root or not producers[item] or not users:
            continue
        p = parent[users[0]]
        if private_of[p] >= 0 or node_instance[p] != node_instance[item]:
            continue
        for a in users:       # (a loop, not all(): this runs once per node on loading)
            if parent[a] != p:
                break
        else:
            private_of[item] = p
            privates.setdefault(p, []).append(item)
    return private_of, privates


def _proposals(n_nodes: int, producers: Sequence[tuple[int, ...]],
               inputs: Sequence[tuple[int, ...]], order: Sequence[int], height: list[int],
               private_of: list[int], privates: dict[int, list[int]]
               ) -> tuple[list[int], list[int], dict[int, list[int]]]:
    """Each owner proposes the highest input of its block (not one of its privates, not
    proposed by another) as its spine. Returns the spine of every node, the node every
    spine is proposed by (-1: none), and the arcs of every proposing owner's block."""
    spine_of = [-1] * n_nodes
    up = [-1] * n_nodes
    blocks: dict[int, list[int]] = {}
    for item in order:
        if item >= n_nodes or private_of[item] >= 0 or not producers[item]:
            continue
        arcs = list(producers[item])
        for m in privates.get(item, ()):
            arcs.extend(producers[m])
        if len(arcs) > MAX_BLOCK:
            continue
        best, best_height = -1, 0
        for a in arcs:
            for i in inputs[a]:
                if height[i] > best_height and up[i] < 0 and private_of[i] != item:
                    best, best_height = i, height[i]
        if best >= 0:
            spine_of[item], up[best] = best, item
            blocks[item] = arcs
    return spine_of, up, blocks


def _keep_checked_pieces(out: ChainStructure, nodes: list[int], n_nodes: int,
                         privates: dict[int, list[int]],
                         producers: Sequence[tuple[int, ...]],
                         inputs: Sequence[tuple[int, ...]],
                         blocks: dict[int, list[int]]) -> None:
    """Check each link of a proposed chain; one that does not hold ends a piece of it.
    Pieces at least MIN_CHAIN long are kept."""
    links: dict[int, tuple[dict[int, int], dict[int, int]]] = {}
    piece = [nodes[0]]
    for c, p in zip(nodes, nodes[1:]):
        slopes = _slopes(c, p, privates.get(p, ()), producers, inputs)
        if slopes is None:
            if len(piece) >= MIN_CHAIN:
                _keep(out, piece, links, n_nodes, blocks)
            piece = [p]
            continue
        links[p] = slopes
        piece.append(p)
    if len(piece) >= MIN_CHAIN:
        _keep(out, piece, links, n_nodes, blocks)


def _keep(out: ChainStructure, nodes: list[int],
          links: dict[int, tuple[dict[int, int], dict[int, int]]], n_nodes: int,
          blocks: dict[int, list[int]]) -> None:
    """Keep a chain: its tree, and the frames of the blocks along it."""
    chain = Chain(nodes)
    out.chains.append(chain)
    frame = out.frame
    for pos, n in enumerate(nodes):
        out.chain_of[n], out.pos_of[n] = chain, pos
    for c, p in zip(nodes, nodes[1:]):
        node_slope, arc_fin = links[p]
        frame[p] = c
        for m, slope in node_slope.items():
            if slope:
                frame[m] = c
        for a, i in arc_fin.items():
            frame[n_nodes + a] = c
            out.fin[a] = i
        out.block_arcs[c] = tuple(blocks[p])


def _split_inputs(out: ChainStructure, n_nodes: int, inputs: Sequence[tuple[int, ...]],
                  dp_users: Sequence[tuple[int, ...]]) -> None:
    """Per arc, the inputs other than the framed one: plain values or chain nodes."""
    relative_input = [False] * n_nodes
    # The common case: an arc outside every block (fin -1) using no chain node above a
    # chain's bottom has every input plain. Only the others are looked at.
    special = set(compress(count(), map(ge, out.fin, repeat(0))))
    for chain in out.chains:
        for n in chain.nodes[1:]:
            relative_input[n] = True
            special.update(dp_users[n])
    frame, fin = out.frame, out.fin
    none: tuple[int, ...] = ()
    out.ext_plain[:] = inputs
    out.ext_chain[:] = repeat(none, len(inputs))
    for a in special:
        ins = inputs[a]
        f = fin[a]
        for i in ins:
            if i == f or relative_input[i]:
                break
        else:                                  # every input plain after all
            continue
        plain, chained, framed = [], [], 0
        for i in ins:
            if i == f:
                framed += 1
            elif relative_input[i]:
                chained.append(i)
            elif frame[i] >= 0:   # pragma: no cover - a private's value used outside
                raise AssertionError('inconsistent chain decomposition')
            else:
                plain.append(i)
        if f >= 0 and framed != 1:    # pragma: no cover - checked by _slopes
            raise AssertionError('an arc uses its framed input twice')
        out.ext_plain[a] = tuple(plain)
        out.ext_chain[a] = tuple(chained)


def _note_outside_users(out: ChainStructure, n_nodes: int,
                        dp_users: Sequence[tuple[int, ...]]) -> None:
    """Per chain node, the arcs using it outside the block it frames (they must be
    recomputed when its value moves)."""
    for chain in out.chains:
        for pos, n in enumerate(chain.nodes):
            outside = tuple(a for a in dp_users[n] if out.frame[n_nodes + a] != n)
            if outside:
                out.ext_users[n] = outside
                chain.ext.append(pos)


def _slopes(c: int, p: int, mine: Sequence[int], producers: Sequence[tuple[int, ...]],
            inputs: Sequence[tuple[int, ...]]
            ) -> Optional[tuple[dict[int, int], dict[int, int]]]:
    """Which items of p's block depend on c: (private -> 0 or 1, arc -> the input through
    which it depends on c, for the arcs that do), or None where an arc would depend on it
    twice (the maps would not stay of the form min(x + alpha, beta))."""
    node_slope = {m: 0 for m in mine}
    arc_fin: dict[int, int] = {}
    for m in mine:        # a private's producers use no other private (one level)
        for a in producers[m]:
            through = -1
            for i in inputs[a]:
                if i == c:
                    if through >= 0:
                        return None
                    through = i
            if through >= 0:
                arc_fin[a] = through
                node_slope[m] = 1
    for a in producers[p]:
        through = -1
        for i in inputs[a]:
            if i == c or node_slope.get(i):
                if through >= 0:
                    return None
                through = i
        if through >= 0:
            arc_fin[a] = through
    return node_slope, arc_fin

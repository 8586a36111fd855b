"""The loaded hierarchy's records: every graph instance, node and hyper-arc, with integer ids,
and the name indexes that answer like dicts without a key per item.

`graph.load_graph` makes them (it reads and checks the files); every other part of the core
reads them. A lower graph named by several arcs is one file's description, instantiated once
per arc: its name table serves all its instances.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Iterator, Optional

from .graph_description import Cost
from .items import slot_setters
from .problems import Problem


@dataclass(frozen=True, slots=True)
class Node:
    """A state of the cooperation, inside one graph instance."""

    id: int
    instance: int
    name: str
    cost: Cost
    producers: tuple[int, ...]   # hyper-arcs whose parent this is
    users: tuple[int, ...]       # hyper-arcs that have it as a child


@dataclass(frozen=True, slots=True)
class HyperArc:
    """An action that turns all its children into its parent (optionally refined)."""

    id: int
    instance: int
    name: str
    parent: int
    children: tuple[int, ...]
    cost: Cost                   # the file's number (not used when refined)
    lower: Optional[int]         # the lower-level instance that refines it


@dataclass(frozen=True, slots=True)
class GraphInstance:
    """One use of a graph file: the top graph, or a lower graph for one upper arc."""

    id: int
    scope: str
    name: str
    file: str
    root: int
    upper_arc: Optional[int]
    depth: int
    nodes: range
    arcs: range
    leaves: tuple[int, ...]


@dataclass(slots=True)
class TaskGraph:
    """The whole loaded hierarchy. Immutable after loading (by convention)."""

    path: str
    instances: tuple[GraphInstance, ...]
    nodes: tuple[Node, ...]
    arcs: tuple[HyperArc, ...]
    warnings: tuple[Problem, ...]
    content_hash: str
    files: tuple[str, ...]
    # (scope, name) -> id, name -> ids in every instance (in id order), scope -> instance
    node_index: Mapping[tuple[str, str], int] = field(default_factory=dict)
    arc_index: Mapping[tuple[str, str], int] = field(default_factory=dict)
    nodes_by_name: Mapping[str, list[int]] = field(default_factory=dict)
    arcs_by_name: Mapping[str, list[int]] = field(default_factory=dict)
    instance_by_scope: dict[str, int] = field(default_factory=dict)

    @property
    def top(self) -> GraphInstance:
        return self.instances[0]

    @property
    def root(self) -> int:
        return self.instances[0].root

    def scope_of_node(self, node: int) -> str:
        return self.instances[self.nodes[node].instance].scope

    def scope_of_arc(self, arc: int) -> str:
        return self.instances[self.arcs[arc].instance].scope

    @property
    def depth(self) -> int:
        return 1 + max(i.depth for i in self.instances)


class ScopedIds(Mapping):
    """(scope, name) -> the id of a node (or of an arc), as a dict would answer, from one
    name table per file: a lower graph's table serves all its instances, and no key is
    made per item (a dict of 100 000 (scope, name) keys is 10 MB)."""

    def __init__(self, instance_by_scope: dict[str, int], tables: list[dict[str, int]],
                 firsts: list[int], ids: list[int]):
        self._instance_by_scope = instance_by_scope
        self._tables = tables           # per instance: name -> place in its file
        self._firsts = firsts           # per instance: the id of its first node (arc)
        self._ids = ids

    def get(self, key: tuple[str, str], default=None):
        """The id, or `default` (the planner looks up every report's item here)."""
        if isinstance(key, tuple) and len(key) == 2:
            inst = self._instance_by_scope.get(key[0])
            if inst is not None:
                place = self._tables[inst].get(key[1])
                if place is not None:
                    return self._ids[self._firsts[inst] + place]
        return default

    def __getitem__(self, key: tuple[str, str]) -> int:
        found = self.get(key)
        if found is None:
            raise KeyError(key)
        return found

    def __contains__(self, key: object) -> bool:
        return self.get(key) is not None

    def __iter__(self) -> Iterator[tuple[str, str]]:
        for scope, inst in self._instance_by_scope.items():
            for name in self._tables[inst]:
                yield scope, name

    def __len__(self) -> int:
        return sum(map(len, self._tables))


class IdsByName(Mapping):
    """name -> the ids of the nodes (or arcs) of that name in every instance, in id order,
    as a dict of lists would answer. A name's list is made when it is first asked for
    (most never are) from the file tables."""

    def __init__(self, tables: list[dict[str, int]], firsts: list[int], ids: list[int]):
        # file table -> the first ids of its instances; files in the order of their first
        # instance, as names first appear in id order
        self._files: dict[int, tuple[dict[str, int], list[int]]] = {}
        for table, first in zip(tables, firsts):
            self._files.setdefault(id(table), (table, []))[1].append(first)
        self._ids = ids
        self._made: dict[str, list[int]] = {}
        self._count: Optional[int] = None

    def __getitem__(self, name: str) -> list[int]:
        made = self._made.get(name)
        if made is not None:
            return made
        found: list[int] = []
        sources = 0
        for table, firsts in self._files.values():
            place = table.get(name)
            if place is not None:
                ids = self._ids
                found += [ids[first + place] for first in firsts]
                sources += 1
        if not found:
            raise KeyError(name)
        if sources > 1:
            found.sort()
        return self._made.setdefault(name, found)

    def __iter__(self) -> Iterator[str]:
        seen: set[str] = set()
        for table, _ in self._files.values():
            for name in table:
                if name not in seen:
                    seen.add(name)
                    yield name

    def __len__(self) -> int:
        if self._count is None:
            self._count = len(set().union(*(table for table, _ in self._files.values())))
        return self._count


# Loading makes a record per node and arc (120 000 for a 10 000-leg hierarchical table),
# through their slots' setters (items.slot_setters says why).
_set_node = slot_setters(Node)
_set_arc = slot_setters(HyperArc)


def new_node(id: int, instance: int, name: str, cost: Cost, producers: tuple[int, ...],
             users: tuple[int, ...], _set=_set_node, _new=object.__new__) -> Node:
    """Node(id, instance, name, cost, producers, users), made faster (see above)."""
    node = _new(Node)
    set_id, set_instance, set_name, set_cost, set_producers, set_users = _set
    set_id(node, id)
    set_instance(node, instance)
    set_name(node, name)
    set_cost(node, cost)
    set_producers(node, producers)
    set_users(node, users)
    return node


def new_arc(id: int, instance: int, name: str, parent: int, children: tuple[int, ...],
            cost: Cost, lower: Optional[int], _set=_set_arc, _new=object.__new__
            ) -> HyperArc:
    """HyperArc(id, instance, name, parent, children, cost, lower), made faster."""
    arc = _new(HyperArc)
    set_id, set_instance, set_name, set_parent, set_children, set_cost, set_lower = _set
    set_id(arc, id)
    set_instance(arc, instance)
    set_name(arc, name)
    set_parent(arc, parent)
    set_children(arc, children)
    set_cost(arc, cost)
    set_lower(arc, lower)
    return arc


_set_instance = slot_setters(GraphInstance)


def new_instance(*fields, _set=_set_instance, _new=object.__new__) -> GraphInstance:
    """GraphInstance(*fields), made through its slots (as the records above)."""
    inst = _new(GraphInstance)
    for set_field, value in zip(_set, fields):
        set_field(inst, value)
    return inst

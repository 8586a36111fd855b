"""The loaded hierarchy: every graph instance, node and hyper-arc, with integer ids.

`load_graph` reads the top-level file and every lower-level file it names, checks them all,
and either returns a `TaskGraph` or raises `GraphLoadError` with every problem at once. A
lower graph named by several arcs is read once and instantiated once per arc.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import gc
import hashlib
import os
from typing import Iterator, Optional

from .costs import format_cost, static_best_cost
from .graph_file import ArcDecl, Cost, GraphDescription, read_graph_file
from .problems import ERROR, GraphLoadError, Problem, quoted, WARNING
from .reports import MAX_SCOPE_LENGTH

#: Loading refuses hierarchies above these sizes (include chains can multiply instances).
MAX_INSTANCES = 100_000
MAX_ITEMS = 2_000_000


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
    node_index: dict[tuple[str, str], int] = field(default_factory=dict)
    arc_index: dict[tuple[str, str], int] = field(default_factory=dict)
    nodes_by_name: dict[str, list[int]] = field(default_factory=dict)
    arcs_by_name: dict[str, list[int]] = field(default_factory=dict)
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


def _candidates(name: str, including_dir: str, top_dir: str) -> list[str]:
    names = [name] if name.endswith('.txt') else [name + '.txt', name]
    dirs = [including_dir] if including_dir == top_dir else [including_dir, top_dir]
    return [os.path.normpath(os.path.join(d, n)) for d in dirs for n in names]


def _inside(path: str, folder: str) -> bool:
    """Whether a normalised absolute path lies in `folder` or below, by its name alone."""
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


class _Loader:
    def __init__(self, top_path: str, allow_outside: bool = False):
        # Files are keyed by absolute path (so no file is read twice under two names) and
        # shown relative when the user gave a relative top-level path.
        self.relative = not os.path.isabs(top_path)
        self.top_path = os.path.abspath(top_path)
        self.top_dir = os.path.dirname(self.top_path)
        self.allow_outside = allow_outside
        self._real_top_dir = os.path.realpath(self.top_dir)
        self.problems: list[Problem] = []
        self.descs: dict[str, Optional[GraphDescription]] = {}
        # (file, arc name) -> resolved lower file
        self.lower_of: dict[tuple[str, str], str] = {}
        self.raw: dict[str, bytes] = {}
        self._found: dict[tuple[str, str], str] = {}

    def display(self, path: str) -> str:
        """A path as messages show it: relative to the current folder when the user gave a
        relative top-level path, else absolute."""
        return os.path.relpath(path) if self.relative else path

    def within_bounds(self, path: str) -> bool:
        """Whether a lower graph may be read from `path`: inside the top graph's folder
        tree, by name and once symbolic links are resolved (unless outside is allowed).
        Judged before the file is opened, so a file outside is never read."""
        if self.allow_outside:
            return True
        return _inside(path, self.top_dir) and _inside(os.path.realpath(path),
                                                       self._real_top_dir)

    def read_all(self) -> None:
        todo = [self.top_path]
        while todo:
            path = todo.pop()
            if path in self.descs:
                continue
            shown = self.display(path)
            raw: dict[str, bytes] = {}
            desc, problems = read_graph_file(shown, raw)
            self.problems.extend(problems)
            self.descs[path] = desc
            if desc is None:
                continue
            self.raw[path] = raw[shown]
            including_dir = os.path.dirname(path)
            for arc in desc.arcs:
                if arc.lower is None:
                    continue
                found = self.resolve_lower(path, arc, including_dir)
                if found is not None:
                    self.lower_of[(path, arc.name)] = found
                    todo.append(found)

    def resolve_lower(self, path: str, arc: ArcDecl, including_dir: str) -> Optional[str]:
        """The file of an arc's lower graph, or None (with the problem recorded)."""
        key = (including_dir, arc.lower)
        if key in self._found:        # a table's legs all name one file: look once
            return self._found[key]
        tried = _candidates(arc.lower, including_dir, self.top_dir)
        allowed = [p for p in tried if self.within_bounds(p)]
        # Anything that is there and not a folder: a pipe or a device is then refused by
        # the reader, with the reason, rather than reported missing.
        found = next((p for p in allowed if os.path.exists(p) and not os.path.isdir(p)),
                     None)
        if found is not None:
            self._found[key] = found
            return found
        tok = arc.lower_token
        name = quoted(arc.lower)
        if not allowed:
            self.problems.append(Problem(
                ERROR, self.display(path), tok.line, tok.column,
                f'lower-level graph {name} of hyper-arc {quoted(arc.name)} is outside the '
                f'top graph\'s folder {self.display(self.top_dir)}; lower graphs are read '
                'only from that folder and its subfolders, so it was not read. Move it '
                'there, or allow lower graphs outside (andor --allow-lower-outside; the '
                'planner node\'s parameter allow_lower_outside:=true)'))
            return None
        outside = len(allowed) < len(tried)
        self.problems.append(Problem(
            ERROR, self.display(path), tok.line, tok.column,
            f'lower-level graph {name} of hyper-arc {quoted(arc.name)} not found; tried '
            + ', '.join(self.display(p) for p in allowed)
            + (' (not outside the top graph\'s folder)' if outside else '')
            + '. Put the file there or write "-" if the arc is not refined'))
        return None

    def check_includes(self) -> dict[str, int]:
        """Find self-inclusion and count instances per file (0 where unusable).

        Iterative (an explicit stack, not recursion): hierarchies may be deeper than
        Python's recursion limit.
        """
        count: dict[str, int] = {}
        self.items: dict[str, int] = {}
        reported: set[frozenset] = set()
        # One frame per file on the include chain: [file, its arcs, instances, items,
        # the lower file being visited, the arc that names it].
        frames: list[list] = []
        on_chain: dict[str, int] = {}   # file -> its frame's index

        def enter(path: str) -> None:
            if path in count:
                return
            desc = self.descs.get(path)
            if desc is None:
                count[path] = 0
                self.items[path] = 0
                return
            on_chain[path] = len(frames)
            frames.append([path, iter(desc.arcs), 1, len(desc.nodes) + len(desc.arcs),
                           None, None])

        enter(self.top_path)
        while frames:
            frame = frames[-1]
            path = frame[0]
            if frame[4] is not None:     # back from the lower file
                frame[2] += count[frame[4]]
                frame[3] += self.items.get(frame[4], 0)
                frame[4] = frame[5] = None
                if frame[2] > MAX_INSTANCES or frame[3] > MAX_ITEMS:
                    frame[1] = iter(())
            arc = next(frame[1], None)
            if arc is None:
                count[path], self.items[path] = frame[2], frame[3]
                del on_chain[path]
                frames.pop()
                continue
            lower = self.lower_of.get((path, arc.name))
            if lower is None:
                continue
            if lower in on_chain:
                links = [(f[0], f[5]) for f in frames[on_chain[lower]:-1]]
                chain = ' -> '.join(f'{self.display(f)} ({a})' for f, a in links)
                chain = (chain + ' -> ' if chain else '') + \
                    f'{self.display(path)} ({arc.name}) -> {self.display(lower)}'
                key = frozenset([f for f, _ in links] + [path, lower])
                if key not in reported:
                    reported.add(key)
                    tok = arc.lower_token
                    self.problems.append(Problem(
                        ERROR, self.display(path), tok.line, tok.column,
                        f'lower-level graph {arc.lower!r} includes itself: {chain}; '
                        'a graph cannot be refined by itself'))
                continue
            frame[4], frame[5] = lower, arc.name
            enter(lower)

        total = count.get(self.top_path, 0)
        if total > MAX_INSTANCES:
            self.problems.append(Problem(
                ERROR, self.display(self.top_path), 0, 0,
                f'the hierarchy would have more than {MAX_INSTANCES} graph instances (each '
                'arc that names a lower graph gets its own instance); refusing to load it'))
        return count

    def check_scopes(self) -> None:
        """A scope longer than a report can name is an error, at the arc whose instance
        first passes the limit. Lengths only, over the include DAG (acyclic by now): the
        scopes themselves grow with the depth, and building them for a chain thousands
        deep takes memory of the depth squared before anything could be refused."""
        # file -> (length of the longest scope suffix below it, the arc that gives it)
        tail: dict[str, tuple[int, Optional[ArcDecl]]] = {}
        stack = [self.top_path]
        while stack:
            path = stack[-1]
            if path in tail:
                stack.pop()
                continue
            refined = [(arc, self.lower_of[(path, arc.name)]) for arc in self.descs[path].arcs
                       if (path, arc.name) in self.lower_of]
            pending = [lower for _, lower in refined if lower not in tail]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            best: tuple[int, Optional[ArcDecl]] = (0, None)
            for arc, lower in refined:
                length = 2 + len(arc.name) + len(self.descs[lower].name) + tail[lower][0]
                if length > best[0]:
                    best = (length, arc)
            tail[path] = best
        path = self.top_path
        length = len(self.descs[path].name)
        deepest = length + tail[path][0]
        depth = 0
        while deepest > MAX_SCOPE_LENGTH:
            arc = tail[path][1]
            lower = self.lower_of[(path, arc.name)]
            length += 2 + len(arc.name) + len(self.descs[lower].name)
            depth += 1
            if length > MAX_SCOPE_LENGTH:
                tok = arc.lower_token
                self.problems.append(Problem(
                    ERROR, self.display(path), tok.line, tok.column,
                    f'the graph instance that hyper-arc {quoted(arc.name)} refines, {depth} '
                    f'level(s) below the top, has a scope of {length} characters (the graph '
                    'and arc names from the top down, joined by ":"); a report names a scope '
                    f'in at most {MAX_SCOPE_LENGTH}, so its items could never be reported. '
                    'Use shorter graph and arc names, or fewer levels'))
                return
            path = lower

    def check_refined_costs(self) -> None:
        best: dict[str, Optional[Cost]] = {}

        def best_cost(path: str) -> Optional[Cost]:
            # Post-order over the include DAG with an explicit stack (no recursion limit).
            expanded: set[str] = set()
            stack = [path]
            while stack:
                top = stack[-1]
                if top in best:
                    stack.pop()
                    continue
                desc = self.descs[top]
                lowers = [self.lower_of.get((top, arc.name)) for arc in desc.arcs]
                pending = [lower for lower in lowers if lower is not None and lower not in best]
                if pending and top not in expanded:
                    expanded.add(top)
                    stack.extend(pending)
                    continue
                if pending:              # an include cycle (already reported as an error)
                    best[top] = None
                    continue
                arc_cost = {arc.name: best[lower] if lower else arc.cost
                            for arc, lower in zip(desc.arcs, lowers)}
                best[top] = static_best_cost(desc, arc_cost)
            return best[path]

        for path, desc in self.descs.items():
            if desc is None:
                continue
            for arc in desc.arcs:
                lower = self.lower_of.get((path, arc.name))
                if lower is None:
                    continue
                lower_best = best_cost(lower)
                if lower_best is not None and lower_best != arc.cost:
                    tok = arc.cost_token
                    self.problems.append(Problem(
                        WARNING, self.display(path), tok.line, tok.column,
                        f'hyper-arc {arc.name!r} has cost {arc.cost_token.text} in the file, '
                        f'but its lower graph {self.display(lower)} costs '
                        f'{format_cost(lower_best)} at best; the lower graph\'s cost is used'))

    def build(self) -> TaskGraph:
        instances: list[GraphInstance] = []
        # Two passes: ids, parents, children, producers and users first, then each record
        # once (a frozen record costs a call per field to make, and producers, users and
        # the refining instance are only known at the end).
        order: list[tuple[GraphDescription, int]] = []     # (file, instance) in id order
        parents: list[int] = []
        children: list[tuple[int, ...]] = []
        lowers: list[Optional[int]] = []
        producers: list[list[int]] = []
        users: list[list[int]] = []

        # Depth first, each instance before the instances refining its arcs (ids follow that
        # order); an explicit stack, as hierarchies may be deeper than the recursion limit.
        todo: list[tuple[str, str, Optional[int], int]] = [
            (self.top_path, self.descs[self.top_path].name, None, 0)]
        lower_of = self.lower_of
        while todo:
            path, scope, upper, depth = todo.pop()
            desc = self.descs[path]
            inst_id = len(instances)
            if upper is not None:
                lowers[upper] = inst_id
            first_node = len(producers)
            node_ids = {decl.name: first_node + k for k, decl in enumerate(desc.nodes)}
            for _ in desc.nodes:
                producers.append([])
                users.append([])
            first_arc = len(parents)
            refined = []
            for decl in desc.arcs:
                arc_id = len(parents)
                parent = node_ids[decl.parent]
                kids = tuple(map(node_ids.__getitem__, decl.children))
                producers[parent].append(arc_id)
                for c in kids:
                    users[c].append(arc_id)
                parents.append(parent)
                children.append(kids)
                lowers.append(None)
                lower = lower_of.get((path, decl.name))
                if lower is not None:
                    refined.append((lower, f'{scope}:{decl.name}:{self.descs[lower].name}',
                                    arc_id, depth + 1))
            leaves = tuple(n for n in range(first_node, len(producers)) if not producers[n])
            instances.append(GraphInstance(inst_id, scope, desc.name, self.display(path),
                                           node_ids[desc.root], upper, depth,
                                           range(first_node, len(producers)),
                                           range(first_arc, len(parents)), leaves))
            order.append((desc, inst_id))
            todo.extend(reversed(refined))
        nodes: list[Node] = []
        arcs: list[HyperArc] = []
        for desc, inst_id in order:
            for decl in desc.nodes:
                n = len(nodes)
                nodes.append(Node(n, inst_id, decl.name, decl.cost, tuple(producers[n]),
                                  tuple(users[n])))
            for decl in desc.arcs:
                a = len(arcs)
                arcs.append(HyperArc(a, inst_id, decl.name, parents[a], children[a],
                                     decl.cost, lowers[a]))
        del producers, users
        digest = hashlib.sha256()
        top = self.top_dir + os.sep
        for path in sorted(self.raw):
            # Files are absolute and normalised: below the top folder, the relative path
            # is the rest of the string (os.path.relpath takes a good share of loading).
            rel = path[len(top):] if path.startswith(top) else os.path.relpath(
                path, self.top_dir)
            digest.update(rel.encode() + b'\0')
            digest.update(self.raw[path] + b'\0')
        graph = TaskGraph(self.display(self.top_path), tuple(instances), tuple(nodes),
                          tuple(arcs), tuple(p for p in self.problems if not p.is_error),
                          digest.hexdigest(), tuple(self.display(p) for p in sorted(self.raw)))
        node_index, arc_index = graph.node_index, graph.arc_index
        nodes_by_name, arcs_by_name = graph.nodes_by_name, graph.arcs_by_name
        for inst in instances:
            scope = inst.scope
            graph.instance_by_scope[scope] = inst.id
            for n in inst.nodes:
                name = nodes[n].name
                node_index[(scope, name)] = n
                same = nodes_by_name.get(name)
                if same is None:
                    nodes_by_name[name] = [n]
                else:
                    same.append(n)
            for a in inst.arcs:
                name = arcs[a].name
                arc_index[(scope, name)] = a
                same = arcs_by_name.get(name)
                if same is None:
                    arcs_by_name[name] = [a]
                else:
                    same.append(a)
        return graph


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off for the block (and back as it was after).

    Loading makes hundreds of thousands of long-lived objects and no garbage cycles; with
    the collector on, every 25% of growth costs a full collection, a third of the time to
    load a 10 000-leg table. (A program that loads once may also `gc.freeze()` after
    loading, so that later collections skip the graph: see docs/performance.md.)
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def load_graph(path: str, *, allow_outside: bool = False) -> TaskGraph:
    """Load a hierarchical AND/OR graph, or raise GraphLoadError listing every problem."""
    problems = check_graph(path, allow_outside=allow_outside)
    errors = [p for p in problems[1] if p.is_error]
    if errors or problems[0] is None:
        raise GraphLoadError(problems[1])
    return problems[0]


def check_graph(path: str, *, allow_outside: bool = False
                ) -> tuple[Optional[TaskGraph], list[Problem]]:
    """Read and check every file of a hierarchy. Returns (graph or None, all problems).

    Lower graphs are read only from the top graph's folder and its subfolders unless
    `allow_outside` (a graph file naming ``../../etc/x`` must not get it read and its words
    quoted in errors)."""
    with collector_paused():
        return _check_graph(path, allow_outside)


def _check_graph(path: str, allow_outside: bool) -> tuple[Optional[TaskGraph], list[Problem]]:
    loader = _Loader(path, allow_outside)
    loader.read_all()
    if any(p.is_error for p in loader.problems):
        loader.check_includes()
        return None, _sorted(loader.problems)
    loader.check_includes()
    if any(p.is_error for p in loader.problems):
        return None, _sorted(loader.problems)
    if loader.items.get(loader.top_path, 0) > MAX_ITEMS:
        return None, _sorted(loader.problems + [Problem(
            ERROR, loader.display(loader.top_path), 0, 0,
            f'the hierarchy would hold more than {MAX_ITEMS} nodes and hyper-arcs over all '
            'instances; refusing to load it')])
    loader.check_scopes()
    if any(p.is_error for p in loader.problems):
        return None, _sorted(loader.problems)
    loader.check_refined_costs()
    graph = loader.build()
    return graph, _sorted(loader.problems)


def _sorted(problems: list[Problem]) -> list[Problem]:
    seen = set()
    unique = []
    for p in problems:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return sorted(unique, key=lambda p: (p.file, p.line, p.column, p.severity != ERROR))

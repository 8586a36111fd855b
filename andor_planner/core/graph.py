"""Loading a hierarchy: from the top graph file to a `TaskGraph` (the records are in
`hierarchy`, and named here too for the callers).

`load_graph` reads the top-level file and every lower-level file it names, checks them all,
and either returns a `TaskGraph` or raises `GraphLoadError` with every problem at once. A
lower graph named by several arcs is read once and instantiated once per arc.
"""
from __future__ import annotations

import contextlib
import gc
import hashlib
from itertools import compress, repeat
from operator import not_
import os
import stat
from typing import Iterator, Optional

from .costs import arc_value, format_cost, node_value
from .graph_file import ARC_COST, ARC_LOWER, Cost, GraphDescription, read_graph_file
from .hierarchy import (GraphInstance, HyperArc, IdsByName, new_arc, new_instance, new_node,
                        Node, ScopedIds, TaskGraph)
from .items import INF
from .problems import ERROR, GraphLoadError, Problem, quoted, WARNING
from .reports import MAX_SCOPE_LENGTH

#: Loading refuses hierarchies above these sizes (include chains can multiply instances).
MAX_INSTANCES = 100_000
MAX_ITEMS = 2_000_000

#: The records are the hierarchy module's; callers name them through this one as well.
__all__ = ['check_graph', 'collector_paused', 'GraphInstance', 'HyperArc', 'IdsByName',
           'load_graph', 'MAX_INSTANCES', 'MAX_ITEMS', 'Node', 'ScopedIds', 'TaskGraph']


def _candidates(name: str, including_dir: str, top_dir: str) -> list[str]:
    names = [name] if name.endswith('.txt') else [name + '.txt', name]
    dirs = [including_dir] if including_dir == top_dir else [including_dir, top_dir]
    return [os.path.normpath(os.path.join(d, n)) for d in dirs for n in names]


def _inside(path: str, folder: str) -> bool:
    """Whether a normalised absolute path lies in `folder` or below, by its name alone."""
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _least_cost(desc: GraphDescription, arc_cost: list[Optional[Cost]]) -> Optional[Cost]:
    """Least cost of a solution of one clean file from its initial state, as the planner
    counts it (`costs.arc_value` and `costs.node_value`, by place over the file's indexed
    graph);
    `arc_cost` gives each arc's cost (a refined arc: its lower graph's; None: cannot be
    done)."""
    g = desc.indexed
    own = desc.node_costs
    value: list = [None] * len(own)
    base = [INF if cost is None else cost for cost in arc_cost]
    producers, children, value_of = g.producers, g.children, value.__getitem__
    for node in g.bottom_up:
        makers = producers[node]
        if not makers:
            value[node] = own[node]
            continue
        best_arc = min(arc_value(base[arc], map(value_of, children[arc])) for arc in makers)
        value[node] = node_value(own[node], best_arc)
    best = value[g.root]
    return None if best == INF else best


def _there(path: str) -> bool:
    """Whether something that is not a folder is at `path`."""
    try:
        return not stat.S_ISDIR(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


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
        self._refined: dict[str, list[tuple[int, str]]] = {}
        self._shown: dict[str, str] = {}
        self._real_folders: dict[str, str] = {}

    def display(self, path: str) -> str:
        """A path as messages show it: relative to the current folder when the user gave a
        relative top-level path, else absolute."""
        if not self.relative:
            return path
        shown = self._shown.get(path)
        if shown is None:       # every instance of a lower graph shows its file
            shown = self._shown[path] = os.path.relpath(path)
        return shown

    def within_bounds(self, path: str) -> bool:
        """Whether a lower graph may be read from `path`: inside the top graph's folder
        tree, by name and once symbolic links are resolved (unless outside is allowed).
        Judged before the file is opened, so a file outside is never read."""
        if self.allow_outside:
            return True
        return _inside(path, self.top_dir) and _inside(self._real(path), self._real_top_dir)

    def _real(self, path: str) -> str:
        """os.path.realpath(path) of a normalised absolute path, each folder resolved once
        (the lower graphs of a hierarchy sit in a few folders)."""
        folder, name = os.path.split(path)
        real_folder = self._real_folders.get(folder)
        if real_folder is None:
            real_folder = self._real_folders[folder] = os.path.realpath(folder)
        real = os.path.join(real_folder, name)
        return os.path.realpath(real) if os.path.islink(real) else real

    def _there_within_bounds(self, path: str) -> bool:
        """within_bounds(path) and _there(path), from one look at the file where its name
        is not a symbolic link (the common case)."""
        if self.allow_outside or not _inside(path, self.top_dir):
            return self.allow_outside and _there(path)
        folder, name = os.path.split(path)
        real_folder = self._real_folders.get(folder)
        if real_folder is None:
            real_folder = self._real_folders[folder] = os.path.realpath(folder)
        real = os.path.join(real_folder, name)
        try:
            mode = os.lstat(real).st_mode
        except (OSError, ValueError):
            return False                # nothing there (or no such name)
        if stat.S_ISLNK(mode):
            return _inside(os.path.realpath(real), self._real_top_dir) and _there(path)
        # Not a link, in a resolved folder: the file `path` names, so its mode is _there's.
        return _inside(real, self._real_top_dir) and not stat.S_ISDIR(mode)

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
            for arc, lower in enumerate(desc.arc_lowers):
                if lower is None:
                    continue
                found = self.resolve_lower(path, desc, arc, including_dir)
                if found is not None:
                    self.lower_of[(path, desc.arc_names[arc])] = found
                    todo.append(found)

    def resolve_lower(self, path: str, desc: GraphDescription, arc: int,
                      including_dir: str) -> Optional[str]:
        """The file of an arc's lower graph, or None (with the problem recorded)."""
        lower = desc.arc_lowers[arc]
        key = (including_dir, lower)
        if key in self._found:        # a table's legs all name one file: look once
            return self._found[key]
        tried = _candidates(lower, including_dir, self.top_dir)
        # Anything that is there and not a folder: a pipe or a device is then refused by
        # the reader, with the reason, rather than reported missing.
        found = next((p for p in tried if self._there_within_bounds(p)), None)
        if found is not None:
            self._found[key] = found
            return found
        allowed = [p for p in tried if self.within_bounds(p)]
        tok = desc.arc_token(arc, ARC_LOWER)
        name = quoted(lower)
        arc_name = desc.arc_names[arc]
        if not allowed:
            self.problems.append(Problem(
                ERROR, self.display(path), tok.line, tok.column,
                f'lower-level graph {name} of hyper-arc {quoted(arc_name)} is outside the '
                f'top graph\'s folder {self.display(self.top_dir)}; lower graphs are read '
                'only from that folder and its subfolders, so it was not read. Move it '
                'there, or allow lower graphs outside (andor --allow-lower-outside; the '
                'planner node\'s parameter allow_lower_outside:=true)'))
            return None
        outside = len(allowed) < len(tried)
        self.problems.append(Problem(
            ERROR, self.display(path), tok.line, tok.column,
            f'lower-level graph {name} of hyper-arc {quoted(arc_name)} not found; tried '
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
            frames.append([path, iter(range(len(desc.arc_names))), 1,
                           len(desc.node_names) + len(desc.arc_names), None, None])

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
            desc = self.descs[path]
            arc_name = desc.arc_names[arc]
            lower = self.lower_of.get((path, arc_name))
            if lower is None:
                continue
            if lower in on_chain:
                links = [(f[0], f[5]) for f in frames[on_chain[lower]:-1]]
                chain = ' -> '.join(f'{self.display(f)} ({a})' for f, a in links)
                chain = (chain + ' -> ' if chain else '') + \
                    f'{self.display(path)} ({arc_name}) -> {self.display(lower)}'
                key = frozenset([f for f, _ in links] + [path, lower])
                if key not in reported:
                    reported.add(key)
                    tok = desc.arc_token(arc, ARC_LOWER)
                    self.problems.append(Problem(
                        ERROR, self.display(path), tok.line, tok.column,
                        f'lower-level graph {desc.arc_lowers[arc]!r} includes itself: '
                        f'{chain}; a graph cannot be refined by itself'))
                continue
            frame[4], frame[5] = lower, arc_name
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
        tail: dict[str, tuple[int, Optional[int]]] = {}
        stack = [self.top_path]
        while stack:
            path = stack[-1]
            if path in tail:
                stack.pop()
                continue
            refined = self.refined_arcs(path)
            pending = [lower for _, lower in refined if lower not in tail]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            best: tuple[int, Optional[int]] = (0, None)
            names = self.descs[path].arc_names
            for arc, lower in refined:
                length = 2 + len(names[arc]) + len(self.descs[lower].name) + tail[lower][0]
                if length > best[0]:
                    best = (length, arc)
            tail[path] = best
        path = self.top_path
        length = len(self.descs[path].name)
        deepest = length + tail[path][0]
        depth = 0
        while deepest > MAX_SCOPE_LENGTH:
            desc, arc = self.descs[path], tail[path][1]
            arc_name = desc.arc_names[arc]
            lower = self.lower_of[(path, arc_name)]
            length += 2 + len(arc_name) + len(self.descs[lower].name)
            depth += 1
            if length > MAX_SCOPE_LENGTH:
                tok = desc.arc_token(arc, ARC_LOWER)
                self.problems.append(Problem(
                    ERROR, self.display(path), tok.line, tok.column,
                    f'the graph instance that hyper-arc {quoted(arc_name)} refines, {depth} '
                    f'level(s) below the top, has a scope of {length} characters (the graph '
                    'and arc names from the top down, joined by ":"); a report names a scope '
                    f'in at most {MAX_SCOPE_LENGTH}, so its items could never be reported. '
                    'Use shorter graph and arc names, or fewer levels'))
                return
            path = lower

    def refined_arcs(self, path: str) -> list[tuple[int, str]]:
        """(arc, lower file) for each arc of a file that a lower graph refines."""
        refined = self._refined.get(path)
        if refined is None:
            lower_of = self.lower_of
            keys = [(path, name) for name in self.descs[path].arc_names]
            refined = self._refined[path] = [(arc, lower_of[key]) for arc, key in
                                             enumerate(keys) if key in lower_of]
        return refined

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
                lowers = [self.lower_of.get((top, name)) for name in desc.arc_names]
                pending = [lower for lower in lowers if lower is not None and lower not in best]
                if pending and top not in expanded:
                    expanded.add(top)
                    stack.extend(pending)
                    continue
                if pending:              # an include cycle (already reported as an error)
                    best[top] = None
                    continue
                arc_cost = [best[lower] if lower else cost
                            for cost, lower in zip(desc.arc_costs, lowers)]
                best[top] = _least_cost(desc, arc_cost)
            return best[path]

        for path, desc in self.descs.items():
            if desc is None:
                continue
            for arc, lower in self.refined_arcs(path):
                lower_best = best_cost(lower)
                if lower_best is not None and lower_best != desc.arc_costs[arc]:
                    tok = desc.arc_token(arc, ARC_COST)
                    self.problems.append(Problem(
                        WARNING, self.display(path), tok.line, tok.column,
                        f'hyper-arc {desc.arc_names[arc]!r} has cost {tok.text} in the file, '
                        f'but its lower graph {self.display(lower)} costs '
                        f'{format_cost(lower_best)} at best; the lower graph\'s cost is used'))

    def _place_instances(self) -> tuple[list[tuple[str, str, Optional[int], int, int, int]],
                                        dict[int, int], int, int]:
        """Where each instance goes: (file, scope, upper arc, depth, its first node id, its
        first arc id) per instance, the instance refining each refined arc, and the numbers
        of nodes and arcs.

        Instances depth first, each before the instances refining its arcs (ids follow that
        order); an explicit stack, as hierarchies may be deeper than the recursion limit."""
        descs = self.descs
        plan: list[tuple[str, str, Optional[int], int, int, int]] = []
        refining: dict[int, int] = {}       # refined arc -> the instance refining it
        todo: list[tuple[str, str, Optional[int], int]] = [
            (self.top_path, descs[self.top_path].name, None, 0)]
        node_count = arc_count = 0
        while todo:
            path, scope, upper, depth = todo.pop()
            if upper is not None:
                refining[upper] = len(plan)
            plan.append((path, scope, upper, depth, node_count, arc_count))
            desc = descs[path]
            names = desc.arc_names
            todo.extend(reversed([(lower, f'{scope}:{names[arc]}:{descs[lower].name}',
                                   arc_count + arc, depth + 1)
                                  for arc, lower in self.refined_arcs(path)]))
            node_count += len(desc.node_names)
            arc_count += len(names)
        return plan, refining, node_count, arc_count

    def _content_hash(self) -> str:
        """The hash of every file of the hierarchy, each named by its path from the top
        file's folder (so a hierarchy moved as a whole keeps its hash)."""
        digest = hashlib.sha256()
        top_dir = self.top_dir + os.sep
        for path in sorted(self.raw):
            # Files are absolute and normalised: below the top folder, the relative path
            # is the rest of the string (os.path.relpath takes a good share of loading).
            rel = path[len(top_dir):] if path.startswith(top_dir) else os.path.relpath(
                path, self.top_dir)
            digest.update(rel.encode() + b'\0')
            digest.update(self.raw[path] + b'\0')
        return digest.hexdigest()

    def build(self) -> TaskGraph:
        descs = self.descs
        plan, refining, node_count, arc_count = self._place_instances()
        # One int object per id, shared by the records and tuples that hold it (the top
        # file's own, which its instance uses as they are, then one for each further id).
        top = descs[self.top_path].indexed
        node_ids = list(top.node_index.values())
        node_ids += range(len(node_ids), node_count)
        arc_ids = list(top.arc_index.values())
        arc_ids += range(len(arc_ids), arc_count)
        instances: list[GraphInstance] = []
        nodes: list[Node] = []
        arcs: list[HyperArc] = []
        for inst_id, (path, scope, upper, depth, first_node, first_arc) in enumerate(plan):
            desc = descs[path]
            g = desc.indexed
            own_nodes = node_ids[first_node:first_node + len(desc.node_names)]
            own_arcs = arc_ids[first_arc:first_arc + len(desc.arc_names)]
            if first_node == 0 and first_arc == 0:
                producers, users, parents, children = g.producers, g.users, g.parents, g.children
            else:
                # The file's graph moved to this instance's ids.
                node_id, arc_id = own_nodes.__getitem__, own_arcs.__getitem__
                # (Leaves have no producers, the root no users: () stays ().)
                producers = [tuple(map(arc_id, p)) if p else p for p in g.producers]
                users = [tuple(map(arc_id, u)) if u else u for u in g.users]
                parents = list(map(node_id, g.parents))
                children = [tuple(map(node_id, c)) for c in g.children]
            nodes += map(new_node, own_nodes, repeat(inst_id), desc.node_names, desc.node_costs,
                         producers, users)
            arcs += map(new_arc, own_arcs, repeat(inst_id), desc.arc_names, parents, children,
                        desc.arc_costs, map(refining.get, own_arcs))
            leaves = tuple(compress(own_nodes, map(not_, producers)))
            instances.append(new_instance(
                inst_id, scope, desc.name, self.display(path), own_nodes[g.root], upper, depth,
                range(first_node, first_node + len(own_nodes)),
                range(first_arc, first_arc + len(own_arcs)), leaves))
        instance_by_scope = {inst.scope: inst.id for inst in instances}
        node_tables = [descs[path].indexed.node_index for path, *_ in plan]
        arc_tables = [descs[path].indexed.arc_index for path, *_ in plan]
        node_firsts = [step[4] for step in plan]
        arc_firsts = [step[5] for step in plan]
        return TaskGraph(self.display(self.top_path), tuple(instances), tuple(nodes),
                         tuple(arcs), tuple(p for p in self.problems if not p.is_error),
                         self._content_hash(), tuple(self.display(p) for p in sorted(self.raw)),
                         ScopedIds(instance_by_scope, node_tables, node_firsts, node_ids),
                         ScopedIds(instance_by_scope, arc_tables, arc_firsts, arc_ids),
                         IdsByName(node_tables, node_firsts, node_ids),
                         IdsByName(arc_tables, arc_firsts, arc_ids),
                         instance_by_scope)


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

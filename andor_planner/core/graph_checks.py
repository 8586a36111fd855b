"""The checks that need only one graph file: names, arc ends, cycles, what cannot be reached,
children needed twice; a clean file gets its graph by place (`IndexedGraph`) here."""
from __future__ import annotations

from itertools import chain
from typing import Callable

from .graph_description import (ARC_PARENT, ArcDecl, FIRST_NODE_WORD, GraphDescription,
                                HEADER_NAME, HEADER_ROOT, IndexedGraph)
from .problems import ERROR, Problem, quoted, WARNING
from .reports import describe_character, MAX_NAME_LENGTH, unprintable_at

#: The needed-twice warning is checked in files up to this many nodes (memory is quadratic).
MAX_NODES_SHARED_CHECK = 20_000


def check_description(desc: GraphDescription, problems: list[Problem]) -> None:
    """Checks that need the whole file: names, the root, cycles, and the warnings. A file
    without error is also indexed (`desc.indexed`), for the loader.

    Each check first asks a cheap question of the whole file (any name with ':'? any
    parent not declared?); only where the answer is not a clean no does it go item by
    item, in file order, to say where."""
    def error(word: int, message: str, shift: int = 0) -> None:
        token = desc.token(word)
        problems.append(Problem(ERROR, desc.path, token.line, token.column + shift, message))

    def warning(word: int, message: str) -> None:
        token = desc.token(word)
        problems.append(Problem(WARNING, desc.path, token.line, token.column, message))

    _check_names(desc, error)
    node_places = list(range(len(desc.node_names)))
    node_index = _index_by_name(desc, desc.node_names, node_places, _node_word, 'node', error)
    if desc.root not in node_index:
        error(HEADER_ROOT, f'the root {quoted(desc.root)} named in the header is not declared '
                           'as a node; add "' + desc.root + ' 0" to the node list')
    arc_places = list(range(len(desc.arc_names)))
    arc_index = _index_by_name(desc, desc.arc_names, arc_places, desc.arc_word, 'hyper-arc',
                               error)
    _check_arc_ends(desc, node_index, error)
    if any(p.is_error and p.file == desc.path for p in problems):
        return
    indexed = _index(desc, node_index, arc_index, node_places, arc_places)
    if len(indexed.bottom_up) < len(node_places):
        # Some nodes never became ready: they are on a cycle or above one.
        _check_cycles(desc, error)
        return
    desc.indexed = indexed
    _check_unreachable(desc, indexed, warning)
    _check_shared_children(desc, indexed, warning)


def _node_word(node: int) -> int:
    return FIRST_NODE_WORD + 2 * node


def _check_names(desc: GraphDescription, error) -> None:
    names = list(chain((desc.name,), desc.node_names, desc.arc_names))
    joined = ''.join(names)
    if (':' not in joined and ' ' not in joined and joined.isprintable()
            and max(map(len, names)) <= MAX_NAME_LENGTH):
        return
    # ':' separates the parts of a scope (TableAssembly:h1:ConnectLegPlate) and of the
    # scope:name form next_action carries; a name holding one could not be told apart.
    named = [(HEADER_NAME, desc.name, 'graph')] + [
        (_node_word(k), name, 'node') for k, name in enumerate(desc.node_names)] + [
        (desc.arc_word(i), name, 'hyper-arc') for i, name in enumerate(desc.arc_names)]
    for word, text, what in named:
        if ':' in text:
            error(word, f'{what} name {quoted(text)} contains ":", which separates '
                        'graph scopes; use another character such as "_"')
        _check_reportable(word, text, what, error)


def _check_reportable(word: int, text: str, what: str, error) -> None:
    """A name no report could carry is an error here, not a run that cannot go on: the
    rule is the report path's (reports.py), the place the character's own."""
    if len(text) > MAX_NAME_LENGTH:
        error(word, f'{what} name {quoted(text)} is {len(text)} characters '
                    f'long; a report names an item in at most {MAX_NAME_LENGTH}, so it '
                    'could never be reported: shorten it')
        return
    at = unprintable_at(text)
    if at is not None:
        error(word, f'{what} name {quoted(text)} contains '
                    f'{describe_character(text[at])}, which a report cannot carry (names '
                    'are printable, without spaces or control characters): delete the '
                    f'character or rename the {what}', shift=at)


def _index_by_name(desc: GraphDescription, names: list[str], places: list[int],
                   word_of: Callable[[int], int], what: str, error) -> dict[str, int]:
    """Name -> place of its first declaration; every later declaration of a name is an
    error."""
    first = dict(zip(names, places))
    if len(first) == len(names):
        return first
    first = {}
    for place, name in zip(places, names):
        if name in first:
            error(word_of(place), f'{what} {quoted(name)} is declared twice (first at line '
                                  f'{desc.token(word_of(first[name])).line}); rename one of '
                                  'them')
        else:
            first[name] = place
    return first


def _check_arc_ends(desc: GraphDescription, known: dict[str, int], error) -> None:
    """Every arc's parent and children are declared nodes, no child twice, none the
    parent."""
    parents, children = desc.arc_parents, desc.arc_children
    if (known.keys() >= set(parents) and known.keys() >= set(chain.from_iterable(children))
            and not any(parent in kids or (len(kids) > 1 and len(set(kids)) < len(kids))
                        for parent, kids in zip(parents, children))):
        return
    for i, (name, parent, kids) in enumerate(zip(desc.arc_names, parents, children)):
        if parent not in known:
            error(desc.arc_word(i, ARC_PARENT),
                  f'hyper-arc {quoted(name)} has parent {quoted(parent)}, '
                  'which is not a declared node' + _hint(parent, known))
        seen: set[str] = set()
        for k, child in enumerate(kids):
            word = desc.child_word(i, k)
            if child not in known:
                error(word, f'hyper-arc {quoted(name)} has child {quoted(child)}, '
                            'which is not a declared node' + _hint(child, known))
            elif child in seen:
                error(word, f'hyper-arc {quoted(name)} lists child {quoted(child)} twice')
            elif child == parent:
                error(word, f'hyper-arc {quoted(name)} has {quoted(child)} as both '
                            f'parent and child (cycle: {child} -> {name} -> {child})')
            seen.add(child)


def _index(desc: GraphDescription, node_index: dict[str, int], arc_index: dict[str, int],
           node_places: list[int], arc_places: list[int]) -> IndexedGraph:
    """The file's graph by place (its names all resolve: checked before)."""
    place_of = node_index.__getitem__
    parents = list(map(place_of, desc.arc_parents))
    children = [tuple(map(place_of, kids)) for kids in desc.arc_children]
    producers: list[list[int]] = [[] for _ in node_places]
    users: list[list[int]] = [[] for _ in node_places]
    pending = [0] * len(node_places)    # per node: children of its producers not yet ready
    for arc, parent, kids in zip(arc_places, parents, children):
        producers[parent].append(arc)
        pending[parent] += len(kids)
        for child in kids:
            users[child].append(arc)
    # Bottom-up order (Kahn's): a node is ready once all its producers' children are.
    # Nodes on or above a cycle never are.
    ready = [node for node in node_places if not pending[node]]
    for node in ready:          # the list grows while it is walked
        for arc in users[node]:
            parent = parents[arc]
            pending[parent] -= 1
            if not pending[parent]:
                ready.append(parent)
    return IndexedGraph(node_index, arc_index, node_index.get(desc.root, 0), parents,
                        children, list(map(tuple, producers)), list(map(tuple, users)),
                        ready)


def producers_by_parent(desc: GraphDescription) -> dict[str, list[ArcDecl]]:
    """Node name -> the arcs that produce it, in file order."""
    producers: dict[str, list[ArcDecl]] = {}
    for arc in desc.arcs:
        producers.setdefault(arc.parent, []).append(arc)
    return producers


def _hint(name: str, known: dict) -> str:
    import difflib
    close = difflib.get_close_matches(name, list(known), n=1)
    return f'; did you mean {quoted(close[0])}?' if close else '; declare it in the node list'


def _check_cycles(desc: GraphDescription, error) -> None:
    """Report each cycle once, printed node -> arc -> node, at the first arc on it."""
    producers = producers_by_parent(desc)
    # Edges run parent -> arc -> child; a cycle means a state is needed to build itself.
    state: dict[str, int] = {}
    reported: set[frozenset] = set()
    for start in desc.node_names:
        if state.get(start):
            continue
        stack: list[tuple[str, list]] = [(start, _edges(start, producers))]
        path: list[str] = [start]
        state[start] = 1
        while stack:
            node, edges = stack[-1]
            if not edges:
                stack.pop()
                path.pop()
                if path:
                    path.pop()  # the arc that led here
                state[node] = 2
                continue
            arc, child = edges.pop()
            if state.get(child) == 1:
                at = path.index(child)
                cycle = path[at:] + [arc.name, child]
                key = frozenset(cycle)
                if key not in reported:
                    reported.add(key)
                    on_cycle = cycle[1::2]
                    first = min((i for i, name in enumerate(desc.arc_names)
                                 if name in on_cycle), key=lambda i: desc.arc_token(i).line)
                    error(desc.arc_word(first), 'cycle: ' + ' -> '.join(reversed(cycle))
                          + '; a state cannot be needed to produce itself')
            elif not state.get(child):
                state[child] = 1
                path.extend((arc.name, child))
                stack.append((child, _edges(child, producers)))


def _edges(node: str, producers: dict[str, list[ArcDecl]]) -> list:
    return [(arc, child) for arc in reversed(producers.get(node, ())) for child in
            reversed(arc.children)]


def _check_unreachable(desc: GraphDescription, indexed: IndexedGraph, warning) -> None:
    # The graph is acyclic here, so the top-most of any unreachable nodes is a node no arc
    # uses: when the root is the only node without users, every node is reached.
    unused = indexed.users.count(())
    if unused == 0 or (unused == 1 and not indexed.users[indexed.root]):
        return
    producers, children = indexed.producers, indexed.children
    reached = [False] * len(desc.node_names)
    reached[indexed.root] = True
    todo = [indexed.root]
    while todo:
        for arc in producers[todo.pop()]:
            for child in children[arc]:
                if not reached[child]:
                    reached[child] = True
                    todo.append(child)
    if all(reached):
        return
    for node, name in enumerate(desc.node_names):
        if not reached[node]:
            warning(_node_word(node), f'node {quoted(name)} is not reachable from the root '
                                      f'{quoted(desc.root)} by any hyper-arc; no solution '
                                      'uses it')


def _check_shared_children(desc: GraphDescription, indexed: IndexedGraph, warning) -> None:
    """Warn where one solution can need a node twice (it can be consumed only once).

    That happens exactly when two children of one arc share a descendant: the top-most
    shared node then has a different consuming arc on each side.
    """
    names = desc.node_names
    if len(names) > MAX_NODES_SHARED_CHECK:
        # Descendant sets are bit sets of every node: quadratic memory on long chains.
        warning(HEADER_NAME, f'the file has {len(names)} nodes; the check for '
                             'nodes needed twice in one solution was skipped (it runs '
                             f'up to {MAX_NODES_SHARED_CHECK} nodes per file)')
        return
    producers, children = indexed.producers, indexed.children
    if all(len(kids) < 2 for kids in children):
        return
    below = [0] * len(names)     # per node: the bit set of itself and every node below it
    for node in indexed.bottom_up:
        bits = 1 << node
        for arc in producers[node]:
            for child in children[arc]:
                bits |= below[child]
        below[node] = bits
    warned: set[int] = set()
    for arc, kids in enumerate(children):
        sets = [below[c] for c in kids]
        for i in range(len(sets)):
            for j in range(i + 1, len(sets)):
                common = sets[i] & sets[j]
                if not common:
                    continue
                shared = _members(common)
                top = next((s for s in shared if not any(
                    below[o] >> s & 1 for o in shared if o != s)), shared[0])
                if top in warned:
                    continue
                warned.add(top)
                warning(desc.arc_word(arc),
                        f'node {quoted(names[top])} can be needed twice in one solution: '
                        f'both children {quoted(names[kids[i]])} and '
                        f'{quoted(names[kids[j]])} of hyper-arc '
                        f'{quoted(desc.arc_names[arc])} can '
                        f'require it, but a node is consumed by the first arc '
                        'that uses it, so the other can never run')


def _members(bits: int) -> list[int]:
    """The places set in a bit set, lowest first."""
    members = []
    while bits:
        lowest = bits & -bits
        members.append(lowest.bit_length() - 1)
        bits ^= lowest
    return members

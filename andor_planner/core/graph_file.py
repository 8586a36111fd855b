"""Reading one AND/OR graph file: tokens, grammar, and the checks that need only that file.

The grammar is the reference's (whitespace-separated tokens, line breaks carry no meaning)::

    header  := GRAPH_NAME NUM_NODES ROOT_NAME
    node    := NODE_NAME COST                                   (NUM_NODES times)
    arc     := ARC_NAME NUM_CHILDREN PARENT COST LOWER CHILD{NUM_CHILDREN}   (to end of file)

Extensions: ``#`` comments, blank lines. Line shapes are used only to explain a broken file
well (a count that does not match what is listed, the legacy 4-field arc header); a file that
follows the grammar parses the same whatever its line breaks.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
import re
from typing import Container, Iterator, NamedTuple, Optional, Union

from .file_access import FileRefused, read_regular_file
from .problems import ERROR, Problem, quoted, WARNING
from .reports import describe_character, MAX_NAME_LENGTH, unprintable_at

Cost = Union[int, Fraction]

#: The needed-twice warning is checked in files up to this many nodes (memory is quadratic).
MAX_NODES_SHARED_CHECK = 20_000
#: Files above this size are refused before reading (a graph of 1000 table legs is 60 KiB).
MAX_FILE_BYTES = 16 * 1024 * 1024

_INT = re.compile(r'[0-9]+\Z')
_DECIMAL = re.compile(r'([0-9]+\.[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\Z|[0-9]+[eE][+-]?[0-9]+\Z')
_NEGATIVE = re.compile(r'-([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\Z')
_EXPONENT = re.compile(r'[eE]([+-]?[0-9]+)\Z')

#: Longest number (cost or count) a file may hold, and the largest decimal exponent. Beyond
#: them a number is out of range: Python refuses to convert ints of more than 4300 digits,
#: and expanding a cost such as 1e999999999 exactly would take hours.
MAX_NUMBER_LENGTH = 30
MAX_EXPONENT = 30


class Token(NamedTuple):
    """One whitespace-separated word of a file, with its 1-based position."""

    text: str
    line: int
    column: int


@dataclass(frozen=True, slots=True)
class NodeDecl:
    name: str
    cost: Cost
    token: Token


@dataclass(frozen=True, slots=True)
class ArcDecl:
    name: str
    parent: str
    cost: Cost
    lower: Optional[str]
    children: tuple[str, ...]
    token: Token
    parent_token: Token
    cost_token: Token
    lower_token: Optional[Token]
    child_tokens: tuple[Token, ...]

    @property
    def is_human_named(self) -> bool:  # pragma: no cover - convenience for readers
        return self.name.endswith('_human')


@dataclass(frozen=True, slots=True)
class GraphDescription:
    """What one file says, checked on its own (lower graphs are resolved by the loader)."""

    path: str
    name: str
    root: str
    nodes: tuple[NodeDecl, ...]
    arcs: tuple[ArcDecl, ...]
    header_token: Token
    root_token: Token


def parse_cost(text: str) -> Optional[Cost]:
    """Return the exact value of a cost token (int, or Fraction for decimals), else None."""
    if len(text) > MAX_NUMBER_LENGTH:
        return None
    if _INT.match(text):
        return int(text)
    if _DECIMAL.match(text):
        exponent = _EXPONENT.search(text)
        if exponent and abs(int(exponent.group(1))) > MAX_EXPONENT:
            return None
        value = Fraction(text)
        return int(value) if value.denominator == 1 else value
    return None


def parse_count(text: str) -> Optional[int]:
    """Return a count token's value (a positive integer in range), else None."""
    if _INT.match(text) and len(text) <= MAX_NUMBER_LENGTH:
        value = int(text)
        return value if value > 0 else None
    return None


def _count_expected(text: str) -> str:
    if _INT.match(text) and len(text) > MAX_NUMBER_LENGTH:
        return f'expected a positive integer of at most {MAX_NUMBER_LENGTH} digits'
    return 'expected a positive integer'


def _shown(text: str) -> str:
    """A token for a message: quoted, and cut short when it is very long."""
    return repr(text if len(text) <= 40 else text[:37] + '...')


def tokenize(text: str) -> tuple[list[Token], dict[int, list[int]]]:
    """Split into tokens with 1-based line/column; also index the tokens of each line."""
    tokens: list[Token] = []
    by_line: dict[int, list[int]] = {}
    # Only \n ends a line (as in an editor); str.splitlines() would also split on form
    # feeds and other separators and shift every reported line number.
    for line_no, line in enumerate(text.split('\n'), start=1):
        hash_at = line.find('#')
        if hash_at >= 0:
            line = line[:hash_at]
        words = line.split()
        if not words:
            continue
        first = len(tokens)
        at = 0
        for word in words:
            at = line.index(word, at)
            tokens.append(Token(word, line_no, at + 1))
            at += len(word)
        by_line[line_no] = list(range(first, len(tokens)))
    return tokens, by_line


class _Parser:
    def __init__(self, text: str, path: str):
        self.path = path
        self.tokens, self.by_line = tokenize(text)
        self.problems: list[Problem] = []
        self.pos = 0

    # -- helpers ---------------------------------------------------------------------------
    def error(self, token: Optional[Token], message: str) -> None:
        line, col = (token.line, token.column) if token else (0, 0)
        self.problems.append(Problem(ERROR, self.path, line, col, message))

    def warning(self, token: Optional[Token], message: str) -> None:
        line, col = (token.line, token.column) if token else (0, 0)
        self.problems.append(Problem(WARNING, self.path, line, col, message))

    def at_end(self) -> bool:
        return self.pos >= len(self.tokens)

    def take(self) -> Token:
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def line_rest(self, index: int) -> Optional[list[Token]]:
        """Tokens of index's line, if index starts that line; else None."""
        token = self.tokens[index]
        on_line = self.by_line[token.line]
        if on_line[0] != index:
            return None
        return [self.tokens[i] for i in on_line]

    def looks_like_arc_header(self, index: int) -> bool:
        rest = self.line_rest(index)
        return (rest is not None and len(rest) in (4, 5) and bool(_INT.match(rest[1].text))
                and parse_cost(rest[3].text) is not None)

    def looks_like_node_line(self, index: int) -> bool:
        rest = self.line_rest(index)
        return rest is not None and len(rest) == 2 and parse_cost(rest[1].text) is not None

    def skip_broken_arc_header(self, start: int, rest: Optional[list[Token]],
                               why: str) -> None:
        """Report one unreadable arc header and go on at the next line shaped like one.

        Where no line looks like a 5-field header, lines with as many words as the broken
        one are taken as the next headers, so a file in some other format gets one error
        per arc rather than a cascade of nonsense.
        """
        head = self.tokens[start]
        # The first word only, cut short: a whole line could be anything.
        self.error(head, f'expected a hyper-arc header "ARC_NAME NUM_CHILDREN PARENT COST '
                         f'LOWER" here, found a line starting with {quoted(head.text)}: '
                         f'{why}')
        width = len(rest) if rest else 0
        index = start + 1
        while index < len(self.tokens):
            line = self.line_rest(index)
            if line is not None and (self.looks_like_arc_header(index) or len(line) == width):
                break
            index += 1
        self.pos = index

    def cost_of(self, token: Token, what: str) -> Cost:
        value = parse_cost(token.text)
        if value is not None:
            return value
        shown = _shown(token.text)
        if _NEGATIVE.match(token.text):
            self.error(token, f'{what} has a negative cost {shown}; costs must be >= 0')
        elif _INT.match(token.text) or _DECIMAL.match(token.text):
            self.error(token, f'{what} has cost {shown}, which is out of range; a cost has at '
                              f'most {MAX_NUMBER_LENGTH} characters and an exponent of at '
                              f'most {MAX_EXPONENT}')
        else:
            self.error(token, f'{what} has cost {shown}, which is not a number; '
                              'write an integer or a decimal such as 2 or 0.5')
        return 0

    # -- grammar ---------------------------------------------------------------------------
    def parse(self) -> Optional[GraphDescription]:
        if not self.tokens:
            self.error(None, 'the file is empty; it must start with the header line '
                             '"GRAPH_NAME NUM_NODES ROOT_NAME"')
            return None
        if len(self.tokens) < 3:
            self.error(self.tokens[0], 'the header is incomplete: expected '
                                       '"GRAPH_NAME NUM_NODES ROOT_NAME"')
            return None
        name_tok, count_tok, root_tok = self.take(), self.take(), self.take()
        declared = parse_count(count_tok.text)
        if declared is None:
            self.error(count_tok, f'the header gives {_shown(count_tok.text)} as the number '
                                  f'of nodes; {_count_expected(count_tok.text)} (header: '
                                  '"GRAPH_NAME NUM_NODES ROOT_NAME")')
        nodes = self.parse_nodes(declared, count_tok)
        arcs = self.parse_arcs(nodes)
        return GraphDescription(self.path, name_tok.text, root_tok.text, tuple(nodes),
                                tuple(arcs), name_tok, root_tok)

    def parse_nodes(self, declared: Optional[int], count_tok: Token) -> list[NodeDecl]:
        nodes: list[NodeDecl] = []
        limit = declared if declared is not None else len(self.tokens)
        while len(nodes) < limit and not self.at_end():
            if self.looks_like_arc_header(self.pos) or (
                    declared is None and not self.looks_like_node_line(self.pos)):
                break
            name = self.take()
            if self.at_end():
                self.error(name, f'node {quoted(name.text)} has no cost; a node line is '
                                 '"NODE_NAME COST"')
                return nodes
            cost_tok = self.take()
            nodes.append(NodeDecl(name.text, self.cost_of(cost_tok, f'node {quoted(name.text)}'),
                                  name))
        if declared is None:
            return nodes
        if len(nodes) < declared:
            where = (f'before the first hyper-arc at line {self.tokens[self.pos].line}'
                     if not self.at_end() else 'before the end of the file')
            self.error(count_tok, f'the header declares {declared} nodes but only '
                                  f'{len(nodes)} are listed {where}; set the count to '
                                  f'{len(nodes)} or add the missing nodes')
            return nodes
        extra = 0
        while not self.at_end() and self.looks_like_node_line(self.pos) and not (
                self.looks_like_arc_header(self.pos)):
            name, cost_tok = self.take(), self.take()
            nodes.append(NodeDecl(name.text, self.cost_of(cost_tok, f'node {quoted(name.text)}'),
                                  name))
            extra += 1
        if extra:
            self.error(count_tok, f'the header declares {declared} nodes but '
                                  f'{declared + extra} are listed; set the count to '
                                  f'{declared + extra}')
        return nodes

    def parse_arcs(self, nodes: list[NodeDecl]) -> list[ArcDecl]:
        """Arcs to the end of the file: a header, then its children, for each."""
        node_names = {n.name for n in nodes}
        arcs: list[ArcDecl] = []
        legacy_lines: list[int] = []
        while not self.at_end():
            header = self.parse_arc_header(node_names, legacy_lines)
            if header is None:
                continue
            name, count_tok, parent, cost_tok, lower_tok = header
            what = f'hyper-arc {quoted(name.text)}'
            cost = self.cost_of(cost_tok, what)
            declared = parse_count(count_tok.text)
            if declared is None:
                self.error(count_tok, f'{what} gives {_shown(count_tok.text)} as its number '
                                      f'of children; {_count_expected(count_tok.text)}')
            children = self.parse_children(what, name, count_tok, declared, node_names)
            lower = None
            if lower_tok is not None and lower_tok.text != '-':
                lower = lower_tok.text
            arcs.append(ArcDecl(name.text, parent.text, cost, lower,
                                tuple(c.text for c in children), name, parent, cost_tok,
                                lower_tok, tuple(children)))
        if legacy_lines:
            self.report_legacy_headers(legacy_lines, arcs)
        return arcs

    def is_legacy_header(self, start: int, rest: Optional[list[Token]],
                         node_names: set[str], legacy_seen: bool) -> bool:
        """A 4-field header (no LOWER column): 4 words shaped like a header, followed by a
        child name (or other legacy headers were seen already)."""
        return (rest is not None and len(rest) == 4 and bool(_INT.match(rest[1].text))
                and parse_cost(rest[3].text) is not None
                and start + 4 < len(self.tokens)
                and (legacy_seen or self.tokens[start + 4].text in node_names))

    def parse_arc_header(self, node_names: set[str], legacy_lines: list[int]
                         ) -> Optional[tuple[Token, Token, Token, Token, Optional[Token]]]:
        """(name, count, parent, cost, lower) of the header at the current position, or
        None when it was unreadable (reported; the position moved on)."""
        start = self.pos
        rest = self.line_rest(start)
        legacy = self.is_legacy_header(start, rest, node_names, bool(legacy_lines))
        fields = 4 if legacy else 5
        if start + 1 < len(self.tokens) and not _INT.match(self.tokens[start + 1].text):
            self.skip_broken_arc_header(start, rest, 'the second word must be the number '
                                                     'of children')
            return None
        if rest is not None and len(rest) < 4 and start + len(rest) < len(self.tokens):
            self.skip_broken_arc_header(start, rest, f'it has {len(rest)} of the 5 fields')
            return None
        if len(self.tokens) - start < fields:
            head = self.tokens[start]
            self.error(head, f'the file ends inside a hyper-arc header starting with '
                             f'{quoted(head.text)}; an arc header is "ARC_NAME NUM_CHILDREN '
                             'PARENT COST LOWER" followed by the child names')
            self.pos = len(self.tokens)
            return None
        name, count_tok, parent, cost_tok = (self.take() for _ in range(4))
        if legacy:
            legacy_lines.append(name.line)
            return name, count_tok, parent, cost_tok, None
        return name, count_tok, parent, cost_tok, self.take()

    def parse_children(self, what: str, name: Token, count_tok: Token,
                       declared: Optional[int], node_names: set[str]) -> list[Token]:
        """The child lines of an arc: as many as declared (or, with an unreadable count,
        as many node names as follow), then any extra child lines, reported."""
        children: list[Token] = []
        while declared is None or len(children) < declared:
            if self.at_end():
                if declared is not None:
                    self.error(name, f'the file ends inside {what}: it declares '
                                     f'{declared} children but only {len(children)} '
                                     'follow; complete the arc or remove it')
                return children
            if self.looks_like_arc_header(self.pos) or (
                    declared is None and self.tokens[self.pos].text not in node_names):
                if declared is not None:
                    self.error(count_tok, f'{what} declares {declared} children but '
                                          f'{len(children)} are listed before the next arc '
                                          f'at line {self.tokens[self.pos].line}; set the '
                                          f'count to {len(children)} or add the children')
                return children
            children.append(self.take())
        if declared is not None:
            self.take_extra_children(what, count_tok, declared, children, node_names)
        return children

    def take_extra_children(self, what: str, count_tok: Token, declared: int,
                            children: list[Token], node_names: set[str]) -> None:
        """Lines of one node name each after the declared children: more children than the
        count says (the count is wrong, not the lines)."""
        extra = 0
        while not self.at_end():
            rest = self.line_rest(self.pos)
            if not (rest and len(rest) == 1 and rest[0].text in node_names
                    and rest[0].text not in (c.text for c in children)):
                break
            children.append(self.take())
            extra += 1
        if extra:
            self.error(count_tok, f'{what} declares {declared} children but '
                                  f'{declared + extra} are listed; set the count '
                                  f'to {declared + extra}')

    def report_legacy_headers(self, legacy_lines: list[int], arcs: list[ArcDecl]) -> None:
        """One error for every 4-field header, with the fix for the first."""
        shown = ', '.join(str(n) for n in legacy_lines[:8])
        more = '' if len(legacy_lines) <= 8 else f' and {len(legacy_lines) - 8} more'
        self.error(self.tokens[0] if not arcs else arcs[0].token,
                   f'{len(legacy_lines)} hyper-arc header(s) have 4 fields (the legacy '
                   'format without the LOWER column) at line(s) '
                   f'{shown}{more}; add " -" after the cost on each, e.g. '
                   f'"{arcs[0].name} {len(arcs[0].children)} {arcs[0].parent} '
                   f'{arcs[0].cost_token.text} -"')


def check_description(desc: GraphDescription, problems: list[Problem]) -> None:
    """Checks that need the whole file: names, the root, cycles, and the warnings."""
    def error(token: Token, message: str) -> None:
        problems.append(Problem(ERROR, desc.path, token.line, token.column, message))

    def warning(token: Token, message: str) -> None:
        problems.append(Problem(WARNING, desc.path, token.line, token.column, message))

    # ':' separates the parts of a scope (TableAssembly:h1:ConnectLegPlate) and of the
    # scope:name form next_action carries; a name holding one could not be told apart.
    named = [(desc.header_token, 'graph')] + [(n.token, 'node') for n in desc.nodes] + [
        (a.token, 'hyper-arc') for a in desc.arcs]
    for token, what in named:
        if ':' in token.text:
            error(token, f'{what} name {quoted(token.text)} contains ":", which separates '
                         'graph scopes; use another character such as "_"')
        _check_reportable(token, what, error)
    first_node: dict[str, NodeDecl] = _index_by_name(desc.nodes, 'node', error)
    if desc.root not in first_node:
        error(desc.root_token, f'the root {quoted(desc.root)} named in the header is not declared '
                               'as a node; add "' + desc.root + ' 0" to the node list')
    _index_by_name(desc.arcs, 'hyper-arc', error)
    for arc in desc.arcs:
        if arc.parent not in first_node:
            error(arc.parent_token, f'hyper-arc {quoted(arc.name)} has parent '
                                    f'{quoted(arc.parent)}, '
                                    'which is not a declared node' + _hint(arc.parent,
                                                                           first_node))
        seen: set[str] = set()
        for child, token in zip(arc.children, arc.child_tokens):
            if child not in first_node:
                error(token, f'hyper-arc {quoted(arc.name)} has child {quoted(child)}, '
                             'which is not a '
                             'declared node' + _hint(child, first_node))
            elif child in seen:
                error(token, f'hyper-arc {quoted(arc.name)} lists child {quoted(child)} twice')
            elif child == arc.parent:
                error(token, f'hyper-arc {quoted(arc.name)} has {quoted(child)} as both '
                             'parent and '
                             f'child (cycle: {child} -> {arc.name} -> {child})')
            seen.add(child)
    if any(p.is_error and p.file == desc.path for p in problems):
        return
    _check_cycles(desc, error)
    if any(p.is_error and p.file == desc.path for p in problems):
        return
    _check_unreachable(desc, first_node, warning)
    _check_shared_children(desc, first_node, warning)


def _check_reportable(token: Token, what: str, error) -> None:
    """A name no report could carry is an error here, not a run that cannot go on: the
    rule is the report path's (reports.py), the place the character's own."""
    if len(token.text) > MAX_NAME_LENGTH:
        error(token, f'{what} name {quoted(token.text)} is {len(token.text)} characters '
                     f'long; a report names an item in at most {MAX_NAME_LENGTH}, so it '
                     'could never be reported: shorten it')
        return
    at = unprintable_at(token.text)
    if at is not None:
        error(Token(token.text, token.line, token.column + at),
              f'{what} name {quoted(token.text)} contains '
              f'{describe_character(token.text[at])}, which a report cannot carry (names '
              'are printable, without spaces or control characters): delete the character '
              f'or rename the {what}')


def _index_by_name(decls, what: str, error) -> dict:
    """Name -> first declaration; every later declaration of a name is an error."""
    first: dict = {}
    for decl in decls:
        if decl.name in first:
            error(decl.token, f'{what} {quoted(decl.name)} is declared twice (first at line '
                              f'{first[decl.name].token.line}); rename one of them')
        else:
            first[decl.name] = decl
    return first


def producers_by_parent(desc: GraphDescription) -> dict[str, list[ArcDecl]]:
    """Node name -> the arcs that produce it, in file order."""
    producers: dict[str, list[ArcDecl]] = {}
    for arc in desc.arcs:
        producers.setdefault(arc.parent, []).append(arc)
    return producers


def bottom_up(start: str, producers: dict[str, list[ArcDecl]],
              done: Container[str] = ()) -> Iterator[str]:
    """Nodes from start down (skipping those in `done`), each after all the children of its
    producers. Iterative: the file is acyclic here, but may be thousands of levels deep."""
    emitted: set[str] = set()
    stack = [start]
    while stack:
        top = stack[-1]
        if top in done or top in emitted:
            stack.pop()
            continue
        pending = [c for a in producers.get(top, ()) for c in a.children
                   if c not in done and c not in emitted]
        if pending:
            stack.extend(pending)
            continue
        stack.pop()
        emitted.add(top)
        yield top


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
    for start in (n.name for n in desc.nodes):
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
                    first = min((a for a in desc.arcs if a.name in cycle[1::2]),
                                key=lambda a: a.token.line)
                    error(first.token, 'cycle: ' + ' -> '.join(reversed(cycle))
                          + '; a state cannot be needed to produce itself')
            elif not state.get(child):
                state[child] = 1
                path.extend((arc.name, child))
                stack.append((child, _edges(child, producers)))


def _edges(node: str, producers: dict[str, list[ArcDecl]]) -> list:
    return [(arc, child) for arc in reversed(producers.get(node, ())) for child in
            reversed(arc.children)]


def _check_unreachable(desc: GraphDescription, nodes: dict[str, NodeDecl], warning) -> None:
    producers = producers_by_parent(desc)
    reached = {desc.root}
    todo = [desc.root]
    while todo:
        for arc in producers.get(todo.pop(), ()):
            for child in arc.children:
                if child not in reached:
                    reached.add(child)
                    todo.append(child)
    for node in desc.nodes:
        if node.name not in reached:
            warning(node.token, f'node {quoted(node.name)} is not reachable from the root '
                                f'{quoted(desc.root)} by any hyper-arc; no solution uses it')


def _check_shared_children(desc: GraphDescription, nodes: dict[str, NodeDecl],
                           warning) -> None:
    """Warn where one solution can need a node twice (it can be consumed only once).

    That happens exactly when two children of one arc share a descendant: the top-most
    shared node then has a different consuming arc on each side.
    """
    if len(desc.nodes) > MAX_NODES_SHARED_CHECK:
        # Descendant sets are bit sets of every node: quadratic memory on long chains.
        warning(desc.header_token, f'the file has {len(desc.nodes)} nodes; the check for '
                                   'nodes needed twice in one solution was skipped (it runs '
                                   f'up to {MAX_NODES_SHARED_CHECK} nodes per file)')
        return
    order = {n.name: i for i, n in enumerate(desc.nodes)}
    producers = producers_by_parent(desc)
    below: dict[str, int] = {}

    def descendants(name: str) -> int:
        for top in bottom_up(name, producers, below):
            bits = 1 << order[top]
            for a in producers.get(top, ()):
                for c in a.children:
                    bits |= below[c]
            below[top] = bits
        return below[name]

    warned: set[str] = set()
    for arc in desc.arcs:
        sets = [descendants(c) for c in arc.children]
        for i in range(len(sets)):
            for j in range(i + 1, len(sets)):
                common = sets[i] & sets[j]
                if not common:
                    continue
                shared = [n.name for n in desc.nodes if common >> order[n.name] & 1]
                top = next((s for s in shared if not any(
                    below[o] >> order[s] & 1 for o in shared if o != s)), shared[0])
                if top in warned:
                    continue
                warned.add(top)
                warning(arc.token, f'node {quoted(top)} can be needed twice in one solution: '
                                   f'both children {quoted(arc.children[i])} and '
                                   f'{quoted(arc.children[j])} of hyper-arc '
                                   f'{quoted(arc.name)} can '
                                   f'require it, but a node is consumed by the first arc '
                                   'that uses it, so the other can never run')


#: The second word of a graph file is its number of nodes. A file whose second word does
#: not even look like a number is some other kind of file (a key, an .env, a document).
_NUMBER_LIKE = re.compile(r'[-+]?[0-9.][0-9.eE+-]*\Z')


def _not_a_graph_file(tokens: list[Token], path: str) -> Optional[Problem]:
    """One error, quoting nothing, for a file that is not a graph file at all: its words
    could be anything (secrets included), and an error goes to logs and to whoever set
    the parameter."""
    if len(tokens) < 2 or _NUMBER_LIKE.match(tokens[1].text):
        return None
    second = tokens[1]
    return Problem(ERROR, path, second.line, second.column,
                   'not an AND/OR graph file: a graph file starts with the header '
                   '"GRAPH_NAME NUM_NODES ROOT_NAME", and its second word here is not a '
                   'number of nodes (nothing of the file is quoted)')


def parse_graph_text(text: str, path: str) -> tuple[Optional[GraphDescription], list[Problem]]:
    """Parse and check one file's text. Returns the description (None if unusable) and
    every problem found; the description must not be used when there are errors."""
    parser = _Parser(text, path)
    foreign = _not_a_graph_file(parser.tokens, path)
    if foreign is not None:
        return None, [foreign]
    desc = parser.parse()
    problems = parser.problems
    if desc is not None:
        check_description(desc, problems)
    return desc, problems


def read_graph_file(path: str, raw: Optional[dict[str, bytes]] = None
                    ) -> tuple[Optional[GraphDescription], list[Problem]]:
    """Read, parse and check one file from disk. With `raw`, the bytes read are stored
    there under `path` (the loader hashes them). Only a regular file is read, without
    blocking and at most MAX_FILE_BYTES of it (a pipe or a device is refused unopened)."""
    try:
        data = read_regular_file(path, MAX_FILE_BYTES, 'a graph file')
    except FileRefused as err:
        return None, [Problem(ERROR, path, 0, 0, str(err))]
    if raw is not None:
        raw[path] = data
    if data.startswith(b'\xef\xbb\xbf'):
        data = data[3:]     # a UTF-8 byte order mark (Windows editors) is not text
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b'\n') + 1
        column = err.start - (data.rfind(b'\n', 0, err.start) + 1) + 1
        return None, [Problem(ERROR, path, line, column, 'the file is not UTF-8 text '
                                                         f'(byte 0x{data[err.start]:02x})')]
    if '\0' in text:
        line = text[:text.index('\0')].count('\n') + 1
        return None, [Problem(ERROR, path, line, 1, 'the file contains NUL bytes; it is '
                                                    'not a graph text file')]
    return parse_graph_text(text, path)

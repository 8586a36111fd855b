"""The two readers of a graph file's text, which give the same description: a fast one for a
file laid out one record per line (what every tool writes), and the general parser (tokens,
one method per production) for anything else, which also explains every problem. Costs and
counts are read here, exactly (int, or Fraction for decimals)."""
from __future__ import annotations

from fractions import Fraction
from functools import lru_cache
from itertools import chain, islice, repeat
from operator import itemgetter
import re
from typing import Callable, Iterator, Optional, TypeVar

from .graph_description import (ARC_COST, ArcDecl, COMMENT, Cost, GraphDescription, NodeDecl,
                                Token, WordPlaces)
from .problems import ERROR, Problem, quoted, WARNING

_INT = re.compile(r'[0-9]+\Z')
_DECIMAL = re.compile(r'([0-9]+\.[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\Z|[0-9]+[eE][+-]?[0-9]+\Z')
_NEGATIVE = re.compile(r'-([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\Z')
_EXPONENT = re.compile(r'[eE]([+-]?[0-9]+)\Z')

#: Longest number (cost or count) a file may hold, and the largest decimal exponent. Beyond
#: them a number is out of range: Python refuses to convert ints of more than 4300 digits,
#: and expanding a cost such as 1e999999999 exactly would take hours.
MAX_NUMBER_LENGTH = 30
MAX_EXPONENT = 30


def parse_cost(text: str) -> Optional[Cost]:
    """Return the exact value of a cost token (int, or Fraction for decimals), else None."""
    return None if len(text) > MAX_NUMBER_LENGTH else _cost_value(text)


def parse_count(text: str) -> Optional[int]:
    """Return a count token's value (a positive integer in range), else None."""
    return None if len(text) > MAX_NUMBER_LENGTH else _count_value(text)


# Numbers (never longer than MAX_NUMBER_LENGTH here) are read through a cache: files repeat
# a few costs and counts, and every node or arc of one cost then shares its value (an
# immutable int or Fraction).
@lru_cache(maxsize=4096)
def _cost_value(text: str) -> Optional[Cost]:
    if _INT.match(text):
        return int(text)
    if _DECIMAL.match(text):
        exponent = _EXPONENT.search(text)
        if exponent and abs(int(exponent.group(1))) > MAX_EXPONENT:
            return None
        value = Fraction(text)
        return int(value) if value.denominator == 1 else value
    return None


@lru_cache(maxsize=4096)
def _count_value(text: str) -> Optional[int]:
    if _INT.match(text):
        value = int(text)
        return value if value > 0 else None
    return None


# The fast reader looks numbers up in plain dicts first (one C call, where the cached
# functions above are two Python calls); the dicts hold what was read before, as many as
# the caches above.
_T = TypeVar('_T')
_KNOWN_COSTS: dict[str, Cost] = {}
_KNOWN_COUNTS: dict[str, int] = {}


def _remembering(parse: Callable[[str], Optional[_T]],
                 known: dict[str, _T]) -> Callable[[str], Optional[_T]]:
    """`parse`, remembering in `known` what reads (up to 4096 texts)."""
    def remembered(text: str) -> Optional[_T]:
        value = parse(text)
        if value is not None and len(known) < 4096:
            known[text] = value
        return value
    return remembered


_remembered_cost = _remembering(parse_cost, _KNOWN_COSTS)
_remembered_count = _remembering(parse_count, _KNOWN_COUNTS)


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


def _read_one_record_per_line(text: str, path: str) -> Optional[GraphDescription]:
    """The description of a file laid out one record per line, or None for any other file.

    That layout: the header on a line of 3 words, one node per line of 2 words (as many as
    the header declares), then arcs, each a header line of 5 words and as many lines of
    one word as it declares children, every count and cost readable. The general parser
    would find no problem in such a file and take every record from its line; here the
    lines are read directly, without a token record per word. Anything else (another
    layout, a count or cost that does not read, a line too many or too few) is left to
    the general parser, which explains what is wrong.
    """
    if '#' in text:
        text_read = COMMENT.sub('', text)
    else:
        text_read = text
    # The words of each non-blank line, one line at a time.
    rows = filter(None, map(str.split, _lines(text_read)))
    header = next(rows, None)
    if header is None or len(header) != 3:
        return None
    name, count_text, root = header
    node_count = parse_count(count_text)
    if node_count is None:
        return None
    node_rows = list(islice(rows, node_count))
    if len(node_rows) < node_count or set(map(len, node_rows)) != {2}:
        return None
    known_cost, known_count = _KNOWN_COSTS.get, _KNOWN_COUNTS.get
    node_costs = list(map(known_cost, map(itemgetter(1), node_rows)))
    if None in node_costs:
        node_costs = list(map(_remembered_cost, map(itemgetter(1), node_rows)))
        if None in node_costs:
            return None
    node_names = list(map(itemgetter(0), node_rows))
    del node_rows
    # Parent and child words are replaced by their node's name: one string per name, not
    # one per mention (a 10 000-leg table names its nodes 130 000 times in arcs).
    canonical = dict(zip(node_names, node_names)).get
    arc_names: list[str] = []
    arc_parents: list[str] = []
    arc_costs: list[Cost] = []
    arc_lowers: list[Optional[str]] = []
    arc_children: list[tuple[str, ...]] = []
    for row in rows:
        if len(row) != 5:
            return None
        arc, count_text, parent, cost_text, lower = row
        count = known_count(count_text) or _remembered_count(count_text)
        cost = known_cost(cost_text)
        if cost is None:
            cost = _remembered_cost(cost_text)
        if count is None or cost is None:
            return None
        if count == 1:          # most arcs (shorter for them)
            child = next(rows, ())
            if len(child) != 1:
                return None
            word = child[0]
            children: tuple[str, ...] = (canonical(word, word),)
        else:
            block = list(islice(rows, count))
            # Blank lines were dropped, so every row has a word: as many words as rows
            # means one word on each.
            if len(block) != count or sum(map(len, block)) != count:
                return None
            words = list(map(itemgetter(0), block))
            children = tuple(map(canonical, words, words))
        arc_names.append(arc)
        arc_parents.append(canonical(parent, parent))
        arc_costs.append(cost)
        arc_lowers.append(None if lower == '-' else lower)
        arc_children.append(children)
    return GraphDescription(path, name, root, node_names, node_costs, arc_names, arc_parents,
                            arc_costs, arc_lowers, arc_children, WordPlaces(text).token)


def _lines(text: str, block: int = 1 << 16) -> Iterator[str]:
    """text.split('\n'), a block of about `block` characters at a time (every line of a
    10 000-leg table at once would be 12 MB)."""
    return chain.from_iterable(map(str.split, _blocks(text, block), repeat('\n')))


def _blocks(text: str, block: int) -> Iterator[str]:
    """The text cut at line ends into pieces of about `block` characters."""
    start = 0
    while True:
        end = text.find('\n', start + block)
        if end < 0:
            yield text[start:]
            return
        yield text[start:end]
        start = end + 1


class _Parser:
    """The general parser: any line breaks, and every problem explained."""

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
        arcs, first_words, legacy = self.parse_arcs(nodes)
        return GraphDescription(
            self.path, name_tok.text, root_tok.text, [n.name for n in nodes],
            [n.cost for n in nodes], [a.name for a in arcs], [a.parent for a in arcs],
            [a.cost for a in arcs], [a.lower for a in arcs], [a.children for a in arcs],
            self.tokens.__getitem__, first_words, frozenset(legacy))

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
            nodes.append(NodeDecl(name.text, self.cost_of(cost_tok,
                                                          f'node {quoted(name.text)}')))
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
            nodes.append(NodeDecl(name.text, self.cost_of(cost_tok,
                                                          f'node {quoted(name.text)}')))
            extra += 1
        if extra:
            self.error(count_tok, f'the header declares {declared} nodes but '
                                  f'{declared + extra} are listed; set the count to '
                                  f'{declared + extra}')
        return nodes

    def parse_arcs(self, nodes: list[NodeDecl]
                   ) -> tuple[list[ArcDecl], list[int], list[int]]:
        """Arcs to the end of the file: a header, then its children, for each. Also the
        number of each arc's first word, and the arcs in the legacy 4-field form."""
        node_names = {n.name for n in nodes}
        arcs: list[ArcDecl] = []
        first_words: list[int] = []
        legacy: list[int] = []
        legacy_lines: list[int] = []
        while not self.at_end():
            start = self.pos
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
            if lower_tok is None:
                legacy.append(len(arcs))
            first_words.append(start)
            arcs.append(ArcDecl(name.text, parent.text, cost, lower,
                                tuple(c.text for c in children)))
        if legacy_lines:
            self.report_legacy_headers(legacy_lines, arcs, first_words)
        return arcs, first_words, legacy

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

    def report_legacy_headers(self, legacy_lines: list[int], arcs: list[ArcDecl],
                              first_words: list[int]) -> None:
        """One error for every 4-field header, with the fix for the first."""
        shown = ', '.join(str(n) for n in legacy_lines[:8])
        more = '' if len(legacy_lines) <= 8 else f' and {len(legacy_lines) - 8} more'
        self.error(self.tokens[0] if not arcs else self.tokens[first_words[0]],
                   f'{len(legacy_lines)} hyper-arc header(s) have 4 fields (the legacy '
                   'format without the LOWER column) at line(s) '
                   f'{shown}{more}; add " -" after the cost on each, e.g. '
                   f'"{arcs[0].name} {len(arcs[0].children)} {arcs[0].parent} '
                   f'{self.tokens[first_words[0] + ARC_COST].text} -"')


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

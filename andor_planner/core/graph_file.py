"""Reading one AND/OR graph file: tokens, grammar, and the checks that need only that file.

The grammar is the reference's (whitespace-separated tokens, line breaks carry no meaning)::

    header  := GRAPH_NAME NUM_NODES ROOT_NAME
    node    := NODE_NAME COST                                   (NUM_NODES times)
    arc     := ARC_NAME NUM_CHILDREN PARENT COST LOWER CHILD{NUM_CHILDREN}   (to end of file)

Extensions: ``#`` comments, blank lines. Line shapes are used only to explain a broken file
well (a count that does not match what is listed, the legacy 4-field arc header); a file that
follows the grammar parses the same whatever its line breaks.

Two readers give the same description: a fast one for a file laid out one record per line
(what every tool writes), and the general parser for anything else, which also explains
every problem. Words are numbered in file order (the header's are 0, 1 and 2; node k's name
is word 3 + 2k and its cost the next one); a word's line and column are worked out from its
number only when a message needs them.
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from itertools import accumulate, chain, islice, repeat
from operator import add, itemgetter
import re
from typing import Callable, Iterator, NamedTuple, Optional, TypeVar, Union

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
#: A comment: from '#' to the end of its line (only '\n' ends a line, see `tokenize`).
_COMMENT = re.compile(r'#[^\n]*')

#: Longest number (cost or count) a file may hold, and the largest decimal exponent. Beyond
#: them a number is out of range: Python refuses to convert ints of more than 4300 digits,
#: and expanding a cost such as 1e999999999 exactly would take hours.
MAX_NUMBER_LENGTH = 30
MAX_EXPONENT = 30

#: Word numbers: the header's words, a node's first word, and the fields of an arc header
#: counted from the arc's name (LOWER is absent in the legacy 4-field header).
HEADER_NAME, HEADER_COUNT, HEADER_ROOT = 0, 1, 2
FIRST_NODE_WORD = 3
ARC_NAME, ARC_COUNT, ARC_PARENT, ARC_COST, ARC_LOWER = range(5)


class Token(NamedTuple):
    """One whitespace-separated word of a file, with its 1-based position."""

    text: str
    line: int
    column: int


class NodeDecl(NamedTuple):
    """One node line: its name and own cost."""

    name: str
    cost: Cost


class ArcDecl(NamedTuple):
    """One hyper-arc: its header's fields and its children's names."""

    name: str
    parent: str
    cost: Cost
    lower: Optional[str]
    children: tuple[str, ...]


class WordPlaces:
    """Line and column of a file's words by number, worked out on first use and only as
    far into the file as asked (a file without problems never needs one).

    The same rules as `tokenize`: only '\\n' ends a line, '#' starts a comment, words are
    separated by whitespace, columns are 1-based."""

    def __init__(self, text: str):
        self._text = text
        self._first_word: list[int] = []   # per line scanned: the number of its first word
        self._line_start: list[int] = []   # per line scanned: the offset of its first char
        self._words = 0                      # words on the lines scanned
        self._next = 0                       # offset of the first line not scanned

    #: Lines are scanned in blocks of about this many characters (a block ends at a line
    #: end): a small file at once, a large one only as far as the words asked for.
    BLOCK = 16384

    def _scan_block(self) -> None:
        text = self._text
        end = text.find('\n', self._next + self.BLOCK)
        stop = len(text) if end < 0 else end
        block = text[self._next:stop]
        lines = block.split('\n')
        if '#' in block:
            words = map(str.split, _COMMENT.sub('', block).split('\n'))
        else:
            words = map(str.split, lines)
        first = list(accumulate(map(len, words), initial=self._words))
        self._words = first.pop()
        self._first_word += first
        # A line starts after the lines before it and their line ends.
        self._line_start += map(add, accumulate(map(len, lines), initial=self._next),
                                range(len(lines)))
        self._next = stop + 1

    def _line(self, index: int) -> tuple[int, str]:
        """(0-based line number, its text without comment) of the line holding word index."""
        while self._words <= index and self._next <= len(self._text):
            self._scan_block()
        # The last line starting at or before the word: blank lines before it start with
        # the same word number, and come first.
        at = bisect_right(self._first_word, index) - 1
        start = self._line_start[at]
        end = self._text.find('\n', start)
        return at, _uncommented(self._text[start:end if end >= 0 else len(self._text)])

    def token(self, index: int) -> Token:
        """The word numbered `index`, with its line and column."""
        at, line = self._line(index)
        column = 0
        for n, word in enumerate(line.split(), start=self._first_word[at]):
            column = line.index(word, column)
            if n == index:
                return Token(word, at + 1, column + 1)
            column += len(word)
        raise IndexError(index)


def _uncommented(line: str) -> str:
    hash_at = line.find('#')
    return line if hash_at < 0 else line[:hash_at]


@dataclass(slots=True, eq=False)
class IndexedGraph:
    """One clean file's graph by place: node k is the k-th node line, arc i the i-th arc.

    Worked out once per file by the checks, and used by the loader for every instance of
    the file (a lower graph named by 10 000 arcs is indexed once). Numbers of nodes and of
    arcs are each one int object per place, shared by every list here."""

    node_index: dict[str, int]          # node name -> place
    arc_index: dict[str, int]           # arc name -> place
    root: int
    parents: list[int]                  # per arc
    children: list[tuple[int, ...]]     # per arc
    producers: list[tuple[int, ...]]    # per node: the arcs that have it as parent
    users: list[tuple[int, ...]]        # per node: the arcs that have it as a child
    bottom_up: list[int]                # every node, each after its producers' children


@dataclass(slots=True, eq=False)
class GraphDescription:
    """What one file says, checked on its own (lower graphs are resolved by the loader).

    Kept by columns, one list per field in file order, not as a record per node and arc:
    a 10 000-leg table has 80 000 of them, and the loader reads each once. `nodes` and
    `arcs` give them as records for readers that want those."""

    path: str
    name: str
    root: str
    node_names: list[str]
    node_costs: list[Cost]
    arc_names: list[str]
    arc_parents: list[str]
    arc_costs: list[Cost]
    arc_lowers: list[Optional[str]]
    arc_children: list[tuple[str, ...]]
    #: token(word number) -> the word with its line and column
    token: Callable[[int], Token]
    #: per arc, the number of its name's word; None: one record per line, worked out from
    #: the children (`arc_word`)
    arc_first_word: Optional[list[int]] = None
    #: arcs written in the legacy 4-field form (no LOWER word)
    legacy_arcs: frozenset[int] = frozenset()
    #: set by `check_description` when the file has no error
    indexed: Optional[IndexedGraph] = None

    @property
    def nodes(self) -> tuple[NodeDecl, ...]:
        """The node lines as records, in file order."""
        return tuple(map(NodeDecl, self.node_names, self.node_costs))

    @property
    def arcs(self) -> tuple[ArcDecl, ...]:
        """The hyper-arcs as records, in file order."""
        return tuple(map(ArcDecl, self.arc_names, self.arc_parents, self.arc_costs,
                         self.arc_lowers, self.arc_children))

    def arc_word(self, arc: int, field: int = ARC_NAME) -> int:
        """The number of a word of an arc's header (ARC_NAME ... ARC_LOWER)."""
        if self.arc_first_word is None:
            # One record per line: the arcs follow the nodes, each 5 words and its children.
            first = FIRST_NODE_WORD + 2 * len(self.node_names)
            self.arc_first_word = list(accumulate(
                (5 + len(c) for c in self.arc_children[:-1]), initial=first))
        return self.arc_first_word[arc] + field

    def child_word(self, arc: int, k: int) -> int:
        """The number of the word naming an arc's k-th child."""
        fields = 4 if arc in self.legacy_arcs else 5
        return self.arc_word(arc) + fields + k

    def arc_token(self, arc: int, field: int = ARC_NAME) -> Token:
        """A word of an arc's header with its line and column."""
        return self.token(self.arc_word(arc, field))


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
        text_read = _COMMENT.sub('', text)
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
    desc = _read_one_record_per_line(text, path)
    problems: list[Problem] = []
    if desc is None:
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

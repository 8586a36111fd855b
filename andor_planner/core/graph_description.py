"""What one graph file says: its words by number, and the description both readers give.

Words are numbered in file order (the header's are 0, 1 and 2; node k's name is word 3 + 2k
and its cost the next one); a word's line and column are worked out from its number only when
a message needs them (`WordPlaces`). The description is kept by columns (`GraphDescription`);
a file without errors also gets its graph by place (`IndexedGraph`) for the loader.
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from fractions import Fraction
from itertools import accumulate
from operator import add
import re
from typing import Callable, NamedTuple, Optional, Union

Cost = Union[int, Fraction]

#: A comment: from '#' to the end of its line (only '\n' ends a line, see
#: `graph_readers.tokenize`).
COMMENT = re.compile(r'#[^\n]*')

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

    The same rules as `graph_readers.tokenize`: only '\\n' ends a line, '#' starts a
    comment, words are separated by whitespace, columns are 1-based."""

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
            words = map(str.split, COMMENT.sub('', block).split('\n'))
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
    #: set by `graph_checks.check_description` when the file has no error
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

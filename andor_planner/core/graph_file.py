"""Reading one AND/OR graph file: tokens, grammar, and the checks that need only that file.

The grammar is the reference's (whitespace-separated tokens, line breaks carry no meaning)::

    header  := GRAPH_NAME NUM_NODES ROOT_NAME
    node    := NODE_NAME COST                                   (NUM_NODES times)
    arc     := ARC_NAME NUM_CHILDREN PARENT COST LOWER CHILD{NUM_CHILDREN}   (to end of file)

Extensions: ``#`` comments, blank lines. Line shapes are used only to explain a broken file
well (a count that does not match what is listed, the legacy 4-field arc header); a file that
follows the grammar parses the same whatever its line breaks.

Two readers give the same description (`graph_readers`: a fast one for a file laid out one
record per line, and the general parser for anything else, which also explains every
problem); `graph_checks` then checks what the file says on its own. The description's
records (`GraphDescription`, words by number) are in `graph_description`; this module is the
entry point, and names them all for the callers.
"""
from __future__ import annotations

from typing import Optional

from .file_access import FileRefused, read_regular_file
from .graph_checks import check_description, MAX_NODES_SHARED_CHECK, producers_by_parent
from .graph_description import (ARC_COST, ARC_COUNT, ARC_LOWER, ARC_NAME, ARC_PARENT, ArcDecl,
                                Cost, FIRST_NODE_WORD, GraphDescription, HEADER_COUNT,
                                HEADER_NAME, HEADER_ROOT, IndexedGraph, NodeDecl, Token,
                                WordPlaces)
from .graph_readers import (_not_a_graph_file, _Parser, _read_one_record_per_line,
                            MAX_EXPONENT, MAX_NUMBER_LENGTH, parse_count, parse_cost, tokenize)
from .problems import ERROR, Problem

__all__ = [
    'ARC_COST', 'ARC_COUNT', 'ARC_LOWER', 'ARC_NAME', 'ARC_PARENT', 'ArcDecl',
    'check_description', 'Cost', 'FIRST_NODE_WORD', 'GraphDescription', 'HEADER_COUNT',
    'HEADER_NAME', 'HEADER_ROOT', 'IndexedGraph', 'MAX_EXPONENT', 'MAX_FILE_BYTES',
    'MAX_NODES_SHARED_CHECK', 'MAX_NUMBER_LENGTH', 'NodeDecl', 'parse_count', 'parse_cost',
    'parse_graph_text', 'producers_by_parent', 'read_graph_file', 'Token', 'tokenize',
    'WordPlaces',
]

#: Files above this size are refused before reading (a graph of 1000 table legs is 60 KiB).
MAX_FILE_BYTES = 16 * 1024 * 1024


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

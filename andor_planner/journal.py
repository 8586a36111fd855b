"""The journal: every accepted report, undo and reset, one JSON line each, on disk.

The first line names the graph (content hash of every file) and the options that change
what a report means. A journal for another graph or other options is never replayed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
import time
from typing import Optional

from .problems import JournalError

SCHEMA_JOURNAL = 'andor_planner/journal/1'


@dataclass(frozen=True, slots=True)
class JournalHeader:
    graph_hash: str
    graph: str
    auto_solve_parents: bool
    lower_leaves: str
    #: Where the graph was loaded from: a hint for `andor replay`, not part of identity.
    graph_file: str = field(default='', compare=False)

    def as_dict(self) -> dict:
        return {'schema': SCHEMA_JOURNAL, 'graph': self.graph, 'graph_hash': self.graph_hash,
                'graph_file': self.graph_file,
                'options': {'auto_solve_parents': self.auto_solve_parents,
                            'lower_leaves': self.lower_leaves}}

    @classmethod
    def from_dict(cls, data: object) -> Optional['JournalHeader']:
        if not isinstance(data, dict) or data.get('schema') != SCHEMA_JOURNAL:
            return None
        options = data.get('options')
        if not isinstance(options, dict):
            return None
        return cls(str(data.get('graph_hash')), str(data.get('graph')),
                   options.get('auto_solve_parents') is True,
                   str(options.get('lower_leaves')), str(data.get('graph_file') or ''))


@dataclass(frozen=True, slots=True)
class JournalContents:
    """What reading a journal found: its header, entries, and anything to tell the user."""

    header: Optional[JournalHeader]
    entries: tuple[dict, ...]
    warnings: tuple[str, ...]
    torn_at: Optional[int]        # byte offset of a torn last line (to truncate)


def read_journal(path: str) -> JournalContents:
    """Read a journal; a torn last line is dropped with a warning. Raises JournalError
    when the file cannot be read or is damaged before its last line."""
    try:
        with open(path, 'rb') as stream:
            data = stream.read()
    except FileNotFoundError:
        return JournalContents(None, (), (), None)
    except OSError as err:
        raise JournalError(f'cannot read journal {path}: {err.strerror}') from None
    warnings: list[str] = []
    entries: list[dict] = []
    header: Optional[JournalHeader] = None
    torn_at = None
    offset = 0
    lines = data.split(b'\n')
    filled = [i for i, raw in enumerate(lines) if raw.strip()]
    last_filled = filled[-1] if filled else -1
    for index, raw in enumerate(lines):
        start = offset
        offset += len(raw) + 1
        if not raw.strip():
            continue
        try:
            value = json.loads(raw.decode('utf-8'))
            if not isinstance(value, dict):
                raise ValueError('not an object')
        except ValueError:
            if index == last_filled:
                warnings.append(f'{path}:{index + 1}: dropped a torn last line (the planner '
                                'was stopped while writing it)')
                torn_at = start
                break
            raise JournalError(f'{path}:{index + 1}: damaged journal line; the journal '
                               'cannot be replayed') from None
        number = index + 1
        if header is None:
            header = JournalHeader.from_dict(value)
            if header is None:
                raise JournalError(f'{path}:{number}: not an andor_planner journal (no '
                                   f'"{SCHEMA_JOURNAL}" header)')
            continue
        entries.append(value)
    return JournalContents(header, tuple(entries), tuple(warnings), torn_at)


def move_aside(path: str, why: str) -> str:
    """Rename a journal that must not be replayed; return the new name."""
    stamp = time.strftime('%Y%m%d-%H%M%S')
    target = f'{path}.{why}-{stamp}'
    n = 1
    while os.path.exists(target):
        n += 1
        target = f'{path}.{why}-{stamp}-{n}'
    os.replace(path, target)
    return target


class JournalWriter:
    """Appends entries, each flushed and fsynced before `append` returns."""

    def __init__(self, path: str, header: JournalHeader, *, truncate_at: Optional[int] = None,
                 fresh: bool = False):
        self.path = path
        try:
            folder = os.path.dirname(os.path.abspath(path))
            os.makedirs(folder, exist_ok=True)
            if fresh or not os.path.exists(path):
                self._stream = open(path, 'wb')
                self._write(header.as_dict())
            else:
                self._stream = open(path, 'r+b')
                if truncate_at is not None:
                    self._stream.truncate(truncate_at)
                self._stream.seek(0, os.SEEK_END)
                # A last line without its newline would glue to the next entry.
                if self._stream.tell():
                    self._stream.seek(-1, os.SEEK_END)
                    if self._stream.read(1) != b'\n':
                        self._stream.write(b'\n')
        except OSError as err:
            raise JournalError(f'cannot write journal {path}: {err.strerror}') from None

    def _write(self, entry: dict) -> None:
        self._stream.write(json.dumps(entry, separators=(',', ':')).encode() + b'\n')
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def append(self, entry: dict) -> None:
        try:
            self._write(entry)
        except (OSError, ValueError) as err:
            raise JournalError(f'cannot write journal {self.path}: '
                               f'{getattr(err, "strerror", None) or err}') from None

    def close(self) -> None:
        try:
            self._stream.close()
        except OSError:  # pragma: no cover - closing after a failed write
            pass

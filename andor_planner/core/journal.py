"""The journal: every accepted report, undo and reset, one JSON line each, on disk.

The first line names the graph (content hash of every file) and the options that change
what a report means. A journal for another graph or other options is never replayed.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import errno
import json
import os
import stat
import time
from typing import Optional

from .problems import JournalError

SCHEMA_JOURNAL = 'andor_planner/journal/1'


class JournalDamaged(JournalError):
    """The file is not an andor_planner journal, or is damaged before its last line: it
    cannot be replayed, and is moved aside."""


@dataclass(frozen=True, slots=True)
class JournalHeader:
    graph_hash: str
    graph: str
    auto_solve_parents: bool
    lower_leaves: str
    #: Where the graph was loaded from: a hint for `andor replay`, not part of identity.
    graph_file: str = field(default='', compare=False)
    failures_to_block: int = 1

    def as_dict(self) -> dict:
        return {'schema': SCHEMA_JOURNAL, 'graph': self.graph, 'graph_hash': self.graph_hash,
                'graph_file': self.graph_file,
                'options': {'auto_solve_parents': self.auto_solve_parents,
                            'lower_leaves': self.lower_leaves,
                            'failures_to_block': self.failures_to_block}}

    @classmethod
    def from_dict(cls, data: object) -> Optional['JournalHeader']:
        if not isinstance(data, dict) or data.get('schema') != SCHEMA_JOURNAL:
            return None
        options = data.get('options')
        if not isinstance(options, dict):
            return None
        failures = options.get('failures_to_block', 1)
        return cls(str(data.get('graph_hash')), str(data.get('graph')),
                   options.get('auto_solve_parents') is True,
                   str(options.get('lower_leaves')), str(data.get('graph_file') or ''),
                   failures if isinstance(failures, int) and failures >= 1 else 1)


@dataclass(frozen=True, slots=True)
class JournalContents:
    """What reading a journal found: its header, entries, and anything to tell the user."""

    header: Optional[JournalHeader]
    entries: tuple[dict, ...]
    warnings: tuple[str, ...]
    torn_at: Optional[int]        # byte offset of a torn last line (to truncate)


def read_journal(path: str) -> JournalContents:
    """Read a journal; a torn last line is dropped with a warning. Raises JournalDamaged
    when the file is damaged before its last line or is no journal, JournalError when it
    cannot be read (or is not a regular file: a directory is not renamed, a device or a
    pipe not read without end)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise JournalError(f'journal {path} is not a regular file')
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
            raise JournalDamaged(f'{path}:{index + 1}: damaged journal line; the journal '
                                 'cannot be replayed') from None
        number = index + 1
        if header is None:
            header = JournalHeader.from_dict(value)
            if header is None:
                raise JournalDamaged(f'{path}:{number}: not an andor_planner journal (no '
                                     f'"{SCHEMA_JOURNAL}" header)')
            continue
        entries.append(value)
    return JournalContents(header, tuple(entries), tuple(warnings), torn_at)


def move_aside(path: str, why: str) -> str:
    """Rename a journal that must not be replayed; return the new name. Raises JournalError
    when it cannot be renamed (then it must not be overwritten either)."""
    stamp = time.strftime('%Y%m%d-%H%M%S')
    target = f'{path}.{why}-{stamp}'
    n = 1
    while os.path.exists(target):
        n += 1
        target = f'{path}.{why}-{stamp}-{n}'
    try:
        os.replace(path, target)
    except OSError as err:
        raise JournalError(f'cannot move journal {path} aside (it must not be replayed): '
                           f'{err.strerror}') from None
    return target


class JournalWriter:
    """Appends entries, each written and fsynced before `append` returns.

    Unbuffered on purpose: a write that fails leaves nothing in a buffer that a later flush
    could still put in the file, and the file can be cut back to the last whole entry.
    """

    def __init__(self, path: str, header: JournalHeader, *, truncate_at: Optional[int] = None,
                 fresh: bool = False):
        self.path = path
        self._fd: Optional[int] = None
        try:
            folder = os.path.dirname(os.path.abspath(path))
            os.makedirs(folder, exist_ok=True)
            if fresh or not os.path.exists(path):
                self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                self._end = 0
                self._write(_line(header.as_dict()))
                _sync_folder(folder)
            else:
                self._fd = os.open(path, os.O_RDWR)
                if truncate_at is not None:
                    os.ftruncate(self._fd, truncate_at)
                self._end = os.lseek(self._fd, 0, os.SEEK_END)
                # A last line without its newline would glue to the next entry.
                if self._end and os.pread(self._fd, 1, self._end - 1) != b'\n':
                    self._write(b'\n')
        except OSError as err:
            self.close()
            raise JournalError(f'cannot write journal {path}: {err.strerror}') from None

    def _write(self, data: bytes, sync: bool = True) -> None:
        view = memoryview(data)
        while view:
            written = os.pwrite(self._fd, view, self._end)
            self._end += written
            view = view[written:]
        if sync:
            os.fsync(self._fd)

    @property
    def end(self) -> int:
        """Offset after the last entry written."""
        return self._end

    def append(self, entry: dict, sync: bool = True) -> None:
        """Write one entry and (unless `sync` is false: then `sync()` must follow) fsync it.
        On failure (disk full, file too large, I/O error) the file is cut back to the last
        whole entry where possible, so an entry the caller was told failed is not replayed
        later. Raises JournalError."""
        start = self._end
        try:
            self._check_open()
            self._write(_line(entry), sync)
        except OSError as err:
            self.cut_back(start)
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    def sync(self) -> None:
        """fsync what `append(..., sync=False)` wrote; raises JournalError."""
        try:
            self._check_open()
            os.fsync(self._fd)
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    def cut_back(self, offset: int) -> None:
        """Drop everything after `offset` (entries whose writing failed or that are taken
        back); best effort: a torn last line is dropped on replay anyway."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, offset)
            os.fsync(self._fd)
        self._end = min(self._end, offset)

    def _check_open(self) -> None:
        if self._fd is None:
            raise OSError(errno.EBADF, 'the journal is closed')

    def close(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None


def _line(entry: dict) -> bytes:
    return json.dumps(entry, separators=(',', ':')).encode() + b'\n'


def _sync_folder(folder: str) -> None:
    """Make a new file's directory entry durable (a journal that vanishes on power loss
    would lose everything in it)."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)

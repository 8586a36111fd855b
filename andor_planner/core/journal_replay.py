"""Reading a journal back, and replaying it: what a journal holds (`JournalContents`, with the
one check of whether it can be replayed for a run), and applying its entries to a planner
through the same calls as live reports."""
from __future__ import annotations

from dataclasses import dataclass
import json
import os
from typing import Callable, Optional

from .file_access import FileRefused, open_regular
from .journal_codec import (AvailabilityEntry, decode_entry, decode_header, Entry,
                            FailureEntry, GraphEntry, GraphRef, JournalDamaged, JournalHeader,
                            PlannerOptions, ReportEntry, ResetEntry, UndoEntry, UnreadableEntry)
from .planner import Planner
from .problems import JournalError, quoted
from .reports import MAX_JSON_NESTING, nesting_exceeds

#: A journal above this size is not replayed (at about 50 bytes and 0.2 ms an entry, this
#: is hours of start-up). Resets start new segments, so only a run without one gets here.
MAX_JOURNAL_BYTES = 256 * 1024 * 1024
#: No line of ours is longer (the header holds the agents file's assignments).
MAX_LINE_BYTES = 4 * 1024 * 1024


# ---------------------------------------------------------------------------------------
# reading
@dataclass(frozen=True, slots=True)
class JournalContents:
    """What reading a journal found: its header, entries, and anything to tell the user."""

    header: Optional[JournalHeader]
    entries: tuple[Entry, ...]
    warnings: tuple[str, ...]
    torn_at: Optional[int]        # byte offset of a torn last line (to truncate)

    @property
    def graph(self) -> Optional[GraphRef]:
        """The graph the run is on: the last switch's, else the header's."""
        for entry in reversed(self.entries):
            if isinstance(entry, GraphEntry):
                return entry.graph
        return None if self.header is None else self.header.graph

    @property
    def run_entries(self) -> tuple[Entry, ...]:
        """The entries to replay: those after the last graph switch (a switch starts the
        run over)."""
        for index in range(len(self.entries) - 1, -1, -1):
            if isinstance(self.entries[index], GraphEntry):
                return self.entries[index + 1:]
        return self.entries

    @property
    def run_first_revision(self) -> int:
        """The revision the replayed run starts from: the segment's, plus one for each
        entry up to the last graph switch (each entry was one revision)."""
        first = 1 if self.header is None else self.header.first_revision
        for index in range(len(self.entries) - 1, -1, -1):
            if isinstance(self.entries[index], GraphEntry):
                return first + index + 1
        return first

    @property
    def run_unavailable(self) -> dict[str, str]:
        """The agents away when the replayed run starts: the segment's, changed by the
        availability entries before the last graph switch (those after it are replayed;
        availability outlives a switch)."""
        away = {} if self.header is None else dict(self.header.unavailable)
        last_switch = max((i for i, e in enumerate(self.entries) if isinstance(e, GraphEntry)),
                          default=-1)
        for entry in self.entries[:last_switch + 1]:
            if isinstance(entry, AvailabilityEntry):
                if entry.available:
                    away.pop(entry.agent, None)
                else:
                    away[entry.agent] = entry.reason
        return away

    def mismatch(self, graph: GraphRef, options: PlannerOptions) -> Optional[str]:
        """Why this journal cannot be replayed on `graph` with `options`, or None: the one
        compatibility check, used by a session's resume and by ``andor replay``."""
        if self.header is None:
            return 'is empty'
        current = self.graph
        if current.hash != graph.hash:
            return (f'was written for another graph or other options (graph '
                    f'{quoted(current.name)}, hash {current.hash[:12]}; this one is '
                    f'{quoted(graph.name)}, hash {graph.hash[:12]})')
        if self.header.options != options:
            return (f'was written for another graph or other options ({self.header.options}; '
                    f'this run has {options})')
        return None


def read_journal(path: str) -> JournalContents:
    """Read a journal without taking it (``andor replay``, tests); a missing file reads as
    empty. Raises JournalDamaged when it cannot be replayed, JournalError when it cannot
    be read (or is not a regular file: a directory is not renamed, a device or a pipe not
    read without end)."""
    try:
        descriptor = open_regular(path, limit=MAX_JOURNAL_BYTES)
    except FileNotFoundError:
        return JournalContents(None, (), (), None)
    except FileRefused as err:
        raise JournalError(f'journal {path}: {err}') from None
    except OSError as err:
        raise JournalError(f'cannot read journal {path}: {err.strerror}') from None
    try:
        return parse_journal(descriptor, path)
    finally:
        os.close(descriptor)


def parse_journal(descriptor: int, path: str) -> JournalContents:
    """Read the journal open at `descriptor` from its start. A torn last line is dropped
    with a warning; anything else that cannot be read raises JournalDamaged. Bounded: the
    size and each line's length are checked before anything is decoded, and each line's
    nesting before it is parsed."""
    try:
        size = os.fstat(descriptor).st_size
        if size > MAX_JOURNAL_BYTES:
            raise JournalError(f'journal {path} is {size} bytes, above the limit of '
                               f'{MAX_JOURNAL_BYTES} bytes that a start-up replays; keep it, '
                               'and start the run on another journal file')
        with os.fdopen(os.dup(descriptor), 'rb') as stream:
            stream.seek(0)
            return _parse_lines(stream, path)
    except OSError as err:
        raise JournalError(f'cannot read journal {path}: {err.strerror}') from None


def _parse_lines(stream, path: str) -> JournalContents:
    header: Optional[JournalHeader] = None
    entries: list[Entry] = []
    unreadable: Optional[tuple[int, int]] = None     # (line number, offset) of a bad line
    offset = 0
    number = 0
    while True:
        raw = stream.readline(MAX_LINE_BYTES + 1)
        if not raw:
            break
        start, number = offset, number + 1
        offset += len(raw)
        too_long = len(raw) > MAX_LINE_BYTES
        while too_long and not raw.endswith(b'\n'):
            raw = stream.readline(1 << 16)        # the rest of the line, unread
            if not raw:
                break
            offset += len(raw)
        if not too_long and not raw.strip():
            continue
        where = f'{path}:{number}'
        if unreadable is not None:
            raise JournalDamaged(f'{path}:{unreadable[0]}: damaged journal line; the journal '
                                 'cannot be replayed')
        if too_long:
            raise JournalDamaged(f'{where}: a line of more than {MAX_LINE_BYTES} bytes; the '
                                 'journal cannot be replayed')
        value, text, deep = _parse_line(raw)
        if deep:
            # None of our lines nests more than three levels, not even a torn one.
            raise JournalDamaged(f'{where}: a line nested more than {MAX_JSON_NESTING} '
                                 'levels deep; the journal cannot be replayed')
        if header is None:
            if value is None:
                raise JournalDamaged(f'{where}: not an andor_planner journal (its first line '
                                     'is not JSON)', 'not-a-journal')
            header = decode_header(value, where)
            continue
        if value is None:
            unreadable = (number, start)           # torn, if it is the last line
            continue
        entries.append(decode_entry(value, number, text))
    if header is None and offset:
        raise JournalDamaged(f'{path}: not an andor_planner journal (it holds only blank '
                             'lines)', 'not-a-journal')
    warnings = ()
    torn_at = None
    if unreadable is not None:
        warnings = (f'{path}:{unreadable[0]}: dropped a torn last line (the planner was '
                    'stopped while writing it)',)
        torn_at = unreadable[1]
    return JournalContents(header, tuple(entries), warnings, torn_at)


def _parse_line(raw: bytes) -> tuple[Optional[dict], str, bool]:
    """(the line's JSON object or None, its text, whether it nests too deeply)."""
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError:
        return None, '', False
    if nesting_exceeds(text):
        return None, text, True
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return None, text, False
    return (value if isinstance(value, dict) else None), text, False


# ---------------------------------------------------------------------------------------
# replay
def replay(planner: Planner, entries, log: Callable[[str], None]) -> int:
    """Apply entries through the same calls as live reports; return how many. Pass
    `JournalContents.run_entries`: a graph switch cannot be applied to a planner (it
    starts the run over on another graph) and is skipped here."""
    applied = 0
    for entry in entries:
        if isinstance(entry, ReportEntry):
            agent = entry.agent
            if agent is not None and agent not in planner.agents.agents:
                # Who did it is a record, not part of the state: an agent that left the
                # agents file since must not make the state diverge from what was accepted.
                log(f'journal line {entry.line}: agent {quoted(agent)} is no longer known; '
                    'the report is replayed without it')
                agent = None
            outcome = planner.report(entry.kind, entry.name, entry.graph, agent)
            if not outcome.accepted:
                log(f'journal line {entry.line}: {entry.kind} {quoted(entry.name)} was not '
                    f'accepted on replay ({outcome.reason}); skipped')
                continue
        elif isinstance(entry, FailureEntry):
            agent = entry.agent if entry.agent in planner.agents.agents else None
            outcome = planner.report_failure(entry.name, entry.graph, agent, entry.reason)
            if not outcome.accepted:
                log(f'journal line {entry.line}: the failure of {quoted(entry.name)} was not '
                    f'accepted on replay ({outcome.reason}); skipped')
                continue
        elif isinstance(entry, AvailabilityEntry):
            outcome = planner.set_availability(entry.agent, entry.available, entry.reason)
            if not outcome.accepted:
                log(f'journal line {entry.line}: agent {quoted(entry.agent)} is no longer '
                    'known; its availability is not replayed')
                continue
        elif isinstance(entry, UndoEntry):
            planner.undo()
        elif isinstance(entry, ResetEntry):
            planner.reset()
        elif isinstance(entry, UnreadableEntry):
            log(f'journal line {entry.line}: {entry.text} {entry.why}; skipped')
            continue
        else:
            log(f'journal line {entry.line}: a switch to graph {quoted(entry.graph.name)} '
                'is not replayed here; skipped')
            continue
        applied += 1
    return applied

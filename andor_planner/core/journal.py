"""The journal: every accepted report, undo, reset and graph switch, one JSON line each.

This module owns the whole format: the typed header and entries and their JSON (both
directions), reading a journal back, the one check of whether a journal can be replayed for
a run (`JournalContents.mismatch`), replaying it, and the file on disk (locked for one
planner, appended to, started anew at a reset).

Format version 2 (``andor_planner/journal/2``), one JSON object per line. Line 1 is the
header: the graph this segment runs on (header name, content hash of every file, top file),
the options that change what a report means, the agents, the graph the run was started with
(before any run-time switch) and the segment's number::

    {"schema": "andor_planner/journal/2", "graph": "TableAssembly", "graph_hash": "9f2c...",
     "graph_file": "/cell/TableAssembly.txt",
     "options": {"auto_solve_parents": false, "lower_leaves": "auto"},
     "agents": {"default": "robot", "human": "human", "human_suffix": "_human",
                "agents": [], "assign": {}},
     "started_with": {"graph": "TableAssembly", "graph_hash": "9f2c...",
                      "graph_file": "/cell/TableAssembly.txt"},
     "segment": 1}

Then the entries::

    {"op": "report", "kind": "node", "graph": "TableAssembly", "name": "Leg1_T", "agent": null}
    {"op": "undo"}
    {"op": "reset"}
    {"op": "graph", "graph": "Kitchen", "graph_hash": "...", "graph_file": "/cell/K.txt"}

A ``graph`` entry is a run-time switch: the run starts over on that graph. An accepted reset
or switch ends the segment: its entry is the segment's last line, the file is kept as
``<journal>.<n>`` and a new segment with its own header takes the journal's name, so a
start-up replays only the run since the last reset. Version 1 journals (no agents, no
segments) are read, and appended to as they are.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field, replace
import errno
import fcntl
import itertools
import json
import os
import stat
import time
from typing import Callable, Optional, Union

from .agents import AgentConfig
from .file_access import FileRefused, kind_of, open_regular
from .graph import TaskGraph
from .outcomes import excerpt
from .planner import HYPERARC, LOWER_LEAVES_MODES, NODE, Planner
from .problems import JournalError, quoted
from .reports import MAX_JSON_NESTING, nesting_exceeds

SCHEMA_PREFIX = 'andor_planner/journal/'
VERSION = 2
SCHEMA_JOURNAL = f'{SCHEMA_PREFIX}{VERSION}'
#: The format versions this planner reads.
KNOWN_VERSIONS = (1, 2)
#: A journal above this size is not replayed (at about 50 bytes and 0.2 ms an entry, this
#: is hours of start-up). Resets start new segments, so only a run without one gets here.
MAX_JOURNAL_BYTES = 256 * 1024 * 1024
#: No line of ours is longer (the header holds the agents file's assignments).
MAX_LINE_BYTES = 4 * 1024 * 1024


class JournalDamaged(JournalError):
    """The file cannot be replayed: damaged before its last line, not a journal, or a
    journal of a format version this planner does not read. It is moved aside, its name
    then ending in ``.<aside_as>-<time>``."""

    def __init__(self, message: str, aside_as: str = 'damaged'):
        super().__init__(message)
        self.aside_as = aside_as


class JournalLocked(JournalError):
    """Another planner (a node, ``andor simulate``) holds the journal: a second one must
    not append to it."""


# ---------------------------------------------------------------------------------------
# the header
@dataclass(frozen=True, slots=True)
class GraphRef:
    """A graph as the journal names it: its top graph's name and the content hash of all
    its files (which identify it), and the top file (where to load it from again)."""

    name: str
    hash: str
    file: str = field(default='', compare=False)

    @classmethod
    def of(cls, graph: TaskGraph) -> 'GraphRef':
        return cls(graph.top.scope, graph.content_hash, os.path.abspath(graph.path))

    def as_fields(self) -> dict:
        return {'graph': self.name, 'graph_hash': self.hash, 'graph_file': self.file}


@dataclass(frozen=True, slots=True)
class PlannerOptions:
    """The options that change what a report means: a journal is replayed only with the
    options it was written with."""

    auto_solve_parents: bool = False
    lower_leaves: str = 'auto'
    failures_to_block: int = 1

    def __str__(self) -> str:
        return (f'auto_solve_parents {str(self.auto_solve_parents).lower()}, lower_leaves '
                f'{self.lower_leaves}, failures_to_block {self.failures_to_block}')


@dataclass(frozen=True, slots=True)
class JournalHeader:
    """The first line of a journal (of its current segment)."""

    graph: GraphRef
    options: PlannerOptions
    #: The agents of the run; None in a version 1 journal (it did not record them).
    agents: Optional[AgentConfig]
    #: The graph the run was started with, before any run-time switch: a restart with that
    #: graph on its command line resumes on the graph the run had switched to.
    started_with: GraphRef
    segment: int = 1
    version: int = VERSION
    #: The revision of the state the segment starts from, so that a restart goes on
    #: counting where the run was (revisions never go back, across resets and switches).
    first_revision: int = 1
    #: Agents unavailable when the segment started, with the reason: availability is the
    #: cell's state and outlives a reset, so a segment starts with it.
    unavailable: tuple[tuple[str, str], ...] = ()

    # The names of version 1, which readers of the header use.
    @property
    def graph_hash(self) -> str:
        return self.graph.hash

    @property
    def graph_file(self) -> str:
        return self.graph.file

    @property
    def auto_solve_parents(self) -> bool:
        return self.options.auto_solve_parents

    @property
    def lower_leaves(self) -> str:
        return self.options.lower_leaves


def encode_header(header: JournalHeader) -> bytes:
    """The header's line (always written in the current version)."""
    return _line({'schema': SCHEMA_JOURNAL, **header.graph.as_fields(),
                  'options': {'auto_solve_parents': header.options.auto_solve_parents,
                              'lower_leaves': header.options.lower_leaves,
                              'failures_to_block': header.options.failures_to_block},
                  'agents': None if header.agents is None else _agents_record(header.agents),
                  'started_with': header.started_with.as_fields(),
                  'segment': header.segment, 'first_revision': header.first_revision,
                  'unavailable': dict(header.unavailable)})


class _Fault(ValueError):
    """A field of a line that is not what the format says (the message says which)."""


def decode_header(value: object, where: str) -> JournalHeader:
    """The header from the first line's JSON value; raises JournalDamaged saying why it is
    not a header this planner can use."""
    schema = value.get('schema') if isinstance(value, dict) else None
    if not isinstance(schema, str) or not schema.startswith(SCHEMA_PREFIX):
        raise JournalDamaged(f'{where}: not an andor_planner journal (its first line is no '
                             f'"{SCHEMA_PREFIX}<version>" header)', 'not-a-journal')
    number = schema[len(SCHEMA_PREFIX):]
    version = int(number) if number.isdigit() and len(number) <= 6 else None
    if version not in KNOWN_VERSIONS:
        known = ', '.join(f'{SCHEMA_PREFIX}{v}' for v in KNOWN_VERSIONS)
        raise JournalDamaged(f'{where}: a journal of another format version '
                             f'({quoted(schema)}); this planner reads {known}', 'foreign')
    try:
        graph = _graph_ref(value)
        options = _field(value, 'options', dict)
        failures = options.get('failures_to_block', 1)
        if not isinstance(failures, int) or isinstance(failures, bool) or failures < 1:
            raise _Fault('"failures_to_block" must be an integer of at least 1')
        planner_options = PlannerOptions(_field(options, 'auto_solve_parents', bool),
                                         _field(options, 'lower_leaves', str), failures)
        if planner_options.lower_leaves not in LOWER_LEAVES_MODES:
            raise _Fault(f'lower_leaves {quoted(planner_options.lower_leaves)} is not one of '
                         + ', '.join(LOWER_LEAVES_MODES))
        if version == 1:
            return JournalHeader(graph, planner_options, None, graph, 1, 1)
        agents = value.get('agents')
        started = _field(value, 'started_with', dict)
        segment = _field(value, 'segment', int)
        if segment < 1:
            raise _Fault(f'segment {segment} is not a segment number')
        first_revision = value.get('first_revision', 1)
        if not isinstance(first_revision, int) or isinstance(first_revision, bool) or \
                first_revision < 1:
            raise _Fault('"first_revision" must be a positive integer')
        unavailable = value.get('unavailable') or {}
        if not isinstance(unavailable, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in unavailable.items()):
            raise _Fault('"unavailable" must map agent names to reasons')
        return JournalHeader(graph, planner_options,
                             None if agents is None else _agents_config(agents),
                             _graph_ref(started), segment, version, first_revision,
                             tuple(unavailable.items()))
    except _Fault as fault:
        raise JournalDamaged(f'{where}: the journal header is damaged: {fault}') from None


def _field(mapping: dict, key: str, kind: type):
    value = mapping.get(key)
    # bool is an int in Python; a segment number of true is not a number.
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise _Fault(f'"{key}" must be {_KIND_NAMES[kind]}, not '
                     f'{"missing" if value is None else type(value).__name__}')
    return value


_KIND_NAMES = {dict: 'an object', str: 'a string', bool: 'true or false', int: 'an integer',
               list: 'a list'}


def _graph_ref(mapping: dict) -> GraphRef:
    return GraphRef(_field(mapping, 'graph', str), _field(mapping, 'graph_hash', str),
                    _field(mapping, 'graph_file', str))


def _agents_record(config: AgentConfig) -> dict:
    return {'default': config.default, 'human': config.human,
            'human_suffix': config.human_suffix, 'agents': list(config.extra_agents),
            'assign': dict(config.assign)}


def _agents_config(record: object) -> AgentConfig:
    if not isinstance(record, dict):
        raise _Fault('"agents" must be an object')
    human = record.get('human')
    if human is not None and not isinstance(human, str):
        raise _Fault('"agents": "human" must be a string or null')
    extra = _field(record, 'agents', list)
    assign = _field(record, 'assign', dict)
    if not all(isinstance(name, str) for name in extra) or not all(
            isinstance(value, str) for value in assign.values()):
        raise _Fault('"agents": agent names must be strings')
    return AgentConfig(human_suffix=_field(record, 'human_suffix', str), human=human,
                       default=_field(record, 'default', str), extra_agents=tuple(extra),
                       assign=dict(assign))


def agents_difference(recorded: AgentConfig, now: AgentConfig) -> Optional[str]:
    """How the agents of a run differ from the ones its journal recorded, or None."""
    if recorded == now:
        return None

    def names(config: AgentConfig) -> str:
        shown = ', '.join(config.agents[:8])
        return shown + (f' and {len(config.agents) - 8} more' if len(config.agents) > 8
                        else '')
    if recorded.agents != now.agents:
        return f'agents {names(recorded)} then, {names(now)} now'
    return 'the same agents, other assignments'


# ---------------------------------------------------------------------------------------
# entries
@dataclass(frozen=True, slots=True)
class ReportEntry:
    """An accepted report of one item: its kind, name, scope and (optional) agent."""

    kind: str
    name: str
    graph: Optional[str]
    agent: Optional[str] = None
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class FailureEntry:
    """An accepted failure report: the arc that could not be done, by whom, and why."""

    name: str
    graph: Optional[str]
    agent: Optional[str] = None
    reason: str = ''
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class AvailabilityEntry:
    """An agent marked available or unavailable."""

    agent: str
    available: bool
    reason: str = ''
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class UndoEntry:
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class ResetEntry:
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class GraphEntry:
    """A run-time graph switch: the run starts over on `graph`."""

    graph: GraphRef
    line: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class UnreadableEntry:
    """A whole line that is no entry this planner knows (a hand edit, a newer planner's
    entry): skipped on replay, with the reason."""

    text: str        # the start of the line, for the message
    why: str
    line: int = field(default=0, compare=False)


Entry = Union[ReportEntry, FailureEntry, AvailabilityEntry, UndoEntry, ResetEntry,
              GraphEntry, UnreadableEntry]


def encode_entry(entry: Entry) -> bytes:
    """An entry's line."""
    if isinstance(entry, ReportEntry):
        return _line({'op': 'report', 'kind': entry.kind, 'graph': entry.graph,
                      'name': entry.name, 'agent': entry.agent})
    if isinstance(entry, FailureEntry):
        return _line({'op': 'failed', 'graph': entry.graph, 'name': entry.name,
                      'agent': entry.agent, 'reason': entry.reason})
    if isinstance(entry, AvailabilityEntry):
        return _line({'op': 'availability', 'agent': entry.agent,
                      'available': entry.available, 'reason': entry.reason})
    if isinstance(entry, UndoEntry):
        return _line({'op': 'undo'})
    if isinstance(entry, ResetEntry):
        return _line({'op': 'reset'})
    if isinstance(entry, GraphEntry):
        return _line({'op': 'graph', **entry.graph.as_fields()})
    raise TypeError(f'not an entry that is written: {type(entry).__name__}')


def decode_entry(value: dict, line: int, text: str = '') -> Entry:
    """An entry from a line's JSON object. Raises JournalDamaged only for a graph entry
    that cannot be read (what follows it would be replayed on the wrong graph)."""
    op = value.get('op')
    if op == 'report' and value.get('kind') in (NODE, HYPERARC):
        name, graph, agent = (value.get(key) for key in ('name', 'graph', 'agent'))
        # A hand-edited line can hold anything JSON can; the planner takes strings.
        if not isinstance(name, str) or not all(
                part is None or isinstance(part, str) for part in (graph, agent)):
            return UnreadableEntry(excerpt(text), 'has a name, graph or agent that is not a '
                                   'string', line)
        return ReportEntry(value['kind'], name, graph, agent, line)
    if op == 'failed':
        name, graph, agent, reason = (value.get(key) for key in (
            'name', 'graph', 'agent', 'reason'))
        if not isinstance(name, str) or not all(
                part is None or isinstance(part, str) for part in (graph, agent, reason)):
            return UnreadableEntry(excerpt(text), 'is a failure whose name, graph, agent or '
                                   'reason is not a string', line)
        return FailureEntry(name, graph, agent, reason or '', line)
    if op == 'availability':
        agent, available, reason = (value.get(key) for key in (
            'agent', 'available', 'reason'))
        if not isinstance(agent, str) or not isinstance(available, bool) or not (
                reason is None or isinstance(reason, str)):
            return UnreadableEntry(excerpt(text), 'is an availability change of the wrong '
                                   'form', line)
        return AvailabilityEntry(agent, available, reason or '', line)
    if op == 'undo':
        return UndoEntry(line)
    if op == 'reset':
        return ResetEntry(line)
    if op == 'graph':
        try:
            return GraphEntry(_graph_ref(value), line)
        except _Fault as fault:
            raise JournalDamaged(f'journal line {line}: a graph switch that cannot be read '
                                 f'({fault}); what follows it cannot be replayed') from None
    return UnreadableEntry(excerpt(text), 'is an unknown entry', line)


def _line(value: dict) -> bytes:
    return json.dumps(value, separators=(',', ':')).encode() + b'\n'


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


# ---------------------------------------------------------------------------------------
# the file
def move_aside(path: str, why: str) -> str:
    """Rename a journal that must not be replayed; return the new name. Raises JournalError
    when it cannot be renamed (then it must not be overwritten either)."""
    stamp = time.strftime('%Y%m%d-%H%M%S')
    target = f'{path}.{why}-{stamp}'
    n = 1
    while os.path.lexists(target):
        n += 1
        target = f'{path}.{why}-{stamp}-{n}'
    try:
        os.replace(path, target)
    except OSError as err:
        raise JournalError(f'cannot move journal {path} aside (it must not be replayed): '
                           f'{err.strerror}') from None
    return target


#: Opening retries when the journal is renamed between our open and our lock (its holder
#: started a segment, or moved it aside): the lock must be on the file that has the name.
_OPEN_ATTEMPTS = 5
_NO_WRITE = (errno.EACCES, errno.EPERM, errno.EROFS)


class JournalFile:
    """A journal on disk, held by this process from open to `close`.

    The lock is ``flock(LOCK_EX | LOCK_NB)`` on the file itself (any planner, any
    process): a second planner on the same journal gets JournalLocked at once, rather than
    interleaving its entries with ours. It is not a lock against other programs (an
    editor); `andor replay` reads without it. Only a regular file is taken, never through
    a symbolic link (whose target could be any file). Nothing here writes to a file that
    is not ours: `start` writes only into a file it creates (or an empty one), `resume_after`
    only after a header was recognised.

    Writes are unbuffered on purpose: a write that fails leaves nothing in a buffer that a
    later flush could still put in the file, and the file can be cut back to the last whole
    entry.
    """

    def __init__(self, path: str):
        self.path = path
        self._fd: Optional[int] = None
        self._end = 0
        self._write_error: Optional[str] = None
        self._moved = False
        #: Files a killed segment start left, removed on opening (for the log).
        self.removed_staged: tuple[str, ...] = ()
        self._open()

    # -- opening ---------------------------------------------------------------------------
    def _open(self) -> None:
        for _ in range(_OPEN_ATTEMPTS):
            try:
                before = os.lstat(self.path)
            except FileNotFoundError:
                return                       # nothing yet: `start` creates it
            except OSError as err:
                raise JournalError(f'cannot open journal {self.path}: {err.strerror}'
                                   ) from None
            self._check_kind(before.st_mode)
            descriptor = self._open_descriptor()
            if descriptor is None:
                continue
            after = os.fstat(descriptor)
            if not stat.S_ISREG(after.st_mode) or not _same(before, after):
                os.close(descriptor)
                continue
            try:
                _lock(descriptor, self.path)
            except JournalError:
                os.close(descriptor)
                raise
            try:
                now = os.lstat(self.path)
            except OSError:
                now = None
            if now is None or not _same(now, after):
                os.close(descriptor)         # renamed before we had it: open the new one
                continue
            self._fd = descriptor
            if self._write_error is None:
                self.removed_staged = self._remove_staged_leftovers()
            return
        raise JournalError(f'cannot open journal {self.path}: it kept being replaced while '
                           'it was opened')

    def _remove_staged_leftovers(self) -> tuple[str, ...]:
        """Remove the ``<journal>.next-*`` files of planners killed while starting a new
        segment (`start_segment` writes the new file under that name, then renames it).
        Only the planner holding the journal starts segments, and this one holds it now, so
        such a file is nobody's; one whose own lock is still held is left alone all the
        same. Best effort: a file that cannot be removed stays. Returns the names removed."""
        folder = os.path.dirname(os.path.abspath(self.path))
        prefix = os.path.basename(self.path) + '.next-'
        try:
            names = [name for name in os.listdir(folder) if name.startswith(prefix)]
        except OSError:
            return ()
        removed = []
        for name in sorted(names):
            staged = os.path.join(folder, name)
            try:
                descriptor = os.open(staged, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK
                                     | os.O_CLOEXEC)
            except OSError:
                continue                     # a link, or gone: not ours to remove
            try:
                if not stat.S_ISREG(os.fstat(descriptor).st_mode):
                    continue
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
                os.unlink(staged)
                removed.append(staged)
            except OSError:
                continue                     # held (BlockingIOError) or not removable
            finally:
                os.close(descriptor)
        return tuple(removed)

    def _check_kind(self, mode: int) -> None:
        if stat.S_ISLNK(mode):
            raise JournalError(f'journal {self.path} is a symbolic link; a journal is not '
                               'written through a link (its target could be any file): name '
                               'the file itself')
        if not stat.S_ISREG(mode):
            raise JournalError(f'journal {self.path} is not a regular file (it is '
                               f'{kind_of(mode)})')

    def _open_descriptor(self) -> Optional[int]:
        flags = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
        try:
            return os.open(self.path, os.O_RDWR | flags)
        except OSError as err:
            if err.errno in _NO_WRITE:
                # Read-only: replayed, then every change refused (the caller says so).
                self._write_error = f'cannot write journal {self.path}: {err.strerror}'
            elif err.errno == errno.ELOOP:
                raise JournalError(f'journal {self.path} is a symbolic link; name the file '
                                   'itself') from None
            elif err.errno == errno.ENOENT:
                return None
            else:
                raise JournalError(f'cannot open journal {self.path}: {err.strerror}'
                                   ) from None
        try:
            return os.open(self.path, os.O_RDONLY | flags)
        except OSError as err:
            raise JournalError(f'cannot read journal {self.path}: {err.strerror}') from None

    def read(self) -> JournalContents:
        """What the journal holds (empty when there is no file yet); raises JournalDamaged
        when it cannot be replayed, JournalError when it cannot be read."""
        if self._fd is None:
            return JournalContents(None, (), (), None)
        return parse_journal(self._fd, self.path)

    # -- deciding --------------------------------------------------------------------------
    def move_aside(self, why: str) -> str:
        """Rename the journal, untouched (this process still holds it until `start`)."""
        target = move_aside(self.path, why)
        self._moved = True
        return target

    def start(self, header: JournalHeader) -> None:
        """Begin a journal with `header`: in a new file (after `move_aside`, or where there
        was none), or in the empty file that is there. Raises JournalError."""
        try:
            folder = os.path.dirname(os.path.abspath(self.path))
            os.makedirs(folder, exist_ok=True)
            if self._fd is not None and not self._moved and os.fstat(self._fd).st_size == 0:
                if self._write_error:
                    raise JournalError(self._write_error)
                self._end = 0
                self._write(encode_header(header))
                return
            descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                                 | os.O_CLOEXEC, 0o644)
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None
        try:
            _lock(descriptor, self.path)
        except JournalError:
            os.close(descriptor)
            raise
        self._replace_descriptor(descriptor)
        self._write_error = None
        try:
            self._write(encode_header(header))
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None
        _sync_folder(folder)

    def resume_after(self, contents: JournalContents) -> None:
        """Go on after the last whole entry of `contents` (read from this file): a torn
        last line is cut off. Raises JournalError when the journal cannot be written."""
        if self._write_error:
            raise JournalError(self._write_error)
        try:
            if contents.torn_at is not None:
                os.ftruncate(self._fd, contents.torn_at)
            self._end = os.fstat(self._fd).st_size
            # A last line without its newline would glue to the next entry.
            if self._end and os.pread(self._fd, 1, self._end - 1) != b'\n':
                self._write(b'\n')
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    # -- segments --------------------------------------------------------------------------
    def start_segment(self, header: JournalHeader) -> tuple[JournalHeader, str]:
        """Keep the journal as ``<journal>.<n>`` (the first free n from the header's
        segment - 1) and go on in a new file headed by `header` (its segment then n + 1).
        Return the header written and the kept file's name.

        Crash-safe: the name ``<journal>`` always holds a whole journal, the old one (which
        ends with the entry that ended it, so replaying it gives the same state) until the
        new one, written and fsynced, takes its place in one rename. The old file is
        linked to its new name first, so it is never without a name. Raises JournalError
        (then nothing changed: the journal goes on in the old file)."""
        if self._fd is None or self._write_error:
            raise JournalError(self._write_error or 'the journal is closed')
        folder = os.path.dirname(os.path.abspath(self.path))
        staged: Optional[str] = None
        descriptor = None
        archive = None
        linked = False
        try:
            for attempt in itertools.count(1):
                staged = f'{self.path}.next-{os.getpid()}-{attempt}'
                try:
                    descriptor = os.open(staged, os.O_RDWR | os.O_CREAT | os.O_EXCL
                                         | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
                    break
                except FileExistsError:
                    if attempt == 100:
                        raise
            _lock(descriptor, staged)
            number = max(1, header.segment - 1)
            while True:
                archive = f'{self.path}.{number}'
                try:
                    os.link(self.path, archive)
                    linked = True
                    break
                except FileExistsError:
                    # Linked by a planner killed before its rename: that is this file.
                    if os.path.samefile(archive, self.path):
                        break
                    number += 1
            written = replace(header, segment=number + 1)
            line = encode_header(written)
            _write_all(descriptor, line, 0)
            os.fsync(descriptor)
            os.replace(staged, self.path)
            staged = None
            _sync_folder(folder)
        except (OSError, JournalError) as err:
            if descriptor is not None:
                os.close(descriptor)
            with contextlib.suppress(OSError):
                if staged is not None:
                    os.unlink(staged)
                if linked and staged is not None:
                    os.unlink(archive)
            why = err.strerror if isinstance(err, OSError) else str(err)
            raise JournalError(f'cannot start a new segment of journal {self.path}: '
                               f'{why}') from None
        self._replace_descriptor(descriptor)
        self._end = len(line)
        return written, archive

    # -- appending -------------------------------------------------------------------------
    def _replace_descriptor(self, descriptor: int) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._fd = descriptor
        self._end = 0
        self._moved = False

    def _write(self, data: bytes, sync: bool = True) -> None:
        self._end = _write_all(self._fd, data, self._end)
        if sync:
            os.fsync(self._fd)

    @property
    def end(self) -> int:
        """Offset after the last entry written."""
        return self._end

    def append(self, entry: Entry, sync: bool = True) -> None:
        """Write one entry and (unless `sync` is false: then `sync()` must follow) fsync it.
        On failure (disk full, file too large, I/O error) the file is cut back to the last
        whole entry where possible, so an entry the caller was told failed is not replayed
        later. Raises JournalError."""
        start = self._end
        try:
            self._check_writable()
            self._write(encode_entry(entry), sync)
        except OSError as err:
            self.cut_back(start)
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    def sync(self) -> None:
        """fsync what `append(..., sync=False)` wrote; raises JournalError."""
        try:
            self._check_writable()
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

    def _check_writable(self) -> None:
        if self._fd is None:
            raise OSError(errno.EBADF, 'the journal is closed')

    def close(self) -> None:
        """Let go of the file and its lock."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None


def _same(one: os.stat_result, other: os.stat_result) -> bool:
    return (one.st_dev, one.st_ino) == (other.st_dev, other.st_ino)


def _lock(descriptor: int, path: str) -> None:
    """Take the journal open at `descriptor` for this process, or raise JournalLocked
    (the caller closes the descriptor)."""
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise JournalLocked(f'journal {path} is held by another planner (a planner node or '
                            '"andor simulate" has it open); two planners must never write '
                            'one journal: stop the other one, or give this one its own '
                            'journal file') from None
    except OSError as err:
        raise JournalError(f'cannot lock journal {path}: {err.strerror}') from None


def _write_all(descriptor: int, data: bytes, offset: int) -> int:
    view = memoryview(data)
    while view:
        written = os.pwrite(descriptor, view, offset)
        offset += written
        view = view[written:]
    return offset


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

"""The journal's format, both directions: the typed header and entries and their JSON lines.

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

A ``graph`` entry is a run-time switch: the run starts over on that graph. Which entry type
has which ``op`` and which fields is one table, `_FORMS`; encoding and decoding both read it.
Version 1 journals (no agents, no segments) are read as well.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
from typing import Callable, NamedTuple, Optional, Union

from .agents import AgentConfig
from .graph import TaskGraph
from .outcomes import excerpt
from .planner import HYPERARC, LOWER_LEAVES_MODES, NODE
from .problems import JournalError, quoted

SCHEMA_PREFIX = 'andor_planner/journal/'
VERSION = 2
SCHEMA_JOURNAL = f'{SCHEMA_PREFIX}{VERSION}'
#: The format versions this planner reads.
KNOWN_VERSIONS = (1, 2)


class JournalDamaged(JournalError):
    """The file cannot be replayed: damaged before its last line, not a journal, or a
    journal of a format version this planner does not read. It is moved aside, its name
    then ending in ``.<aside_as>-<time>``."""

    def __init__(self, message: str, aside_as: str = 'damaged'):
        super().__init__(message)
        self.aside_as = aside_as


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
    version = _header_version(value, where)
    try:
        graph = _graph_ref(value)
        options = _planner_options(_field(value, 'options', dict))
        if version == 1:
            return JournalHeader(graph, options, None, graph, 1, 1)
        agents = value.get('agents')
        segment = _field(value, 'segment', int)
        if segment < 1:
            raise _Fault(f'segment {segment} is not a segment number')
        return JournalHeader(graph, options,
                             None if agents is None else _agents_config(agents),
                             _graph_ref(_field(value, 'started_with', dict)), segment, version,
                             _first_revision(value), _unavailable(value))
    except _Fault as fault:
        raise JournalDamaged(f'{where}: the journal header is damaged: {fault}') from None


def _header_version(value: object, where: str) -> int:
    """The format version a header line names; raises JournalDamaged for a line that is no
    header, or one of a version this planner does not read."""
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
    return version


def _planner_options(options: dict) -> PlannerOptions:
    failures = options.get('failures_to_block', 1)
    if not isinstance(failures, int) or isinstance(failures, bool) or failures < 1:
        raise _Fault('"failures_to_block" must be an integer of at least 1')
    planner_options = PlannerOptions(_field(options, 'auto_solve_parents', bool),
                                     _field(options, 'lower_leaves', str), failures)
    if planner_options.lower_leaves not in LOWER_LEAVES_MODES:
        raise _Fault(f'lower_leaves {quoted(planner_options.lower_leaves)} is not one of '
                     + ', '.join(LOWER_LEAVES_MODES))
    return planner_options


def _first_revision(value: dict) -> int:
    first_revision = value.get('first_revision', 1)
    if not isinstance(first_revision, int) or isinstance(first_revision, bool) or \
            first_revision < 1:
        raise _Fault('"first_revision" must be a positive integer')
    return first_revision


def _unavailable(value: dict) -> tuple[tuple[str, str], ...]:
    unavailable = value.get('unavailable') or {}
    if not isinstance(unavailable, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in unavailable.items()):
        raise _Fault('"unavailable" must map agent names to reasons')
    return tuple(unavailable.items())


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


# ---------------------------------------------------------------------------------------
# entry lines
class _Field(NamedTuple):
    """One field of an entry: its JSON key (also the entry's attribute), which values a line
    may hold there, and what a null (or missing) value reads as. A `selects` field tells
    entries apart: a line whose value there is not accepted is an entry this planner does
    not know, rather than a damaged one."""

    key: str
    accepts: Callable[[object], bool]
    null_as: object = None
    selects: bool = False


class _Form(NamedTuple):
    """How one entry type is written: its ``op``, its fields in the order written, and why a
    line of that op is unreadable when a field holds something else."""

    op: str
    entry: type
    fields: tuple[_Field, ...] = ()
    wrong: str = ''


def _text(value: object) -> bool:
    return isinstance(value, str)


def _text_or_null(value: object) -> bool:
    # A hand-edited line can hold anything JSON can; the planner takes strings.
    return value is None or isinstance(value, str)


def _flag(value: object) -> bool:
    return isinstance(value, bool)


#: The entry types and their lines. A graph switch is not here: its fields are a `GraphRef`'s,
#: and one that cannot be read damages the journal (what follows would run on the wrong graph).
_FORMS = (
    _Form('report', ReportEntry,
          (_Field('kind', (NODE, HYPERARC).__contains__, selects=True),
           _Field('graph', _text_or_null),
           _Field('name', _text), _Field('agent', _text_or_null)),
          'has a name, graph or agent that is not a string'),
    _Form('failed', FailureEntry,
          (_Field('graph', _text_or_null), _Field('name', _text),
           _Field('agent', _text_or_null), _Field('reason', _text_or_null, '')),
          'is a failure whose name, graph, agent or reason is not a string'),
    _Form('availability', AvailabilityEntry,
          (_Field('agent', _text), _Field('available', _flag),
           _Field('reason', _text_or_null, '')),
          'is an availability change of the wrong form'),
    _Form('undo', UndoEntry),
    _Form('reset', ResetEntry),
)
_BY_OP = {form.op: form for form in _FORMS}
_BY_TYPE = {form.entry: form for form in _FORMS}


def encode_entry(entry: Entry) -> bytes:
    """An entry's line."""
    if isinstance(entry, GraphEntry):
        return _line({'op': 'graph', **entry.graph.as_fields()})
    form = _BY_TYPE.get(type(entry))
    if form is None:
        raise TypeError(f'not an entry that is written: {type(entry).__name__}')
    return _line({'op': form.op, **{f.key: getattr(entry, f.key) for f in form.fields}})


def decode_entry(value: dict, line: int, text: str = '') -> Entry:
    """An entry from a line's JSON object. Raises JournalDamaged only for a graph entry
    that cannot be read (what follows it would be replayed on the wrong graph)."""
    op = value.get('op')
    if op == 'graph':
        try:
            return GraphEntry(_graph_ref(value), line)
        except _Fault as fault:
            raise JournalDamaged(f'journal line {line}: a graph switch that cannot be read '
                                 f'({fault}); what follows it cannot be replayed') from None
    form = _BY_OP.get(op) if isinstance(op, str) else None
    if form is None:
        return UnreadableEntry(excerpt(text), 'is an unknown entry', line)
    fields = {}
    # (Selecting fields come first in the table: an unknown kind of report is unknown,
    # whatever its other fields hold.)
    for spec in form.fields:
        found = value.get(spec.key)
        if not spec.accepts(found):
            why = 'is an unknown entry' if spec.selects else form.wrong
            return UnreadableEntry(excerpt(text), why, line)
        fields[spec.key] = spec.null_as if found is None else found
    return form.entry(**fields, line=line)


def _line(value: dict) -> bytes:
    return json.dumps(value, separators=(',', ':')).encode() + b'\n'

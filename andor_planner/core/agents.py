"""Who does which hyper-arc: the `_human` naming convention, and an optional agents file.

An agents file (YAML) can name more than two agents and assign arcs to them::

    agents: [left_arm, right_arm, human]   # every agent that may be given work
    default: left_arm                       # arcs nothing else assigns
    human: human                            # arcs whose name ends in the human suffix
    human_suffix: _human                    # optional
    assign:                                 # most specific key wins:
      "TableAssembly:h1:ConnectLegPlate:h3": right_arm   # scope:arc, one instance
      "ConnectLegPlate:h1": right_arm                    # graph name:arc, every instance
      h0: right_arm                                      # arc name, everywhere
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
import re
from typing import Optional

from .file_access import FileRefused, read_regular_file
from .graph import TaskGraph
from .problems import AndOrError, quoted

_AGENT_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')


class AgentsFileError(AndOrError):
    """The agents file cannot be read or says something that cannot be used."""


@dataclass(frozen=True, slots=True)
class AgentConfig:
    """How hyper-arcs are given to agents."""

    human_suffix: str = '_human'
    human: Optional[str] = 'human'       # None: no human in this cell
    default: str = 'robot'
    extra_agents: tuple[str, ...] = ()
    assign: dict[str, str] = field(default_factory=dict)

    @property
    def agents(self) -> tuple[str, ...]:
        """Every agent name, in a stable order: the default, the human, then the others."""
        names = [self.default, self.human, *self.extra_agents, *self.assign.values()]
        return tuple(n for n in dict.fromkeys(names) if n is not None)

    def agent_of(self, graph: TaskGraph, arc: int) -> str:
        """The agent of one hyper-arc of a loaded graph."""
        a = graph.arcs[arc]
        inst = graph.instances[a.instance]
        for key in (f'{inst.scope}:{a.name}', f'{inst.name}:{a.name}', a.name):
            if key in self.assign:
                return self.assign[key]
        if self.human and self.human_suffix and a.name.endswith(self.human_suffix):
            return self.human
        return self.default

    def agents_of_arcs(self, graph: TaskGraph) -> tuple[str, ...]:
        """`agent_of` every hyper-arc, by id (what a planner is built with)."""
        if self.assign:
            return tuple(self.agent_of(graph, arc) for arc in range(len(graph.arcs)))
        # No assignments: the name's suffix alone decides (no three keys per arc).
        human, suffix, default = self.human, self.human_suffix, self.default
        if not (human and suffix):
            return (default,) * len(graph.arcs)
        return tuple(human if a.name.endswith(suffix) else default for a in graph.arcs)

    def unknown_assignments(self, graph: TaskGraph) -> list[str]:
        """Keys of `assign` that match no hyper-arc of the graph (likely typos)."""
        known = set()
        for a in graph.arcs:
            inst = graph.instances[a.instance]
            known.update((f'{inst.scope}:{a.name}', f'{inst.name}:{a.name}', a.name))
        return [k for k in self.assign if k not in known]


def _shown(value: object) -> str:
    """A value of the file for a message: a short string quoted, anything else by its type
    (never the repr of a value that may be huge)."""
    return quoted(value) if isinstance(value, str) else f'(a {type(value).__name__})'


def _check_agent(name: object, where: str) -> str:
    if not isinstance(name, str) or not _AGENT_NAME.match(name):
        raise AgentsFileError(f'{where}: agent name {_shown(name)} must start with a letter '
                              'and hold only letters, digits and "_" (it names a ROS topic)')
    return name


_KEYS = ('agents', 'default', 'human', 'human_suffix', 'assign')


def agent_config_from_dict(data: object, where: str = 'agents file',
                           human_suffix: Optional[str] = None, human: Optional[str] = None,
                           default: Optional[str] = None) -> AgentConfig:
    """Build an AgentConfig from parsed YAML; explicit arguments override the file."""
    data = _mapping(data, where)
    agents = _listed_agents(data, where)
    suffix = human_suffix if human_suffix is not None else data.get('human_suffix', '_human')
    if not isinstance(suffix, str):
        raise AgentsFileError(f'{where}: "human_suffix" must be a string')
    human_name = human or data.get('human')
    if human_name is None:
        # A file that lists its agents without the human has no human: `_human` arcs then
        # go to the default agent like any other.
        human_name = None if agents and 'human' not in agents else 'human'
    default_name = default or data.get('default') or (
        agents[0] if agents and 'robot' not in agents else 'robot')
    config = AgentConfig(
        human_suffix=suffix,
        human=None if human_name is None else _check_agent(human_name, where),
        default=_check_agent(default_name, where),
        extra_agents=tuple(agents),
        assign=_assignments(data, where),
    )
    if agents:
        missing = [a for a in config.agents if a not in agents]
        if missing:
            raise AgentsFileError(f'{where}: agent(s) {", ".join(missing[:5])} are used '
                                  'but not listed under "agents"')
    return config


def _mapping(data: object, where: str) -> dict:
    """The file's top level: a mapping of the known keys only (empty: nothing set)."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise AgentsFileError(f'{where}: expected a mapping with keys {", ".join(_KEYS)}')
    unknown = [key for key in data if key not in _KEYS]
    if unknown:
        shown = ', '.join(_shown(key) for key in unknown[:5]) + (
            f' and {len(unknown) - 5} more' if len(unknown) > 5 else '')
        raise AgentsFileError(f'{where}: unknown key(s) {shown}; allowed: '
                              f'{", ".join(_KEYS)}')
    return data


def _listed_agents(data: dict, where: str) -> list[str]:
    agents = data.get('agents', [])
    if not isinstance(agents, list):
        raise AgentsFileError(f'{where}: "agents" must be a list of names')
    return [_check_agent(a, where) for a in agents]


def _assignments(data: dict, where: str) -> dict[str, str]:
    assign = data.get('assign', {}) or {}
    if not isinstance(assign, dict):
        raise AgentsFileError(f'{where}: "assign" must map arc names to agent names')
    return {str(k): _check_agent(v, f'{where}: assign {_shown(k)}') for k, v in assign.items()}


#: Agents files above this size are refused unread (one that assigns every arc of a
#: 10 000-arc graph by scoped name is about 600 KiB).
MAX_AGENTS_FILE_BYTES = 1024 * 1024


def _yaml_without_aliases():
    """A safe YAML loader that refuses aliases (``*name``): nine nested aliases expand to
    10^9 values (a "billion laughs"), which safe_load builds, and an agents file has no
    use for them. Imported here: the core loads PyYAML only when a file is read."""
    import yaml

    class Loader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, 'an alias (*name) is not allowed in an agents file; write '
                    'the value out', event.start_mark)
            return super().compose_node(parent, index)
    return yaml, Loader


def load_agents_file(path: str, **overrides) -> AgentConfig:
    """Read an agents YAML file: a regular file of at most MAX_AGENTS_FILE_BYTES, UTF-8,
    without aliases. Raises AgentsFileError; its message never quotes the file's text."""
    try:
        data = read_regular_file(path, MAX_AGENTS_FILE_BYTES, 'an agents file')
    except FileRefused as err:
        raise AgentsFileError(f'{path}: {err}') from None
    if data.startswith(b'\xef\xbb\xbf'):
        data = data[3:]
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b'\n') + 1
        column = err.start - (data.rfind(b'\n', 0, err.start) + 1) + 1
        raise AgentsFileError(f'{path}:{line}:{column}: the agents file is not UTF-8 text '
                              f'(byte 0x{data[err.start]:02x})') from None
    yaml, loader = _yaml_without_aliases()
    try:
        parsed = yaml.load(text, Loader=loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as err:
        # The problem and its place, not PyYAML's excerpt of the line (the file's text).
        mark = err.problem_mark or err.context_mark
        where = f'{path}:{mark.line + 1}:{mark.column + 1}' if mark else path
        raise AgentsFileError(f'{where}: not valid YAML: {err.problem or err.context}'
                              ) from None
    except yaml.YAMLError:
        raise AgentsFileError(f'{path}: not valid YAML') from None
    except RecursionError:
        raise AgentsFileError(f'{path}: the YAML is nested too deeply') from None
    return agent_config_from_dict(parsed, path, **overrides)


def agent_config(agents_file: Optional[str] = None, *, human_suffix: Optional[str] = None,
                 human: Optional[str] = None, default: Optional[str] = None,
                 where: str = 'agent options') -> AgentConfig:
    """The agents of a run, the one rule of every face (the node, the command line).

    Start from the agents file (none or '': the `_human` naming convention alone); every
    value given explicitly overrides the file, None defers to it. `where` names the source
    of the explicit values in errors when there is no file. Raises AgentsFileError.
    """
    overrides = {'human_suffix': human_suffix, 'human': human, 'default': default}
    if agents_file:
        return load_agents_file(os.path.expanduser(agents_file), **overrides)
    return agent_config_from_dict({}, where, **overrides)

"""The planner node's parameters: the table with descriptors, and loading what they name.

`PARAMETERS` is what the node declares (and what config/planner.yaml and
docs/ros_interface.md list); `load_task_graph` and `load_agent_config` turn the values into
core objects or raise `PlannerConfigError` with every problem, each a line a user can act on;
`declare_and_load` does both for a node at start-up, `open_session` makes its session, and
`apply_run_time` applies the
parameters that change while the node runs (graph_file aside: see graph_switch.py).
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Callable, Optional, TYPE_CHECKING

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from ..core.agents import agent_config, AgentConfig, AgentsFileError
from ..core.graph import check_graph, load_graph, TaskGraph
from ..core.planner import LOWER_LEAVES_MODES
from ..core.problems import AndOrError
from ..core.session import Session
from .node_log import graph_warnings
from .share import find_share_directory, ShareNotFoundError

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from .state_out import StateOutput

DEFAULT_HUMAN_SUFFIX = '_human'
DEFAULT_HUMAN_AGENT = 'human'
DEFAULT_ROBOT_AGENT = 'robot'


class PlannerConfigError(AndOrError):
    """The node's parameters or files cannot be used; `lines` says why, one problem each."""

    def __init__(self, lines: list[str]):
        self.lines = list(lines)
        super().__init__('\n'.join(self.lines))


@dataclass(frozen=True, slots=True)
class LoadedGraph:
    """A graph file that loaded without errors, and how its path was found."""

    graph: TaskGraph
    path: str
    origin: str


def graph_path(graph_file: str) -> tuple[str, str]:
    """The file a ``graph_file`` value names ('' = the shipped example) and how it was
    found; raise PlannerConfigError when the shipped files cannot be found."""
    if graph_file:
        return os.path.expanduser(graph_file), 'graph_file parameter'
    try:
        share = find_share_directory()
    except ShareNotFoundError as err:
        raise PlannerConfigError([str(err)]) from None
    return share.default_graph, f'the shipped default, found via {share.found_by}'


def load_task_graph(graph_file: str, allow_outside: bool = False) -> LoadedGraph:
    """Load ``graph_file`` ('' = the shipped example) or raise PlannerConfigError listing
    every problem as ``file:line:column: error: message``. Lower graphs outside the top
    graph's folder are refused unless `allow_outside`."""
    path, origin = graph_path(graph_file)
    graph, problems = check_graph(path, allow_outside=allow_outside)
    if graph is None:
        errors = [str(p) for p in problems if p.is_error]
        raise PlannerConfigError(errors or [f'{path}: error: the graph could not be loaded'])
    return LoadedGraph(graph, path, origin)


def load_agent_config(agents_file: str, human_suffix: str, human_agent: str,
                      robot_agent: str) -> AgentConfig:
    """The agents of the run from the node's parameters: one left at its default defers to
    the agents file, one set to anything else overrides it (the rule of
    `andor_planner.core.agents.agent_config`)."""
    try:
        return agent_config(
            agents_file,
            human_suffix=None if human_suffix == DEFAULT_HUMAN_SUFFIX else human_suffix,
            human=None if human_agent == DEFAULT_HUMAN_AGENT else human_agent,
            default=None if robot_agent == DEFAULT_ROBOT_AGENT else robot_agent,
            where='parameters')
    except AgentsFileError as err:
        raise PlannerConfigError([str(err)]) from None


def _descriptor(description: str, *, read_only: bool = False,
                float_range: Optional[tuple[float, float]] = None,
                integer_range: Optional[tuple[int, int]] = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float_range[0], to_value=float_range[1], step=0.0)]
    if integer_range is not None:
        descriptor.integer_range = [IntegerRange(
            from_value=integer_range[0], to_value=integer_range[1], step=1)]
    return descriptor


#: name -> (default, descriptor). Semantics-changing options are read-only: changing them
#: would have to throw the run's progress (and its journal) away; restart the node instead.
PARAMETERS: dict[str, tuple[object, ParameterDescriptor]] = {
    'graph_file': ('', _descriptor(
        'Top-level AND/OR graph file. Empty: the shipped two-leg table assembly. Setting it at '
        'run time answers at once (a path that cannot be a graph file is refused in the '
        'reply), loads the graph in the background while the node goes on on the old one, '
        'then starts over on it (revisions go on increasing; ~/events says graph_switched). '
        'A graph that does not load: ~/events says graph_refused with the problems, and '
        'graph_file is put back. One switch at a time.')),
    'allow_lower_outside': (False, _descriptor(
        'Read lower graphs from outside the top graph\'s folder tree too (a graph file '
        'naming ../x or /abs/x). False: such a graph is refused unread, so a graph file '
        'cannot get other files read and quoted in errors.', read_only=True)),
    'agents_file': ('', _descriptor(
        'YAML file assigning hyper-arcs to agents (keys agents, default, human, human_suffix, '
        'assign). Empty: the human_suffix convention.', read_only=True)),
    'human_suffix': (DEFAULT_HUMAN_SUFFIX, _descriptor(
        'Hyper-arcs whose name ends in this are the human agent\'s. Left at the default, an '
        'agents file may set it.', read_only=True)),
    'human_agent': (DEFAULT_HUMAN_AGENT, _descriptor(
        'Name of the human agent (a topic name token). Left at the default, an agents file '
        'may set it.', read_only=True)),
    'robot_agent': (DEFAULT_ROBOT_AGENT, _descriptor(
        'Name of the agent of every hyper-arc nothing else assigns (a topic name token). Left '
        'at the default, an agents file may set it.', read_only=True)),
    'auto_solve_parents': (False, _descriptor(
        'Solve the parent of a solved hyper-arc at once, instead of waiting for perception '
        'to confirm it on solved_nodes.', read_only=True)),
    'lower_leaves': ('auto', _descriptor(
        'Leaves of a lower graph when it becomes active. One of: auto (solved at once: they '
        'stand for the upper arc\'s children), report (the reference\'s behaviour: the client '
        'reports them again).', read_only=True)),
    'failures_to_block': (1, _descriptor(
        'Failures of a hyper-arc (reports on ~/failed_hyperarcs) after which it is blocked: '
        'no longer offered, and every solution through it costs infinity. 1: the first '
        'failure blocks it.', read_only=True, integer_range=(1, 1000))),
    'journal_file': ('', _descriptor(
        'Append-only journal of accepted reports, replayed at start-up so a restarted node '
        'resumes. Empty: no journal.', read_only=True)),
    'publish_dot': (True, _descriptor(
        'Publish the Graphviz DOT of the current state on ~/graph_dot.')),
    'publish_period': (0.005, _descriptor(
        'Least seconds between two publications of the latched state (~/feasible, '
        '~/assignments, ~/<agent>/next_action). A change is published at once when the last '
        'publication is older than this, else at the end of the period, so bursts of reports '
        'cost one publication and the latest state always goes out. 0: after every change.',
        float_range=(0.0, 1.0))),
    'dot_period': (0.5, _descriptor(
        'The same for ~/graph_dot, which is large and slow to build.',
        float_range=(0.0, 60.0))),
    'progress_period': (1.0, _descriptor(
        'On graphs of more than 2000 nodes and hyper-arcs, least seconds between two '
        'computations of the plan that ~/feasible takes progress and human_needed from (a '
        'plan of 10 000 legs takes tens of milliseconds): in between they are those of the '
        'last plan computed, and ~/feasible is published again, at the same revision, when '
        'they are brought up to date. Smaller graphs, and 0, compute it after every change.',
        float_range=(0.0, 60.0))),
    'diagnostics_period': (1.0, _descriptor(
        'Seconds between two messages on /diagnostics.', float_range=(0.1, 60.0))),
}


def declare_and_load(node: 'Node', graph_loader: Callable[[str, bool], LoadedGraph]
                     ) -> tuple[AgentConfig, LoadedGraph]:
    """Declare `PARAMETERS` on `node` and load the agents and the graph they name; raise
    PlannerConfigError with every problem found, not just the first (a value rclpy
    refuses is reported, and its default declared so the others can be checked)."""
    from rclpy.exceptions import ParameterException     # ROS only where a node exists
    problems: list[str] = []
    for name, (default, descriptor) in PARAMETERS.items():
        try:
            node.declare_parameter(name, default, descriptor)
        except ParameterException as err:
            problems.append(f'parameter {name}: {err}')
            node.declare_parameter(name, default, descriptor, ignore_override=True)

    def value(name: str):
        return node.get_parameter(name).value
    if value('lower_leaves') not in LOWER_LEAVES_MODES:
        problems.append(f'parameter lower_leaves: {value("lower_leaves")!r} is not one of '
                        + ', '.join(LOWER_LEAVES_MODES))
    agents = loaded = None
    try:
        agents = load_agent_config(value('agents_file'), value('human_suffix'),
                                   value('human_agent'), value('robot_agent'))
    except PlannerConfigError as err:
        problems += err.lines
    try:
        loaded = graph_loader(value('graph_file'), value('allow_lower_outside'))
    except PlannerConfigError as err:
        problems += err.lines
    if problems:
        raise PlannerConfigError(problems)
    return agents, loaded


def open_session(node: 'Node', agents: AgentConfig,
                 loaded: LoadedGraph) -> tuple[Session, LoadedGraph]:
    """The session the node's parameters ask for, resumed from the journal, and the graph
    it is on: `loaded`, or the one the journal's run had switched to at run time; then
    graph_file is set to name that one, so the parameter always says which graph the node
    is on. Logs the graph's warnings and the replay. Raises JournalLocked when another
    planner holds the journal."""
    def value(name: str):
        return node.get_parameter(name).value
    allow_outside = value('allow_lower_outside')
    log = node.get_logger()
    session = Session(loaded.graph, agents, auto_solve_parents=value('auto_solve_parents'),
                      lower_leaves=value('lower_leaves'),
                      failures_to_block=value('failures_to_block'),
                      journal_file=value('journal_file') or None, log=log.warning,
                      graph_loader=lambda path: load_graph(path, allow_outside=allow_outside))
    for line in graph_warnings(session.graph, agents):
        log.warning(line)
    if session.replayed:
        log.info(f'resumed from the journal: {session.replayed} entries replayed')
    graph = session.graph
    if graph is loaded.graph:
        return session, loaded
    from rclpy.parameter import Parameter       # ROS only where a node exists
    node.set_parameters([Parameter('graph_file', value=graph.path)])
    log.warning(f'graph_file is now {graph.path}, the graph the journal\'s run had '
                f'switched to, not {loaded.path} from the command line')
    return session, LoadedGraph(graph, graph.path, 'the journal (the run had switched to it)')


def apply_run_time(parameters: list['Parameter'], state: 'StateOutput',
                   diagnostics_period: Callable[[float], None]) -> None:
    """Apply the set parameters that take effect at once (rclpy checked their types and
    ranges against the descriptors): the state's periods and DOT, the diagnostics'
    period (`diagnostics_period(seconds)` restarts its timer)."""
    values = {parameter.name: parameter.value for parameter in parameters}
    if 'publish_dot' in values:
        state.publish_dot()
    for name in ('publish_period', 'dot_period', 'progress_period'):
        if name in values:
            setattr(state, name, values[name])
    if 'diagnostics_period' in values:
        diagnostics_period(values['diagnostics_period'])

"""The ROS 2 face of the planner: topics and services in, core calls, JSON documents out.

This module only translates. Every report goes to `Session.submit`, every payload comes from
`andor_planner.documents`; nothing here knows how the planner decides.

Run it as ``ros2 run andor_planner planner_node``, ``planner_node`` (console script) or
``python -m andor_planner.planner_node``; see ``docs/ros_interface.md``.
"""
from __future__ import annotations

import collections
import contextlib
from dataclasses import dataclass
import os
import signal
import struct
import sys
import threading
import time
import traceback
from typing import Callable, Iterator, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
import rclpy.logging
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.agents import AgentConfig, AgentsFileError, agent_config_from_dict, load_agents_file
from ..core.documents import (assignments_document, dumps, event_document, feasible_document,
                              plan_document, scoped_name)
from ..core.dot import to_dot
from ..core.graph import check_graph, TaskGraph
from ..core.planner import HYPERARC, LOWER_LEAVES_MODES, NODE, Outcome
from ..core.problems import ReportFormatError
from ..core.reports import MAX_REPORT_BYTES
from ..core.session import Session
from .interface import (EVENTS_QOS, LATCHED_QOS, NODE_NAME, REPORT_QOS,
                        REPORT_QUEUE_DEPTH)
from .share import find_share_directory, ShareNotFoundError

#: Rejections logged one by one in a second; beyond this they are counted (all are on
#: ~/events), so a flood of junk cannot turn into a flood of log lines.
REJECTIONS_LOGGED_PER_SECOND = 20
#: Seconds a thread holds the interpreter before another may run (Python's default: 0.005).
GIL_SWITCH_INTERVAL = 0.001
#: Reports the worker applies in one go (one journal fsync, one state publication): bounds
#: the delay a batch adds to the answer of its first report.
MAX_BATCH = 100

DEFAULT_HUMAN_SUFFIX = '_human'
DEFAULT_HUMAN_AGENT = 'human'
DEFAULT_ROBOT_AGENT = 'robot'


class PlannerConfigError(Exception):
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


def load_task_graph(graph_file: str) -> LoadedGraph:
    """Load ``graph_file`` ('' = the shipped example) or raise PlannerConfigError listing
    every problem as ``file:line:column: error: message``."""
    if graph_file:
        path, origin = os.path.expanduser(graph_file), 'graph_file parameter'
    else:
        try:
            share = find_share_directory()
        except ShareNotFoundError as err:
            raise PlannerConfigError([str(err)]) from None
        path, origin = share.default_graph, f'the shipped default, found via {share.found_by}'
    graph, problems = check_graph(path)
    if graph is None:
        errors = [str(p) for p in problems if p.is_error]
        raise PlannerConfigError(errors or [f'{path}: error: the graph could not be loaded'])
    return LoadedGraph(graph, path, origin)


def load_agent_config(agents_file: str, human_suffix: str, human_agent: str,
                      robot_agent: str) -> AgentConfig:
    """The agents of the run. A parameter left at its default defers to the agents file; one
    set to anything else overrides it."""
    overrides = {
        'human_suffix': None if human_suffix == DEFAULT_HUMAN_SUFFIX else human_suffix,
        'human': None if human_agent == DEFAULT_HUMAN_AGENT else human_agent,
        'default': None if robot_agent == DEFAULT_ROBOT_AGENT else robot_agent,
    }
    try:
        if agents_file:
            return load_agents_file(os.path.expanduser(agents_file), **overrides)
        return agent_config_from_dict({}, 'parameters', human_suffix=human_suffix,
                                      human=human_agent, default=robot_agent)
    except AgentsFileError as err:
        raise PlannerConfigError([str(err)]) from None


def _descriptor(description: str, *, read_only: bool = False,
                float_range: Optional[tuple[float, float]] = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float_range[0], to_value=float_range[1], step=0.0)]
    return descriptor


#: name -> (default, descriptor). Semantics-changing options are read-only: changing them
#: would have to throw the run's progress (and its journal) away; restart the node instead.
PARAMETERS: dict[str, tuple[object, ParameterDescriptor]] = {
    'graph_file': ('', _descriptor(
        'Top-level AND/OR graph file. Empty: the shipped two-leg table assembly. Setting it at '
        'run time loads and checks the new graph first, then starts over on it; a graph with '
        'errors is refused with the problems and the old graph stays.')),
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
    'diagnostics_period': (1.0, _descriptor(
        'Seconds between two messages on /diagnostics.', float_range=(0.1, 60.0))),
}


class Coalescer:
    """Publishes the latest state at most once per `period` seconds.

    `changed()` publishes at once when the last publication is at least a period old (a
    lone report is answered without delay); otherwise the change is pending and goes out,
    as whatever the state is by then, when the period since the last publication ends
    (`publish_if_due`, called by the report worker, which also sleeps until then). Time is
    the steady clock: a simulated clock that stands still must not hold the state back.
    """

    def __init__(self, period: float, publish: Callable[[], None]):
        self.period = period
        self._publish = publish
        self._last = -float('inf')
        self.pending = False

    def changed(self) -> None:
        if not self.pending:
            if time.monotonic() - self._last >= self.period:
                self.flush()
            else:
                self.pending = True

    def due_in(self) -> Optional[float]:
        """Seconds until the pending change is due (<= 0: now), None when none is."""
        return self._last + self.period - time.monotonic() if self.pending else None

    def publish_if_due(self) -> None:
        due = self.due_in()
        if due is not None and due <= 0:
            self.flush()

    def flush(self) -> None:
        self.pending = False
        self._last = time.monotonic()
        self._publish()


#: Encapsulation identifiers of plain CDR (XCDR1 and XCDR2, big and little endian): a
#: serialized std_msgs/String is then the identifier, two option bytes, a uint32 length
#: that counts the terminating NUL, and the bytes.
_PLAIN_CDR = {b'\x00\x00': '>', b'\x00\x01': '<', b'\x00\x06': '>', b'\x00\x07': '<'}
#: Serialization overhead of a std_msgs/String: header, length and terminating NUL.
_STRING_OVERHEAD = 9


def report_payload(serialized: bytes) -> bytes:
    """The bytes a serialized std_msgs/String carries, unread: the size limit applies before
    anything is decoded, and invalid UTF-8 stays visible to the report parser (rclpy would
    replace it). Raises ReportFormatError for an oversized or broken message."""
    if len(serialized) > MAX_REPORT_BYTES + _STRING_OVERHEAD:
        raise ReportFormatError(f'report of {len(serialized) - _STRING_OVERHEAD} bytes is '
                                f'above the limit of {MAX_REPORT_BYTES} bytes')
    endian = _PLAIN_CDR.get(bytes(serialized[:2]))
    if endian is None:
        # Another encapsulation: let rclpy decode it (it replaces invalid UTF-8).
        try:
            return deserialize_message(serialized, String).data.encode('utf-8')
        except Exception:  # noqa: B902 - whatever the decoder raises, it is junk
            raise ReportFormatError('cannot decode the message: not a serialized '
                                    'std_msgs/String') from None
    if len(serialized) < 8:
        raise ReportFormatError('truncated message')
    (length,) = struct.unpack(endian + 'I', serialized[4:8])
    data = serialized[8:8 + length]
    if length < 1 or len(data) != length or data[-1:] != b'\x00':
        raise ReportFormatError('truncated message')
    return bytes(data[:-1])


class PlannerNode(Node):
    """The AND/OR graph task planner as a ROS 2 node (named ``andor_planner``).

    Parameters (see `PARAMETERS` for the descriptions):
        graph_file (string, '' = shipped example; settable at run time), agents_file,
        human_suffix, human_agent, robot_agent, auto_solve_parents, lower_leaves ('auto' or
        'report'), journal_file (all read-only), publish_dot (bool), publish_period (double,
        0 to 1 s), dot_period (double, 0 to 60 s), diagnostics_period (double, 0.1 to 60 s).

    Subscriptions (std_msgs/String, taken serialized so the size limit applies before
    decoding; reliable, volatile, keep-last REPORT_QUEUE_DEPTH):
        ~/solved_nodes, ~/solved_hyperarcs: a bare name, {"name", "graph", "agent"} or a list.

    Publishers:
        ~/feasible, ~/assignments (JSON), ~/<agent>/next_action (``scope:arc`` or ''),
        ~/graph_dot (DOT text): std_msgs/String, latched (reliable, transient_local, depth
        1), published when the planner's state changed, at most every publish_period
        (dot_period) seconds, always the latest state.
        ~/events (std_msgs/String JSON, reliable, volatile, depth EVENTS_QUEUE_DEPTH): every
        report, undo and reset, accepted or rejected, with the reason; an accepted one only
        once it is in the journal.
        /diagnostics (diagnostic_msgs/DiagnosticArray), every diagnostics_period seconds.

    Services (std_srvs/Trigger, JSON in ``message``):
        ~/get_plan (plan document), ~/undo, ~/reset (event document).
    """

    def __init__(self, **kwargs):
        """Declare parameters, load the graph and create the endpoints.

        Raises PlannerConfigError (and leaves nothing behind) when a parameter or file
        cannot be used. Keyword arguments go to `rclpy.node.Node` (context,
        parameter_overrides, ...).
        """
        super().__init__(NODE_NAME, **kwargs)
        # Guards the session: callbacks of a multi-threaded executor and direct
        # set_parameters() calls from other threads must see one report at a time.
        self._lock = threading.Lock()
        self._rejected_count = 0
        self._published_revision: Optional[int] = None
        self._dot_revision: Optional[int] = None
        self._journal_error_told: Optional[str] = None
        self._rejections_second = 0
        self._rejections_in_second = 0
        try:
            self._agents, self._loaded = self._configure()
            self._session = self._open_session(self._loaded)
        except BaseException:
            self.destroy_node()
            raise
        self._staged: Optional[tuple[str, LoadedGraph]] = None
        # Reports wait here, in arrival order, for the worker thread.
        self._queue: collections.deque[tuple[str, str, bytes]] = collections.deque()
        self._queue_changed = threading.Condition()
        self._stopping = False
        self._create_endpoints()
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._log_start()
        self._publish_state(force=True)
        self._tell_journal_error()
        self._worker = threading.Thread(target=self._work, name='andor_planner reports',
                                        daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------------------------
    # set-up
    def _configure(self) -> tuple[AgentConfig, LoadedGraph]:
        """Declare the parameters and load what they name; raise PlannerConfigError with
        every problem found, not just the first."""
        problems: list[str] = []
        for name, (default, descriptor) in PARAMETERS.items():
            try:
                self.declare_parameter(name, default, descriptor)
            except ParameterException as err:
                problems.append(f'parameter {name}: {err}')
                self.declare_parameter(name, default, descriptor, ignore_override=True)
        lower_leaves = self._param('lower_leaves')
        if lower_leaves not in LOWER_LEAVES_MODES:
            problems.append(f'parameter lower_leaves: {lower_leaves!r} is not one of '
                            + ', '.join(LOWER_LEAVES_MODES))
        agents = loaded = None
        try:
            agents = load_agent_config(
                self._param('agents_file'), self._param('human_suffix'),
                self._param('human_agent'), self._param('robot_agent'))
        except PlannerConfigError as err:
            problems += err.lines
        try:
            loaded = load_task_graph(self._param('graph_file'))
        except PlannerConfigError as err:
            problems += err.lines
        if problems:
            raise PlannerConfigError(problems)
        return agents, loaded

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _open_session(self, loaded: LoadedGraph) -> Session:
        for warning in loaded.graph.warnings:
            self.get_logger().warning(str(warning))
        for key in self._agents.unknown_assignments(loaded.graph):
            self.get_logger().warning(f'agents: "{key}" assigns no hyper-arc of this graph')
        session = Session(loaded.graph, self._agents,
                          auto_solve_parents=self._param('auto_solve_parents'),
                          lower_leaves=self._param('lower_leaves'),
                          journal_file=self._param('journal_file') or None,
                          log=self.get_logger().warning)
        if session.replayed:
            self.get_logger().info(f'resumed from the journal: {session.replayed} entries '
                                   'replayed')
        return session

    def _latched_publisher(self, topic: str) -> Publisher:
        return self.create_publisher(String, topic, LATCHED_QOS)

    def _create_endpoints(self) -> None:
        self._feasible_pub = self._latched_publisher('~/feasible')
        self._assignments_pub = self._latched_publisher('~/assignments')
        self._dot_pub = self._latched_publisher('~/graph_dot')
        self._next_action_pubs = {agent: self._latched_publisher(f'~/{agent}/next_action')
                                  for agent in self._agents.agents}
        self._next_action: dict[str, Optional[str]] = dict.fromkeys(self._agents.agents)
        self._events_pub = self.create_publisher(String, '~/events', EVENTS_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._state_out = Coalescer(self._param('publish_period'), self._publish_latched)
        self._dot_out = Coalescer(self._param('dot_period'), self._publish_dot)
        # raw=True: the callback gets the serialized message, so an oversized one is
        # refused before it is decoded at all.
        self.create_subscription(String, '~/solved_nodes',
                                 lambda raw: self._on_report(NODE, 'solved_nodes', raw),
                                 REPORT_QOS, raw=True)
        self.create_subscription(String, '~/solved_hyperarcs',
                                 lambda raw: self._on_report(HYPERARC, 'solved_hyperarcs',
                                                             raw),
                                 REPORT_QOS, raw=True)
        self.create_service(Trigger, '~/get_plan', self._on_get_plan)
        self.create_service(Trigger, '~/undo', self._on_undo)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._diagnostics_timer = self.create_timer(self._param('diagnostics_period'),
                                                    self._publish_diagnostics)

    def _log_start(self) -> None:
        log = self.get_logger()
        g = self._loaded.graph
        log.info(f'graph {self._loaded.path} ({self._loaded.origin})')
        log.info(f'loaded {g.top.scope}: {len(g.instances)} graph instance(s), '
                 f'{len(g.nodes)} nodes, {len(g.arcs)} hyper-arcs, depth {g.depth}; agents '
                 + ', '.join(self._agents.agents))
        planner = self._session.planner
        offered = ', '.join(f'{item.kind} {scoped_name(item)} (cost {cost})'
                            for item, cost in planner.feasible()) or 'nothing'
        state = 'solved' if planner.solved else (
            f'dead end: {planner.dead_end_reason()}' if planner.dead_end
            else f'remaining cost {planner.remaining_cost}')
        log.info(f'offered first: {offered}; {state}')

    # ------------------------------------------------------------------------------------
    # state out
    def _publish_state(self, force: bool = False, now: bool = False) -> None:
        """Republish the latched state if the planner changed since it was last published:
        at once with `force` (everything) or `now`, else through the coalescers. Called
        under the lock, after the journal has the change."""
        if force:
            self._published_revision = self._dot_revision = None
            self._next_action = dict.fromkeys(self._next_action)
        if self._session.planner.revision == self._published_revision:
            return
        if force or now:
            self._state_out.flush()
            self._dot_out.flush()
        else:
            self._state_out.changed()
            self._dot_out.changed()
            if self._state_out.pending or self._dot_out.pending:
                with self._queue_changed:     # the worker sleeps until they are due
                    self._queue_changed.notify()

    def _publish_latched(self) -> None:
        planner = self._session.planner
        if planner.revision == self._published_revision:
            return
        self._published_revision = planner.revision
        self._feasible_pub.publish(String(data=dumps(feasible_document(planner))))
        assignments = planner.assignments()
        self._assignments_pub.publish(
            String(data=dumps(assignments_document(planner, assignments))))
        for agent, publisher in self._next_action_pubs.items():
            arc = assignments.get(agent)
            action = '' if arc is None else scoped_name(planner.arc_item(arc))
            if action != self._next_action[agent]:
                self._next_action[agent] = action
                publisher.publish(String(data=action))

    def _publish_dot(self) -> None:
        planner = self._session.planner
        if not self._param('publish_dot') or planner.revision == self._dot_revision:
            return
        self._dot_revision = planner.revision
        self._dot_pub.publish(String(data=to_dot(planner)))

    def _publish_events(self, outcomes: list[Outcome], source: str,
                        revision: Optional[int] = None) -> None:
        """One event per outcome of a message; `revision`: the planner's once the message
        was handled (default: now)."""
        if revision is None:
            revision = self._session.planner.revision
        for outcome in outcomes:
            if not outcome.accepted:
                self._rejected_count += 1
                self._log_rejection(source, outcome)
            self._events_pub.publish(
                String(data=dumps(event_document(outcome, revision, source))))
        self._tell_journal_error()

    def _log_rejection(self, source: str, outcome: Outcome) -> None:
        second = int(time.monotonic())
        if second != self._rejections_second:
            skipped = self._rejections_in_second - REJECTIONS_LOGGED_PER_SECOND
            if skipped > 0:
                self.get_logger().info(f'{skipped} more rejected report(s) in one second, '
                                       'not logged one by one (each is on ~/events)')
            self._rejections_second, self._rejections_in_second = second, 0
        self._rejections_in_second += 1
        if self._rejections_in_second <= REJECTIONS_LOGGED_PER_SECOND:
            self.get_logger().info(f'{source}: rejected {outcome.name!r}: {outcome.reason}')

    def _tell_journal_error(self) -> None:
        """Say once, on the log and on ~/events, that the journal cannot be written: from
        now on every report is refused."""
        error = self._session.journal_error
        if error is None or error == self._journal_error_told:
            return
        self._journal_error_told = error
        reason = (f'the journal cannot be written ({error}); every report, undo and reset '
                  'is refused until the node is restarted with a journal it can write')
        self.get_logger().error(reason)
        self._events_pub.publish(String(data=dumps(event_document(
            Outcome(False, 'journal', self._session.journal_file or '', None, reason),
            self._session.planner.revision, 'journal'))))

    def diagnostic_status(self) -> DiagnosticStatus:
        """The planner's health as one diagnostic status."""
        session = self._session
        planner = session.planner
        if session.journal_error:
            level = DiagnosticStatus.ERROR
            message = f'journal cannot be written: {session.journal_error}'
        elif planner.dead_end:
            level, message = DiagnosticStatus.WARN, f'dead end: {planner.dead_end_reason()}'
        elif planner.solved:
            level, message = DiagnosticStatus.OK, 'solved'
        else:
            level = DiagnosticStatus.OK
            message = f'running: {planner.accepted_count} report(s) accepted'
        values = {
            'graph_loaded': 'true',
            'graph_file': self._loaded.path,
            'graph': planner.graph.top.scope,
            'revision': planner.revision,
            'solved': planner.solved,
            'dead_end': planner.dead_end,
            'dead_end_reason': planner.dead_end_reason() or '',
            'remaining_cost': planner.remaining_cost,
            'accepted_reports': planner.accepted_count,
            'rejected_reports': self._rejected_count,
            'journal_file': session.journal_file or '',
            'journal_error': session.journal_error or '',
            'queued_reports': len(self._queue),
        }
        return DiagnosticStatus(
            level=level, name=f'{self.get_name()}: task planner',
            hardware_id=planner.graph.top.scope, message=message,
            values=[KeyValue(key=k, value=_diagnostic_value(v)) for k, v in values.items()])

    def _publish_diagnostics(self) -> None:
        with self._guarded('diagnostics'), self._lock:
            self._diagnostics_pub.publish(DiagnosticArray(
                header=Header(stamp=self.get_clock().now().to_msg()),
                status=[self.diagnostic_status()]))

    # ------------------------------------------------------------------------------------
    # reports and services in
    @contextlib.contextmanager
    def _guarded(self, what: str) -> Iterator[None]:
        """Log and swallow anything a callback raises: no client can take the node down."""
        try:
            yield
        except Exception as err:  # noqa: B902 - a bug must cost one request, not the node
            self.get_logger().error(f'{what}: internal error {type(err).__name__}: {err}\n'
                                    + traceback.format_exc())

    def _on_report(self, kind: str, source: str, serialized: bytes) -> None:
        """Executor callback: hand the report to the worker; never waits for anything."""
        with self._queue_changed:
            if len(self._queue) < REPORT_QUEUE_DEPTH:
                self._queue.append((kind, source, serialized))
                self._queue_changed.notify()
                return
        # Refused explicitly rather than dropped: the client learns it must send it again.
        outcome = Outcome(False, kind, _excerpt(serialized), None, 'refused: the planner is '
                          f'overloaded ({REPORT_QUEUE_DEPTH} reports waiting); nothing was '
                          'applied, send it again later')
        with self._guarded(f'a report on {source}'), self._lock:
            self._publish_events([outcome], source)

    def _work(self) -> None:
        """The worker thread: applies the queued reports in arrival order, a batch at a
        time (one journal fsync per batch, then the events, then the state), and publishes
        pending state changes when they are due."""
        while True:
            with self._queue_changed:
                while not self._queue and not self._stopping:
                    due = [d for d in (self._state_out.due_in(), self._dot_out.due_in())
                           if d is not None]
                    if due and min(due) <= 0:
                        break
                    self._queue_changed.wait(min(due) if due else None)
                if self._stopping:
                    return
                batch = [self._queue.popleft() for _ in range(min(len(self._queue),
                                                                  MAX_BATCH))]
            try:
                with self._lock:
                    if batch:
                        self._apply_batch(batch)
                    self._state_out.publish_if_due()
                    self._dot_out.publish_if_due()
            except Exception as err:  # noqa: B902 - a bug must cost one batch, not the node
                if not self.context.ok():
                    return      # shutting down: the publishers are gone
                self.get_logger().error(f'reports: internal error {type(err).__name__}: '
                                        f'{err}\n' + traceback.format_exc())

    def _apply_batch(self, batch: list[tuple[str, str, bytes]]) -> None:
        """Apply a batch of serialized reports and answer each on ~/events (under the
        lock). Nothing is published before the journal has the batch on disk."""
        results: list[Optional[list[Outcome]]] = [None] * len(batch)
        revision = self._session.planner.revision
        readable: list[tuple[int, str, bytes]] = []
        for i, (kind, _, serialized) in enumerate(batch):
            try:
                readable.append((i, kind, report_payload(serialized)))
            except ReportFormatError as err:
                results[i] = [Outcome(False, kind, _excerpt(serialized), None,
                                      f'malformed report: {err}')]
        try:
            applied = self._session.submit_all([(kind, data) for _, kind, data in readable])
            for (i, _, _), outcomes in zip(readable, applied):
                results[i] = outcomes
        except Exception as err:  # noqa: B902 - a bug must cost these reports, not the node
            self.get_logger().error(f'reports: internal error {type(err).__name__}: {err}\n'
                                    + traceback.format_exc())
        self._publish_state()
        for (kind, source, serialized), outcomes in zip(batch, results):
            outcomes = outcomes or [Outcome(False, kind, _excerpt(serialized), None,
                                            'internal error in the planner node; see its log')]
            # Each event carries the revision its own message led to, as if the batch had
            # been handled one message at a time (an accepted report is one revision).
            revision += sum(outcome.accepted for outcome in outcomes)
            self._publish_events(outcomes, source, revision)

    def _on_get_plan(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded('get_plan'), self._lock:
            response.message = dumps(plan_document(self._session.planner))
            response.success = True
        return response

    def _on_undo(self, request: Trigger.Request,
                 response: Trigger.Response) -> Trigger.Response:
        return self._change_service('undo', response)

    def _on_reset(self, request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        return self._change_service('reset', response)

    def _change_service(self, name: str, response: Trigger.Response) -> Trigger.Response:
        """Undo or reset: the session's method of that name, under the lock (the session
        is looked up there, as a graph switch replaces it)."""
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded(name), self._lock:
            outcome = getattr(self._session, name)()
            self._publish_state(now=True)
            self._publish_events([outcome], name)
            response.success = outcome.accepted
            response.message = dumps(event_document(outcome, self._session.planner.revision,
                                                    name))
        return response

    # ------------------------------------------------------------------------------------
    # parameters at run time
    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change before it is applied; a new graph_file is loaded here (it has no
        side effects) and kept for `_apply_parameters`. Types, ranges and read-only were
        checked by rclpy against the descriptors before this is called."""
        staged = None
        for parameter in parameters:
            if parameter.name == 'graph_file':
                try:
                    staged = (parameter.value, load_task_graph(parameter.value))
                except PlannerConfigError as err:
                    reason = (f'graph_file {parameter.value!r} not loaded, keeping '
                              f'{self._loaded.path}:\n{err}')
                    self.get_logger().error(reason)
                    return SetParametersResult(successful=False, reason=reason)
                except Exception as err:  # noqa: B902 - a bug must not take the node down
                    self.get_logger().error(traceback.format_exc())
                    return SetParametersResult(successful=False,
                                               reason=f'internal error: {err}')
        self._staged = staged
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        names = {p.name: p for p in parameters}
        with self._guarded('parameter change'), self._lock:
            if 'graph_file' in names and self._staged is not None \
                    and self._staged[0] == names['graph_file'].value:
                self._switch_graph(self._staged[1])
            elif 'publish_dot' in names:
                self._publish_dot()
            if 'publish_period' in names:
                self._state_out.period = names['publish_period'].value
            if 'dot_period' in names:
                self._dot_out.period = names['dot_period'].value
            if 'diagnostics_period' in names:
                self.destroy_timer(self._diagnostics_timer)
                self._diagnostics_timer = self.create_timer(
                    names['diagnostics_period'].value, self._publish_diagnostics)
        self._staged = None

    def _switch_graph(self, loaded: LoadedGraph) -> None:
        # The old session lets go of the journal first, so the new one can judge it. The
        # new planner counts revisions from the start: publish whatever its number.
        self._session.close()
        self._session = self._open_session(loaded)
        self._loaded = loaded
        self.get_logger().info('switched graph')
        self._log_start()
        self._publish_state(force=True)
        self._tell_journal_error()

    def destroy_node(self) -> None:
        """Stop the worker (reports still queued are dropped, unanswered, as they would be
        in the subscription's queue), close the journal, then the node."""
        worker = getattr(self, '_worker', None)
        if worker is not None:
            with self._queue_changed:
                self._stopping = True
                self._queue_changed.notify()
            worker.join()
        session = getattr(self, '_session', None)
        if session is not None:
            with self._lock:
                session.close()
        super().destroy_node()


def _excerpt(serialized: bytes) -> str:
    """The start of a message's text, to name a report that could not be read."""
    text = bytes(serialized[8:8 + 61]).rstrip(b'\x00').decode('utf-8', 'replace').strip()
    return text if len(text) <= 60 else text[:57] + '...'


def _diagnostic_value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return '' if value is None else str(value)


def ignore_late_interrupts() -> None:
    """Call once the spin has ended: the KeyboardInterrupt of the same SIGINT is dropped.

    rclpy's signal handler shuts the context down, which ends the spin, and chains to
    Python's, which raises KeyboardInterrupt at some later bytecode: in the clean-up, or
    after it, and the process would die of SIGINT instead of exiting 0. Python drops a
    pending signal whose handler has become SIG_IGN.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def main(args: Optional[list[str]] = None) -> int:
    """Run the planner node until SIGINT/SIGTERM; exit 1 on a configuration error."""
    # Two threads share the interpreter here (the executor takes reports, the worker
    # applies them), and a hand-over between them waits up to the switch interval: 5 ms by
    # default, which under load was most of a report's latency.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    rclpy.init(args=args)
    try:
        node = PlannerNode()
    except PlannerConfigError as err:
        logger = rclpy.logging.get_logger(NODE_NAME)
        for line in err.lines:
            logger.error(line)
        logger.fatal('not started: fix the problems above')
        rclpy.try_shutdown()
        return 1
    except (Exception, KeyboardInterrupt) as err:  # noqa: B902
        if rclpy.ok() and not isinstance(err, KeyboardInterrupt):
            raise   # a bug: the traceback is wanted
        # SIGINT/SIGTERM while the node was being built: the context is already gone.
        ignore_late_interrupts()
        rclpy.try_shutdown()
        return 0
    return spin_until_shutdown(node, lambda: rclpy.spin(node))


def spin_until_shutdown(node: Node, spin: Callable[[], None]) -> int:
    """Run `spin` until it returns or SIGINT/SIGTERM ends it, then clean up; return 0.

    The one shutdown path of every node in the package: a signal is an ordinary end, not
    an error, and must leave no traceback and exit code 0.
    """
    try:
        spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902
        # A signal shuts the context down from another thread; the executor, caught
        # between its check of the context and building its wait set, raises an RCLError
        # ("the given context is not valid"). That is the shutdown, not a failure.
        if rclpy.ok():
            raise
    finally:
        ignore_late_interrupts()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""The ROS 2 face of the planner: topics and services in, core calls, JSON documents out.

This module only wires things together. Every report goes to `Session.submit`, every payload
comes from `andor_planner.core.documents`; names and QoS are `interface`'s, the parameters
`parameters`', the wire format `wire`'s, what is published of the state and when
`state_out`'s, the answers' flow control `answers`', a run-time graph switch
`graph_switch`'s, the health `diagnostics`' and the process's start and end `process`'.

Run it as ``ros2 run andor_planner planner_node``, ``planner_node`` (console script) or
``python -m andor_planner.ros.planner_node``; see ``docs/ros_interface.md``.
"""
from __future__ import annotations

import collections
import contextlib
import gc
import os
import sys
import threading
import time
import traceback
from typing import Callable, Iterator, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
import rclpy.logging
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.agents import AgentConfig
from ..core.documents import dumps, event_document, plan_document, scoped_name
from ..core.graph import load_graph, TaskGraph
from ..core.journal import JournalLocked
from ..core.outcomes import Outcome, Rejection, RejectionCode
from ..core.planner import LOWER_LEAVES_MODES, Planner
from ..core.problems import ReportFormatError
from ..core.session import Session
from .answers import AnswerChannel
from .dds_profiles import use_node_profiles
from .diagnostics import planner_status, ReportCounts
from .graph_switch import GraphSwitch, SwitchRequest
from .interface import (ANSWER_PATIENCE, ANSWER_WINDOW, ASSIGNMENTS, DELTA_QOS, DIAGNOSTICS,
                        DIAGNOSTICS_QOS, EVENTS, EVENTS_QOS, FEASIBLE, FEASIBLE_DELTA,
                        GET_PLAN, GRAPH, GRAPH_DOT, GRAPH_STATE, LATCHED_QOS,
                        next_action_topic, NODE_NAME, private, REPORT_QUEUE_DEPTH,
                        REPORT_SUBSCRIPTION_QOS, REPORT_TOPICS, RESET, UNDO)
from .parameters import (load_agent_config, load_task_graph, LoadedGraph, PARAMETERS,
                         PlannerConfigError)
from .process import (defer_unused_imports, EXIT_USAGE, ignore_late_interrupts, init_ros,
                      RosArgumentsError, spin_until_shutdown)
from .share import find_share_directory, ShareNotFoundError
from .state_out import StateOutput
from .wire import message_excerpt, report_payload

#: Rejections logged one by one in a second; beyond this they are counted (all are on
#: ~/events), so a flood of junk cannot turn into a flood of log lines.
REJECTIONS_LOGGED_PER_SECOND = 20
#: Offered items the start-up log names; a big graph offers thousands at once.
OFFERED_LOGGED = 10
#: Seconds a thread holds the interpreter before another may run (Python's default: 0.005).
GIL_SWITCH_INTERVAL = 0.001
#: Reports the worker applies in one go (one journal fsync, one state publication): bounds
#: the delay a batch adds to the answer of its first report.
MAX_BATCH = 100
#: The `source` of the events the node sends of its own accord.
JOURNAL_SOURCE = 'journal'
GRAPH_SWITCH_SOURCE = 'graph_file'
#: The `action` of the events that say the graph was switched, or that a switch failed.
GRAPH_SWITCHED = 'graph_switched'
GRAPH_REFUSED = 'graph_refused'
#: Report actions (the others are undo, reset and the node's own events).
_REPORT_ACTIONS = frozenset(REPORT_TOPICS.values())


class PlannerNode(Node):
    """The AND/OR graph task planner as a ROS 2 node (named ``andor_planner``).

    Parameters (see `parameters.PARAMETERS` for the descriptions):
        graph_file (string, '' = shipped example; settable at run time: loaded off the
        executor, see graph_switch.py), allow_lower_outside, agents_file, human_suffix,
        human_agent, robot_agent, auto_solve_parents, lower_leaves ('auto' or 'report'),
        failures_to_block, journal_file (all read-only), publish_dot (bool),
        publish_period (double, 0 to 1 s), dot_period (double, 0 to 60 s),
        progress_period (double, 0 to 60 s),
        diagnostics_period (double, 0.1 to 60 s).

    Subscriptions (std_msgs/String, taken serialized so the size limit applies before
    decoding; reliable, volatile, keep-all: reports not taken yet wait in DDS, never
    dropped on the node's side; at most REPORT_QUEUE_DEPTH wait for the worker, beyond
    that a report is refused as overloaded):
        ~/solved_nodes, ~/solved_hyperarcs, ~/failed_hyperarcs: a bare name,
        {"name", "graph", "agent"} or a list; ~/agent_availability.

    Publishers:
        ~/feasible, ~/assignments (JSON), ~/<agent>/next_action (``scope:arc`` or ''),
        ~/graph_dot (DOT text): std_msgs/String, latched (reliable, transient_local, depth
        1), published when the planner's state changed, at most every publish_period
        (dot_period) seconds, always the latest state; the DOT only while someone
        subscribes to it.
        ~/feasible_delta (JSON, reliable, volatile, depth DELTA_QUEUE_DEPTH): what changed
        in ~/feasible, beside each of its publications, while someone subscribes to it.
        ~/events (std_msgs/String JSON, reliable, volatile, depth EVENTS_QUEUE_DEPTH, at
        most ANSWER_WINDOW unacknowledged: see answers.py): every report, undo and reset,
        accepted or rejected with a code and the reason (an accepted one only once it is
        in the journal); a graph switched or refused; a journal that can no longer be
        written.
        /diagnostics (diagnostic_msgs/DiagnosticArray), every diagnostics_period seconds.

    Services (std_srvs/Trigger, JSON in ``message``):
        ~/get_plan (plan document), ~/undo, ~/reset (event document).
    """

    def __init__(self, *, report_queue_limit: int = REPORT_QUEUE_DEPTH,
                 graph_loader: Callable[[str, bool], LoadedGraph] = load_task_graph,
                 freeze_long_lived: bool = False, **kwargs):
        """Declare parameters, load the graph and create the endpoints.

        Raises PlannerConfigError (and leaves nothing behind) when a parameter or file
        cannot be used, JournalLocked when another planner holds the journal.
        `report_queue_limit`: reports that may wait for the worker before more are refused
        as overloaded. `graph_loader(graph_file, allow_lower_outside)` loads a graph_file
        value, at start-up and for a run-time switch (on the switch's thread).
        `freeze_long_lived`: the node owns its process's garbage collector (`main` says
        so): it freezes what a run loads, see `_freeze_long_lived`; a node in someone
        else's process leaves it alone. Other
        keyword arguments go to `rclpy.node.Node` (context, parameter_overrides, ...).
        """
        super().__init__(NODE_NAME, **kwargs)
        # Guards the session: callbacks of a multi-threaded executor and direct
        # set_parameters() calls from other threads must see one report at a time.
        self._lock = threading.Lock()
        # Guards what answering counts and logs. Separate from the session's lock, so the
        # executor refuses a report under overload without waiting for the worker's batch.
        self._answer_lock = threading.Lock()
        self._counts = ReportCounts()
        self._manage_gc = freeze_long_lived
        self._frozen_session: Optional[Session] = None
        self._journal_error_told: Optional[str] = None
        self._rejections_second = 0
        self._rejections_in_second = 0
        self._queue_limit = report_queue_limit
        self._graph_loader = graph_loader
        self._stopping = False
        started = time.monotonic()
        try:
            self._agents, loaded_graph = self._configure()
            loaded = time.monotonic()
            self._session = self._open_session(loaded_graph)
            self._loaded = self._graph_in_use(loaded_graph)
        except BaseException:
            self.destroy_node()
            raise
        allow_outside = self._param('allow_lower_outside')
        self._switch = GraphSwitch(lambda value: graph_loader(value, allow_outside),
                                   self._session.planner_for, self._apply_switch,
                                   self._refuse_switch, self.get_logger().error)
        # Reports wait here, in arrival order, for the worker thread.
        self._queue: collections.deque[tuple[str, str, bytes]] = collections.deque()
        self._queue_changed = threading.Condition()
        # A batch is being applied (by the worker, or by an executor callback that found
        # the node idle): the next one waits for it, so reports keep their order.
        self._applying = False
        opened = time.monotonic()
        if self._manage_gc:
            # Before the first publication: its plan and texts would otherwise set off a
            # full collection over everything just loaded (190 ms at 10 000 legs).
            self._freeze_long_lived()
        self._create_endpoints()
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._log_start()
        self._publish_state(force=True)
        self._tell_journal_error()
        self._log_ready(started, loaded, opened)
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
            loaded = self._graph_loader(self._param('graph_file'),
                                        self._param('allow_lower_outside'))
        except PlannerConfigError as err:
            problems += err.lines
        if problems:
            raise PlannerConfigError(problems)
        return agents, loaded

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _open_session(self, loaded: LoadedGraph) -> Session:
        """The session, resumed from the journal (on the graph its run had switched to,
        if it had). Raises JournalLocked when another planner holds the journal."""
        allow_outside = self._param('allow_lower_outside')
        session = Session(loaded.graph, self._agents,
                          auto_solve_parents=self._param('auto_solve_parents'),
                          lower_leaves=self._param('lower_leaves'),
                          failures_to_block=self._param('failures_to_block'),
                          journal_file=self._param('journal_file') or None,
                          log=self.get_logger().warning,
                          graph_loader=lambda path: load_graph(
                              path, allow_outside=allow_outside))
        self._log_graph_warnings(session.graph)
        if session.replayed:
            self.get_logger().info(f'resumed from the journal: {session.replayed} entries '
                                   'replayed')
        # What the progress log compares with: a resumed run that is solved already is
        # said so by the start-up log, not again as news.
        self._was_solved = session.planner.solved
        self._was_dead_end = session.planner.dead_end
        return session

    def _graph_in_use(self, loaded: LoadedGraph) -> LoadedGraph:
        """The graph the session is on: the command line's, or the one the journal's run
        had switched to at run time; then graph_file names that one, so the parameter
        always says which graph the node is on."""
        graph = self._session.graph
        if graph is loaded.graph:
            return loaded
        self.set_parameters([Parameter('graph_file', value=graph.path)])
        self.get_logger().warning(
            f'graph_file is now {graph.path}, the graph the journal\'s run had switched '
            f'to, not {loaded.path} from the command line')
        return LoadedGraph(graph, graph.path, 'the journal (the run had switched to it)')

    def _log_graph_warnings(self, graph: TaskGraph) -> None:
        for warning in graph.warnings:
            self.get_logger().warning(str(warning))
        for key in self._agents.unknown_assignments(graph):
            self.get_logger().warning(f'agents: "{key}" assigns no hyper-arc of this graph')

    def _latched_publisher(self, topic: str) -> Publisher:
        return self._publisher(String, topic, LATCHED_QOS)

    def _publisher(self, kind, topic: str, qos, **callbacks) -> Publisher:
        """A publisher without rclpy's default event handlers: two per publisher, each a
        waitable every executor cycle walks (a third of the node's wait set), for a warning
        the subscriber's side logs as well (incompatible QoS or type)."""
        return self.create_publisher(kind, private(topic), qos,
                                     event_callbacks=PublisherEventCallbacks(
                                         use_default_callbacks=False, **callbacks))

    def _create_endpoints(self) -> None:
        self._state = StateOutput(
            lambda: self._session.planner,
            {FEASIBLE: self._latched_publisher(FEASIBLE),
             FEASIBLE_DELTA: self._publisher(String, FEASIBLE_DELTA, DELTA_QOS),
             ASSIGNMENTS: self._latched_publisher(ASSIGNMENTS),
             GRAPH: self._latched_publisher(GRAPH),
             # The picture is built only for a subscriber: the publisher says when one appears.
             GRAPH_STATE: self._publisher(String, GRAPH_STATE, LATCHED_QOS, matched=lambda
                                          info: self._state.on_dot_matched(info)),
             GRAPH_DOT: self._publisher(String, GRAPH_DOT, LATCHED_QOS, matched=lambda
                                        info: self._state.on_dot_matched(info))},
            {agent: self._latched_publisher(next_action_topic(agent))
             for agent in self._agents.agents},
            publish_period=self._param('publish_period'),
            dot_period=self._param('dot_period'),
            progress_period=self._param('progress_period'),
            dot_enabled=lambda: self._param('publish_dot'), wake=self._wake_worker)
        self._answers = AnswerChannel(
            self._publisher(String, EVENTS, EVENTS_QOS), ANSWER_WINDOW,
            ANSWER_PATIENCE, lambda: self._stopping or not self.context.ok(),
            self.get_logger().warning, self.get_logger().info)
        self._diagnostics_pub = self._publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        for topic, kind in REPORT_TOPICS.items():
            # raw=True: the callback gets the serialized message, so an oversized one is
            # refused before it is decoded at all.
            self.create_subscription(
                String, private(topic),
                lambda raw, kind=kind, topic=topic: self._on_report(kind, topic, raw),
                REPORT_SUBSCRIPTION_QOS, raw=True)
        self.create_service(Trigger, private(GET_PLAN), self._on_get_plan)
        self.create_service(Trigger, private(UNDO), self._on_undo)
        self.create_service(Trigger, private(RESET), self._on_reset)
        self._diagnostics_timer = self.create_timer(self._param('diagnostics_period'),
                                                    self._publish_diagnostics)
        # Triggered by the graph switch's loader thread: parameters are set on the
        # executor, like every other change of them.
        self._put_back_guard = self.create_guard_condition(self._put_graph_file_back)

    def _log_start(self) -> None:
        log = self.get_logger()
        g = self._loaded.graph
        log.info(f'graph {self._loaded.path} ({self._loaded.origin})')
        log.info(f'loaded {g.top.scope}: {len(g.instances)} graph instance(s), '
                 f'{len(g.nodes)} nodes, {len(g.arcs)} hyper-arcs, depth {g.depth}; agents '
                 + ', '.join(self._agents.agents))
        planner = self._session.planner
        feasible = list(planner.feasible())
        offered = ', '.join(f'{item.kind} {scoped_name(item)} (cost {cost})'
                            for item, cost in feasible[:OFFERED_LOGGED]) or 'nothing'
        if len(feasible) > OFFERED_LOGGED:
            offered += f' and {len(feasible) - OFFERED_LOGGED} more'
        state = 'solved' if planner.solved else (
            f'dead end: {planner.dead_end_reason()}' if planner.dead_end
            else f'remaining cost {planner.remaining_cost}')
        log.info(f'offered first: {offered}; {state}')

    def _log_ready(self, started: float, loaded: float, opened: float) -> None:
        """Where start-up went: on a big graph it takes seconds, and they are the
        loader's, the planner's or the node's."""
        now = time.monotonic()
        age = process_age()
        self.get_logger().info(
            f'ready: first state published {now - started:.2f} s after the node was created '
            f'(graph loaded in {loaded - started:.2f} s, planner state {opened - loaded:.2f} '
            f's, endpoints and first publication {now - opened:.2f} s)'
            + ('' if age is None else f', {age:.2f} s after the process started'))

    # ------------------------------------------------------------------------------------
    # state out
    def _publish_state(self, force: bool = False, now: bool = False) -> None:
        """Log news (solved, a dead end), then republish the state if it changed (see
        `StateOutput.changed`). Called under the lock, after the journal has the change."""
        self._log_progress()
        self._state.changed(force, now)

    def _wake_worker(self) -> None:
        """The worker sleeps until reports come or a held-back publication is due."""
        with self._queue_changed:
            self._queue_changed.notify()

    def _log_progress(self) -> None:
        """Say when the task becomes solved, or a dead end (once each time it becomes so,
        however many reports or publications follow)."""
        planner = self._session.planner
        solved, dead_end = planner.solved, planner.dead_end
        if solved and not self._was_solved:
            self.get_logger().info(f'task solved: {planner.graph.top.scope}, '
                                   f'{planner.accepted_count} report(s) accepted')
        if dead_end and not self._was_dead_end:
            self.get_logger().warning(f'dead end: {planner.dead_end_reason()}')
        self._was_solved, self._was_dead_end = solved, dead_end

    def _freeze_long_lived(self) -> None:
        """Move the loaded graph and planner out of the garbage collector's sight: they live
        as long as the run, and at 10 000 legs each full collection would walk their
        250 000 objects again (190 ms, in the middle of a report). A graph switch collects
        the old run's first (the worker calls this again then)."""
        if self._frozen_session is not None:
            gc.unfreeze()
            self._frozen_session = None
            gc.collect()
        gc.freeze()
        self._frozen_session = self._session

    def _publish_events(self, outcomes: list[Outcome], source: str,
                        revision: Optional[int] = None) -> None:
        """One event per outcome of a message; `revision`: the planner's once the message
        was handled (default: now). Needs no session lock."""
        if revision is None:
            revision = self._session.planner.revision
        with self._answer_lock:
            for outcome in outcomes:
                if not outcome.accepted:
                    self._counts.rejected += 1
                    self._log_rejection(source, outcome)
                elif outcome.action in _REPORT_ACTIONS:
                    self._counts.accepted += 1
                self._answers.publish(dumps(event_document(outcome, revision, source)))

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
            code = f' [{outcome.code}]' if outcome.code else ''
            self.get_logger().info(f'{source}: rejected {outcome.name!r}{code}: '
                                   f'{outcome.reason}')

    def _announce(self, outcome: Outcome, source: str) -> None:
        """An event the node sends of its own accord (a graph switch, a journal that
        failed): on ~/events like the answers, but no report is counted."""
        self._answers.publish(dumps(event_document(outcome, self._session.planner.revision,
                                                   source)))

    def _tell_journal_error(self) -> None:
        """Say once, on the log and on ~/events, that the journal cannot be written: from
        now on every report is refused. Called under the lock."""
        error = self._session.journal_error
        if error is None or error == self._journal_error_told:
            return
        self._journal_error_told = error
        reason = (f'the journal cannot be written ({error}); every report, undo and reset '
                  'is refused until the node is restarted with a journal it can write')
        self.get_logger().error(reason)
        self._announce(Outcome.rejected(
            'journal', self._session.journal_file or '', None,
            Rejection(RejectionCode.JOURNAL_ERROR, reason)), JOURNAL_SOURCE)

    def diagnostic_status(self) -> DiagnosticStatus:
        """The planner's health as one diagnostic status."""
        # Read without the answer lock: while the answers wait for a slow subscriber
        # (answers.py), the counts may be one answer behind, and diagnostics go on.
        counts = ReportCounts(self._counts.accepted, self._counts.rejected)
        loading = self._switch.loading
        return planner_status(self.get_name(), self._session, self._loaded.path, counts,
                              len(self._queue), loading.path if loading else '',
                              (self._answers.waits, self._answers.waited,
                               self._answers.waiting))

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
            if not self.context.ok():
                # A signal shut the context down while this callback ran (the diagnostics
                # timer, say): its publishers are gone, and that is the shutdown, no bug.
                return
            self.get_logger().error(f'{what}: internal error {type(err).__name__}: {err}\n'
                                    + traceback.format_exc())

    def _on_report(self, kind: str, source: str, serialized: bytes) -> None:
        """Executor callback: hand the report to the worker; never waits for the worker
        (not even when refusing: answering needs no session lock). A report that finds
        the node idle, with no journal to write, is applied here at once: the hand-over to
        the worker thread would be most of its latency."""
        with self._queue_changed:
            # Not even then does it wait: the session may be busy in another thread.
            # Nor may its answer wait for the subscribers on the executor's thread.
            inline = not self._queue and not self._applying and self._answers.has_room \
                and self._session.journal_file is None and self._lock.acquire(blocking=False)
            if inline:
                self._applying = True
            elif len(self._queue) < self._queue_limit:
                self._queue.append((kind, source, serialized))
                self._queue_changed.notify()
                return
        if inline:
            try:
                with self._guarded(f'a report on {source}'):
                    self._apply_batch([(kind, source, serialized)])
            finally:
                self._lock.release()
                self._done_applying()
            return
        # Refused explicitly rather than dropped: the client learns it must send it again.
        outcome = Outcome.rejected(kind, message_excerpt(serialized), None, Rejection(
            RejectionCode.OVERLOADED, f'refused: the planner is overloaded '
            f'({self._queue_limit} reports waiting); nothing was applied, send it again '
            'later'))
        with self._guarded(f'a report on {source}'):
            self._publish_events([outcome], source)

    def _work(self) -> None:
        """The worker thread: applies the queued reports in arrival order, a batch at a
        time (one journal fsync per batch, then the events, then the state), and publishes
        pending state changes when they are due."""
        while True:
            batch = self._next_batch()
            if batch is None:
                return
            try:
                with self._lock:
                    if batch:
                        self._apply_batch(batch)
                    self._state.publish_due()
                    if self._manage_gc and self._session is not self._frozen_session:
                        self._freeze_long_lived()       # a new run: the graph switched
            except Exception as err:  # noqa: B902 - a bug must cost one batch, not the node
                if not self.context.ok():
                    return      # shutting down: the publishers are gone
                self.get_logger().error(f'reports: internal error {type(err).__name__}: '
                                        f'{err}\n' + traceback.format_exc())
            finally:
                self._done_applying()

    def _done_applying(self) -> None:
        """The worker's turn (or an executor callback's) is over: reports queued meanwhile
        go to the worker."""
        with self._queue_changed:
            self._applying = False
            self._queue_changed.notify()

    def _next_batch(self) -> Optional[list[tuple[str, str, bytes]]]:
        """Wait until reports are queued, a pending publication or plan summary is due, or
        a picture owed may have found a subscriber; take up to MAX_BATCH reports (maybe
        none). None: the node is stopping."""
        with self._queue_changed:
            while not self._stopping:
                due: list[float] = []
                if not self._applying:      # else the one applying notifies when done
                    if self._queue or self._state.dot_wanted:
                        break
                    due = self._state.due_in()
                    if due and min(due) <= 0:
                        break
                self._queue_changed.wait(min(due) if due else None)
            if self._stopping:
                return None
            self._applying = True
            return [self._queue.popleft() for _ in range(min(len(self._queue), MAX_BATCH))]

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
                results[i] = [Outcome.rejected(kind, message_excerpt(serialized), None,
                                               Rejection(RejectionCode.MALFORMED,
                                                         f'malformed report: {err}'))]
        try:
            applied = self._session.submit_all([(kind, data) for _, kind, data in readable])
            for (i, _, _), outcomes in zip(readable, applied):
                results[i] = outcomes
        except Exception as err:  # noqa: B902 - a bug must cost these reports, not the node
            self.get_logger().error(f'reports: internal error {type(err).__name__}: {err}\n'
                                    + traceback.format_exc())
        self._publish_state()
        for (kind, source, serialized), outcomes in zip(batch, results):
            outcomes = outcomes or [Outcome.rejected(
                kind, message_excerpt(serialized), None, Rejection(
                    RejectionCode.INTERNAL_ERROR,
                    'internal error in the planner node; see its log'))]
            # Each event carries the revision its own message led to, as if the batch had
            # been handled one message at a time (an accepted report is one revision).
            revision += sum(outcome.accepted for outcome in outcomes)
            self._publish_events(outcomes, source, revision)
        self._tell_journal_error()

    def _on_get_plan(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded(GET_PLAN), self._lock:
            response.message = dumps(plan_document(self._session.planner))
            response.success = True
        return response

    def _on_undo(self, request: Trigger.Request,
                 response: Trigger.Response) -> Trigger.Response:
        return self._change_service(UNDO, response)

    def _on_reset(self, request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        return self._change_service(RESET, response)

    def _change_service(self, name: str, response: Trigger.Response) -> Trigger.Response:
        """Undo or reset: the session's method of that name, under the lock (the session
        is looked up there, as a graph switch replaces it)."""
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded(name), self._lock:
            outcome = getattr(self._session, name)()
            self._publish_state(now=True)
            self._publish_events([outcome], name)
            self._tell_journal_error()
            response.success = outcome.accepted
            response.message = dumps(event_document(outcome, self._session.planner.revision,
                                                    name))
        return response

    # ------------------------------------------------------------------------------------
    # parameters at run time
    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change before it is applied. A new graph_file gets only the checks that
        cost nothing here (see graph_switch.py): it loads after the reply, off the
        executor. Types, ranges and read-only were checked by rclpy against the
        descriptors before this is called."""
        for parameter in parameters:
            if parameter.name != 'graph_file' or self._switch.putting_back(parameter.value):
                continue
            try:
                refusal = self._switch.request(parameter.value, self._param('graph_file'))
            except Exception as err:  # noqa: B902 - a bug must not take the node down
                self.get_logger().error(traceback.format_exc())
                return SetParametersResult(successful=False, reason=f'internal error: {err}')
            if refusal is not None:
                reason = (f'graph_file {parameter.value!r} refused, keeping '
                          f'{self._loaded.path}: {refusal}')
                self.get_logger().error(reason)
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        names = {p.name: p for p in parameters}
        if 'graph_file' in names:
            request = self._switch.loading
            if self._switch.putting_back(names['graph_file'].value):
                self._switch.finished()
            elif request is not None:
                self.get_logger().info(f'graph_file: loading {request.path} off the '
                                       f'executor; the node stays on {self._loaded.path} '
                                       'until it is ready')
                self._switch.start()
        with self._guarded('parameter change'), self._lock:
            if 'publish_dot' in names:
                self._state.publish_dot()
            if 'publish_period' in names:
                self._state.publish_period = names['publish_period'].value
            if 'dot_period' in names:
                self._state.dot_period = names['dot_period'].value
            if 'progress_period' in names:
                self._state.progress_period = names['progress_period'].value
            if 'diagnostics_period' in names:
                self.destroy_timer(self._diagnostics_timer)
                self._diagnostics_timer = self.create_timer(
                    names['diagnostics_period'].value, self._publish_diagnostics)

    def _apply_switch(self, request: SwitchRequest, loaded: LoadedGraph,
                      planner: Planner) -> None:
        """The loader thread's end: switch to the loaded graph in one step, under the lock
        (the journal has the switch before anything is published); the new planner counts
        revisions on from the old one's, so a client ordering documents by revision never
        goes back."""
        outcome: Optional[Outcome] = None
        with self._guarded('graph switch'), self._lock:
            if self._session.closed:
                return      # the node is stopping
            outcome = self._session.switch_graph(loaded.graph, planner)
            if outcome.accepted:
                self._loaded = loaded
                top = loaded.graph.top.scope
                self.get_logger().info(f'switched graph: now {top} ({loaded.path}), loaded '
                                       f'in {time.monotonic() - request.started:.1f} s')
                self._log_graph_warnings(loaded.graph)
                self._log_start()
                self._publish_state(force=True)
                self._announce(Outcome(True, GRAPH_SWITCHED, loaded.path, top,
                                       f'switched to graph {top} from {loaded.path}; '
                                       'starting over on it'), GRAPH_SWITCH_SOURCE)
            self._tell_journal_error()
        if outcome is not None and outcome.accepted:
            self._switch.finished()
            return
        # The session refused it (its journal cannot be written), or a bug interrupted it
        # before the switch: the node is on the old graph, so graph_file goes back.
        self._switch.refused()
        if outcome is None:
            self._refuse_switch(request, ['internal error while switching; see the node '
                                          'log'], RejectionCode.INTERNAL_ERROR)
        else:
            self._refuse_switch(request, [outcome.reason], outcome.code)

    def _refuse_switch(self, request: SwitchRequest, problems: list[str],
                       code: RejectionCode = RejectionCode.GRAPH_ERROR) -> None:
        """A switch that failed: say so (the problems quote at most a token of a graph
        file, nothing of any other file), then put graph_file back on the executor."""
        reason = (f'graph_file {request.path} not loaded, keeping {self._loaded.path}:\n'
                  + '\n'.join(problems))
        with self._guarded('graph switch'), self._lock:
            if self._session.closed:
                return
            self.get_logger().error(reason)
            self._announce(Outcome.rejected(GRAPH_REFUSED, request.path, None,
                                            Rejection(code, reason)), GRAPH_SWITCH_SOURCE)
        self._put_back_guard.trigger()

    def _put_graph_file_back(self) -> None:
        """Executor: graph_file goes back to the graph the node is on (a refused switch)."""
        request = self._switch.loading
        if request is None:
            return
        with self._guarded('graph_file put back'):
            self.set_parameters([Parameter('graph_file', value=request.previous)])
        self._switch.finished()

    def destroy_node(self) -> None:
        """Stop the worker (reports still queued are dropped, unanswered, as they would be
        in the subscription's queue), close the journal, then the node."""
        switch = getattr(self, '_switch', None)
        if switch is not None:
            switch.stop()       # a load under way is not waited for: it changes nothing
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


def process_age() -> Optional[float]:
    """Seconds since this process started (Linux; None elsewhere)."""
    try:
        with open('/proc/self/stat', encoding='ascii') as stream:
            started = int(stream.read().rsplit(')', 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - started / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError, AttributeError):
        return None


def main(args: Optional[list[str]] = None) -> int:
    """Run the planner node until SIGINT/SIGTERM; exit 1 on a configuration error, 2 when
    the ROS arguments cannot be used (a missing or broken params file, say)."""
    # Two threads share the interpreter here (the executor takes reports, the worker
    # applies them), and a hand-over between them waits up to the switch interval: 5 ms by
    # default, which under load was most of a report's latency.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    defer_unused_imports()
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        config = os.path.join(find_share_directory().path, 'config')
    except ShareNotFoundError:
        config = None
    untuned = use_node_profiles(config)
    try:
        init_ros(sys.argv if args is None else args)
    except RosArgumentsError as err:
        logger.fatal(f'not started: {err}')
        return EXIT_USAGE
    if untuned:
        logger.info(untuned)
    try:
        node = PlannerNode(freeze_long_lived=True)
    except PlannerConfigError as err:
        for line in err.lines:
            logger.error(line)
        logger.fatal('not started: fix the problems above')
        rclpy.try_shutdown()
        return 1
    except JournalLocked as err:
        # The planner that holds the journal goes on untouched; this one never wrote it.
        logger.fatal(f'not started: {err}')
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


if __name__ == '__main__':
    sys.exit(main())

"""The ROS 2 face of the planner: topics and services in, core calls, JSON documents out.

This module only wires things together. Every report goes to `Session.submit`, every payload
comes from `andor_planner.core.documents`; names and QoS are `interface`'s, the parameters
`parameters`', the wire format `wire`'s, the reports' queue and worker `report_queue`'s,
what is published of the state and when `state_out`'s, the answers and their flow control
`answers`', a run-time graph switch `graph_switch`'s, the health `diagnostics`', the log
lines about the run `node_log`'s, the garbage collector `long_lived`'s and the process's
start and end `process`'.

Run it as ``ros2 run andor_planner planner_node``, ``planner_node`` (console script) or
``python -m andor_planner.ros.planner_node``; see ``docs/ros_interface.md``.
"""
from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
import time
import traceback
from typing import Callable, ContextManager, Iterator, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
import rclpy.logging
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from ..core.documents import dumps, event_document, plan_document
from ..core.journal import JournalLocked
from ..core.outcomes import Outcome, Rejection, RejectionCode
from ..core.planner import Planner
from ..core.problems import ReportFormatError
from ..core.session import Session
from .answers import AnswerChannel, Answers
from .dds_profiles import use_node_profiles
from .diagnostics import planner_status
from .graph_switch import (GraphSwitch, GRAPH_SWITCH_SOURCE, Refusal, switched_event,
                           SwitchRequest)
from .interface import (ANSWER_PATIENCE, ANSWER_WINDOW, ASSIGNMENTS, DELTA_QOS, DIAGNOSTICS,
                        DIAGNOSTICS_QOS, EVENTS, EVENTS_QOS, FEASIBLE, FEASIBLE_DELTA,
                        GET_PLAN, GRAPH, GRAPH_DOT, GRAPH_STATE, LATCHED_QOS,
                        next_action_topic, NODE_NAME, private, REPORT_QUEUE_DEPTH,
                        REPORT_SUBSCRIPTION_QOS, REPORT_TOPICS, RESET, UNDO)
from .long_lived import LongLivedFreezer
from .node_log import (graph_warnings, OFFERED_LOGGED, ProgressLog, ready_line,
                       RejectionLog, start_lines)
from .parameters import (apply_run_time, declare_and_load, load_task_graph, LoadedGraph,
                         open_session, PlannerConfigError)
from .process import (defer_unused_imports, EXIT_USAGE, ignore_late_interrupts, init_ros,
                      RosArgumentsError, spin_until_shutdown)
from .report_queue import Admission, MAX_BATCH, ReportQueue
from .share import find_share_directory, ShareNotFoundError
from .state_out import StateOutput
from .wire import message_excerpt, report_payload

# MAX_BATCH and OFFERED_LOGGED are the node's figures too: tests size their bursts by them.
__all__ = ['main', 'MAX_BATCH', 'OFFERED_LOGGED', 'PlannerNode']

#: Seconds a thread holds the interpreter before another may run (Python's default: 0.005).
GIL_SWITCH_INTERVAL = 0.001
#: A report as it waits for the worker: (kind, source topic, serialized message).
Report = tuple[str, str, bytes]


class PlannerNode(Node):
    """The AND/OR graph task planner as a ROS 2 node (named ``andor_planner``). Names and
    QoS are `interface`'s; docs/ros_interface.md has the whole contract.

    Parameters (`parameters.PARAMETERS` has the descriptions and ranges): graph_file
    ('' = the shipped example; settable at run time, loaded off the executor: see
    graph_switch.py); read-only: allow_lower_outside, agents_file, human_suffix,
    human_agent, robot_agent, auto_solve_parents, lower_leaves, failures_to_block,
    journal_file; settable: publish_dot, publish_period, dot_period, progress_period,
    diagnostics_period.

    Subscriptions (std_msgs/String, taken serialized so the size limit applies before
    decoding; reliable keep-all: reports not taken yet wait in DDS; at most
    REPORT_QUEUE_DEPTH wait for the worker, beyond that one is refused as overloaded):
    ~/solved_nodes, ~/solved_hyperarcs, ~/failed_hyperarcs (a name, {"name", "graph",
    "agent"} or a list), ~/agent_availability.

    Publishers (std_msgs/String): ~/feasible, ~/assignments, ~/graph (JSON),
    ~/<agent>/next_action, ~/graph_state and ~/graph_dot (only while someone subscribes):
    latched, the latest state at most
    every publish_period (dot_period) seconds; ~/feasible_delta (JSON) beside ~/feasible;
    ~/events (JSON, flow-controlled: answers.py): every report, undo and reset answered,
    accepted (once in the journal) or rejected with a code and the reason, a graph
    switched or refused, a journal that can no longer be written. /diagnostics
    (diagnostic_msgs/DiagnosticArray) every diagnostics_period seconds.

    Services (std_srvs/Trigger, JSON in ``message``): ~/get_plan (plan document), ~/undo,
    ~/reset (event document).
    """

    def __init__(self, *, report_queue_limit: int = REPORT_QUEUE_DEPTH,
                 graph_loader: Callable[[str, bool], LoadedGraph] = load_task_graph,
                 freeze_long_lived: bool = False, **kwargs):
        """Declare parameters, load the graph and create the endpoints. Raises
        PlannerConfigError (leaving nothing behind) when a parameter or file cannot be
        used, JournalLocked when another planner holds the journal.

        `report_queue_limit`: reports that may wait for the worker before more are refused
        as overloaded. `graph_loader(graph_file, allow_lower_outside)` loads a graph_file
        value (for a run-time switch, on the switch's thread). `freeze_long_lived`: the
        node owns its process's garbage collector (`main` says so; long_lived.py). Other
        keyword arguments go to `rclpy.node.Node` (context, parameter_overrides, ...).
        """
        super().__init__(NODE_NAME, **kwargs)
        # Guards the session: callbacks of a multi-threaded executor and direct
        # set_parameters() calls from other threads must see one report at a time.
        self._lock = threading.Lock()
        self._freezer = LongLivedFreezer() if freeze_long_lived else None
        self._stopping = False
        log = self.get_logger()
        started = time.monotonic()
        try:
            self._agents, loaded_graph = declare_and_load(self, graph_loader)
            loaded = time.monotonic()
            self._session, self._loaded = open_session(self, self._agents, loaded_graph)
        except BaseException:
            self.destroy_node()
            raise
        allow_outside = self._param('allow_lower_outside')
        self._switch = GraphSwitch(lambda value: graph_loader(value, allow_outside),
                                   self._session.planner_for, self._apply_switch,
                                   self._refuse_switch, log.error)
        # A resumed run that is solved already is said so at start-up, not again as news.
        self._progress = ProgressLog(self._session.planner, log.info, log.warning)
        self._reports: ReportQueue[Report] = ReportQueue(
            self._lock, self._apply_batch, limit=report_queue_limit, after=self._after_batch,
            due_in=lambda: worker_due_in(self._state), on_error=self._report_error,
            # Applied on the executor's thread only if its answer cannot wait for the
            # subscribers there, and no journal is to be written first.
            inline_ok=lambda: (self._answers.channel.has_room
                               and self._session.journal_file is None))
        opened = time.monotonic()
        if self._freezer is not None:
            # Before the first publication: its plan and texts would otherwise set off a
            # full collection over everything just loaded (190 ms at 10 000 legs).
            self._freezer.hold(self._session)
        self._create_endpoints()
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._log_start()
        self._publish_state(force=True)
        self._answers.tell_journal_error(self._session)
        log.info(ready_line(started, loaded, opened))
        self._reports.start()

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _log_start(self, switched: bool = False) -> None:
        """What the run starts on (the graph's warnings after a switch)."""
        log = self.get_logger()
        for line in graph_warnings(self._loaded.graph, self._agents) if switched else []:
            log.warning(line)
        for line in start_lines(self._loaded, self._agents, self._session.planner):
            log.info(line)

    def _create_endpoints(self) -> None:
        pub = functools.partial(quiet_publisher, self)
        self._state = StateOutput(
            lambda: self._session.planner,
            state_publishers(pub, lambda info: self._state.on_dot_matched(info)),
            {agent: pub(String, next_action_topic(agent))
             for agent in self._agents.agents},
            publish_period=self._param('publish_period'),
            dot_period=self._param('dot_period'),
            progress_period=self._param('progress_period'),
            dot_enabled=lambda: self._param('publish_dot'), wake=self._reports.wake)
        log = self.get_logger()
        self._answers = Answers(
            answer_channel(pub(String, EVENTS, EVENTS_QOS),
                           lambda: self._stopping or not self.context.ok(), log),
            REPORT_TOPICS.values(), RejectionLog(log.info), log.error)
        self._diagnostics_pub = pub(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        for topic, kind in REPORT_TOPICS.items():
            # raw=True: the callback gets the serialized message, so an oversized one is
            # refused before it is decoded at all.
            self.create_subscription(
                String, private(topic),
                lambda raw, kind=kind, topic=topic: self._on_report(kind, topic, raw),
                REPORT_SUBSCRIPTION_QOS, raw=True)
        self.create_service(Trigger, private(GET_PLAN), self._on_get_plan)
        self.create_service(Trigger, private(UNDO), lambda _, r: self._change(UNDO, r))
        self.create_service(Trigger, private(RESET), lambda _, r: self._change(RESET, r))
        self._diagnostics_timer = self.create_timer(self._param('diagnostics_period'),
                                                    self._publish_diagnostics)
        # Triggered by the graph switch's loader thread: parameters are set on the
        # executor, like every other change of them.
        self._put_back_guard = self.create_guard_condition(self._put_graph_file_back)

    # ---- state and answers out -------------------------------------------------------------
    def _publish_state(self, force: bool = False, now: bool = False) -> None:
        """Log news (solved, a dead end), then republish the state if it changed (see
        `StateOutput.changed`). Called under the lock, after the journal has the change."""
        self._progress.update(self._session.planner)
        self._state.changed(force, now)

    def diagnostic_status(self) -> DiagnosticStatus:
        """The planner's health as one diagnostic status."""
        # Read without the answers' lock: while they wait for a slow subscriber the
        # counts may be one answer behind, and diagnostics go on.
        channel, loading = self._answers.channel, self._switch.loading
        return planner_status(
            self.get_name(), self._session, self._loaded.path, self._answers.counts,
            len(self._reports), loading.path if loading else '',
            (channel.waits, channel.waited, channel.waiting))

    def _publish_diagnostics(self) -> None:
        with self._guarded('diagnostics'), self._lock:
            self._diagnostics_pub.publish(DiagnosticArray(
                header=Header(stamp=self.get_clock().now().to_msg()),
                status=[self.diagnostic_status()]))

    # ---- reports and services in -----------------------------------------------------------
    @contextlib.contextmanager
    def _guarded(self, what: str) -> Iterator[None]:
        """Log and swallow anything a callback raises: no client can take the node down."""
        try:
            yield
        except Exception as err:  # noqa: B902 - a bug must cost one request, not the node
            self._report_error(err, what)

    def _report_error(self, err: Exception, what: str = 'reports') -> bool:
        """Log a bug a callback or the worker ran into; False once the node shuts down
        (a signal took the context and its publishers while it ran: no bug)."""
        if not self.context.ok():
            return False
        self.get_logger().error(f'{what}: internal error {type(err).__name__}: {err}\n'
                                + traceback.format_exc())
        return True

    def _on_report(self, kind: str, source: str, serialized: bytes) -> None:
        """Executor callback: to the queue (report_queue.py), never waiting for the worker.
        Refused explicitly rather than dropped: the client learns to send it again."""
        if self._reports.offer((kind, source, serialized)) is not Admission.REFUSED:
            return
        with self._guarded(f'a report on {source}'):
            self._answers.answer([overloaded(kind, serialized, self._reports.limit)], source,
                                 self._session.planner.revision)

    def _after_batch(self) -> None:
        """The worker, after a batch: what is due goes out; a new run is frozen in turn."""
        self._state.publish_due()
        if self._freezer is not None:
            self._freezer.hold(self._session)

    def _apply_batch(self, batch: list[Report]) -> None:
        """Apply a batch of serialized reports and answer each on ~/events (under the
        lock). Nothing is published before the journal has the batch on disk."""
        answers = batch_outcomes(self._session, batch, lambda: self._guarded('reports'))
        self._publish_state()
        for outcomes, source, revision in answers:
            self._answers.answer(outcomes, source, revision)
        self._answers.tell_journal_error(self._session)

    def _on_get_plan(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded(GET_PLAN), self._lock:
            response.message = dumps(plan_document(self._session.planner))
            response.success = True
        return response

    def _change(self, name: str, response: Trigger.Response) -> Trigger.Response:
        """~/undo or ~/reset: the session's method of that name, under the lock (the
        session is looked up there, as a graph switch replaces it)."""
        response.success, response.message = False, 'internal error; see the node log'
        with self._guarded(name), self._lock:
            outcome = getattr(self._session, name)()
            self._publish_state(now=True)
            self._answers.answer([outcome], name, self._session.planner.revision)
            self._answers.tell_journal_error(self._session)
            response.success = outcome.accepted
            response.message = dumps(event_document(outcome, self._session.planner.revision,
                                                    name))
        return response

    # ---- parameters and graph switches at run time -----------------------------------------
    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change before it is applied (rclpy checked types, ranges and read-only
        against the descriptors): a new graph_file gets the checks that cost nothing, see
        graph_switch.py."""
        for parameter in parameters:
            reason = parameter.name == 'graph_file' and self._switch.check(
                parameter.value, self._param('graph_file'), self._loaded.path)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == 'graph_file':
                self._switch.set_to(parameter.value, self._loaded.path,
                                    self.get_logger().info)
        with self._guarded('parameter change'), self._lock:
            apply_run_time(parameters, self._state, self._restart_diagnostics)

    def _restart_diagnostics(self, period: float) -> None:
        self.destroy_timer(self._diagnostics_timer)
        self._diagnostics_timer = self.create_timer(period, self._publish_diagnostics)

    def _apply_switch(self, request: SwitchRequest, loaded: LoadedGraph,
                      planner: Planner) -> Optional[Refusal]:
        """The loader thread's end: switch to the loaded graph in one step, under the lock
        (the journal has the switch before anything is published); the new planner counts
        revisions on from the old one's, so a client ordering documents by revision never
        goes back. Returns why not: the session refused (its journal cannot be written),
        or a bug interrupted it before the switch."""
        outcome: Optional[Outcome] = None
        with self._guarded('graph switch'), self._lock:
            if self._session.closed:
                return None     # the node is stopping
            outcome = self._session.switch_graph(loaded.graph, planner)
            if outcome.accepted:
                self._loaded = loaded
                self.get_logger().info(f'switched graph: now {loaded.graph.top.scope} '
                                       f'({loaded.path}), loaded in '
                                       f'{time.monotonic() - request.started:.1f} s')
                self._log_start(switched=True)
                self._publish_state(force=True)
                self._answers.announce(switched_event(loaded), GRAPH_SWITCH_SOURCE,
                                       self._session.planner.revision)
            self._answers.tell_journal_error(self._session)
        if outcome is None:
            return ['internal error while switching; see the node log'], \
                RejectionCode.INTERNAL_ERROR
        return None if outcome.accepted else ([outcome.reason], outcome.code)

    def _refuse_switch(self, request: SwitchRequest, event: Outcome) -> None:
        """A switch that failed: announce it, then put graph_file back on the executor
        (through the guard condition)."""
        with self._guarded('graph switch'), self._lock:
            if self._session.closed:
                return
            self._answers.announce(event, GRAPH_SWITCH_SOURCE, self._session.planner.revision)
        self._put_back_guard.trigger()

    def _put_graph_file_back(self) -> None:
        request = self._switch.loading
        if request is not None:
            with self._guarded('graph_file put back'):
                self.set_parameters([Parameter('graph_file', value=request.previous)])
            self._switch.finished()

    def destroy_node(self) -> None:
        """Stop the worker (reports still queued are dropped, unanswered, as they would be
        in the subscription's queue), close the journal, then the node."""
        self._stopping = True
        # A switch's load under way is not waited for: it changes nothing.
        for part in (getattr(self, name, None) for name in ('_switch', '_reports')):
            if part is not None:
                part.stop()
        session = getattr(self, '_session', None)
        if session is not None:
            with self._lock:
                session.close()
        super().destroy_node()


def batch_outcomes(session: Session, batch: list[Report],
                   guarded: Callable[[], ContextManager[None]]
                   ) -> list[tuple[list[Outcome], str, int]]:
    """Submit a batch of serialized reports to the session in one go (one journal fsync):
    for each report, its outcomes, its source and the revision its own message led to, as
    if the batch had been handled one message at a time (an accepted report is one
    revision). A malformed one is rejected as such; if `guarded()` swallowed a bug, every
    readable report of the batch is rejected as an internal error."""
    results: list[Optional[list[Outcome]]] = [None] * len(batch)
    readable: list[tuple[int, str, bytes]] = []
    for i, (kind, _, serialized) in enumerate(batch):
        try:
            readable.append((i, kind, report_payload(serialized)))
        except ReportFormatError as err:
            results[i] = [Outcome.rejected(kind, message_excerpt(serialized), None,
                                           Rejection(RejectionCode.MALFORMED,
                                                     f'malformed report: {err}'))]
    revision = session.planner.revision
    with guarded():
        applied = session.submit_all([(kind, data) for _, kind, data in readable])
        for (i, _, _), outcomes in zip(readable, applied):
            results[i] = outcomes
    answers = []
    for (kind, source, serialized), outcomes in zip(batch, results):
        outcomes = outcomes or [Outcome.rejected(
            kind, message_excerpt(serialized), None, Rejection(
                RejectionCode.INTERNAL_ERROR, 'internal error in the planner node; see its '
                'log'))]
        revision += sum(outcome.accepted for outcome in outcomes)
        answers.append((outcomes, source, revision))
    return answers


def quiet_publisher(node: Node, kind, topic: str, qos=LATCHED_QOS, **callbacks) -> Publisher:
    """A publisher of `node` without rclpy's default event handlers: two per publisher,
    each a waitable every executor cycle walks (a third of the node's wait set), for a
    warning the subscriber's side logs as well (incompatible QoS or type)."""
    return node.create_publisher(kind, private(topic), qos,
                                 event_callbacks=PublisherEventCallbacks(
                                     use_default_callbacks=False, **callbacks))


def state_publishers(pub: Callable[..., Publisher],
                     picture_matched: Callable[[object], None]) -> dict[str, Publisher]:
    """The publishers of the planner's state documents, by topic (`pub` makes a quiet
    publisher, latched unless told otherwise). The pictures are built only for a subscriber:
    their publishers say when one appears (`picture_matched`)."""
    return {FEASIBLE: pub(String, FEASIBLE),
            FEASIBLE_DELTA: pub(String, FEASIBLE_DELTA, DELTA_QOS),
            ASSIGNMENTS: pub(String, ASSIGNMENTS),
            GRAPH: pub(String, GRAPH),
            GRAPH_STATE: pub(String, GRAPH_STATE, matched=picture_matched),
            GRAPH_DOT: pub(String, GRAPH_DOT, matched=picture_matched)}


def worker_due_in(state: StateOutput) -> Optional[float]:
    """When the worker has state to publish: a picture owed that may have found a
    subscriber (now), or a held-back publication or plan summary (None: nothing)."""
    due = [0.0] if state.dot_wanted else state.due_in()
    return min(due) if due else None


def overloaded(kind: str, serialized: bytes, limit: int) -> Outcome:
    """The refusal of a report that found `limit` reports waiting."""
    return Outcome.rejected(kind, message_excerpt(serialized), None, Rejection(
        RejectionCode.OVERLOADED, f'refused: the planner is overloaded ({limit} reports '
        'waiting); nothing was applied, send it again later'))


def answer_channel(events: Publisher, stopping: Callable[[], bool], log) -> AnswerChannel:
    """The flow-controlled channel (answers.py) of the node's ~/events publisher."""
    return AnswerChannel(lambda data: events.publish(String(data=data)),
                         lambda seconds: events.wait_for_all_acked(Duration(seconds=seconds)),
                         ANSWER_WINDOW, ANSWER_PATIENCE, stopping, log.warning, log.info)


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

"""The harness of the ROS tests: a probe node, the core's parallel answer, an executor thread.

Imported by the tests of this folder after conftest.py has set up the ROS environment.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import sysconfig
import threading
import time
from typing import Callable, Iterator, Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, SetParameters
from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import Trigger

from andor_planner.client import PlannerClient, Report
from andor_planner.core.documents import (assignments_document, dumps, event_document,
                                          feasible_document, plan_document, scoped_name)
from andor_planner.core.session import Session
from andor_planner.ros.interface import (DEFAULT_PLANNER, DIAGNOSTICS, GET_PLAN, GRAPH_DOT,
                                         REPORT_TOPICS, RESET, UNDO)
from andor_planner.ros.planner_node import PlannerNode

#: Generous: discovery has been seen to take 2.5 s between processes on a loaded machine.
TIMEOUT = 20.0
PLANNER = DEFAULT_PLANNER
#: The topic each report kind is sent on (the `source` of its events).
SOURCE = {kind: topic for topic, kind in REPORT_TOPICS.items()}


def assert_code(event: dict, *codes: str) -> None:
    """The event carries one of `codes`."""
    assert event['code'] in codes, event


_domains = itertools.count()
_namespaces = itertools.count()
#: The folder holding the package under test (for PYTHONPATH of a child process).
SOURCE_PARENT = os.path.dirname(os.path.dirname(os.path.abspath(
    __import__('andor_planner').__file__)))


def unique_namespace(tag: str = 'test') -> str:
    """A namespace no other test (or test run) uses, for a node started in a subprocess."""
    return f'/{tag}{os.getpid()}_{next(_namespaces)}'


def entry_point(name: str) -> list[str]:
    """The console script a user runs, or the same main() through ``python -m``."""
    script = os.path.join(sysconfig.get_path('scripts'), name)
    if os.access(script, os.X_OK):
        return [script]
    return [sys.executable, '-m', f'andor_planner.ros.{name}']


def ros_environment(tmp_path, domain: int, run_source: bool = False) -> dict[str, str]:
    """The environment of a ROS subprocess: discovery on this machine only, its own domain,
    logs in tmp_path; with `run_source`, the code under test even where an older copy is
    installed."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=str(tmp_path / 'ros_log'))
    if run_source:
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [SOURCE_PARENT,
                                                          env.get('PYTHONPATH')]))
    return env


def subprocess_domain() -> int:
    """A ROS domain for one subprocess test, distinct from the in-process one."""
    return 101 + (os.getpid() + next(_domains)) % 100


def as_json(doc: dict) -> dict:
    """A document as a subscriber sees it (through the same JSON encoding)."""
    return json.loads(dumps(doc))


def wait_on(changed: threading.Condition, condition: Callable[[], bool], what: str,
            timeout: float, last: Callable[[], str]) -> None:
    """Wait until condition() holds, re-checked whenever `changed` is notified (and twice a
    second); else fail the test, saying what was awaited and last() (the state last seen)."""
    deadline = time.monotonic() + timeout
    with changed:
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}; '
                                     f'{last()}')
            changed.wait(min(remaining, 0.5))


class Probe(Node):
    """A client of the planner node for the tests: an `andor_planner.client.PlannerClient`
    on this node, whose documents and events it records (with a condition to wait on), and
    the planner's parameters, diagnostics and parameter events beside it."""

    def __init__(self, name: str, agents: tuple[str, ...] = ('robot', 'human'),
                 planner: str = PLANNER, **kwargs):
        super().__init__(name, **kwargs)
        self.planner = planner
        self.changed = threading.Condition()
        self.feasible: Optional[dict] = None
        self.feasible_count = 0
        self.assignments: Optional[dict] = None
        self.events: list[dict] = []
        self.next_action: dict[str, Optional[str]] = dict.fromkeys(agents)
        self.next_action_history: dict[str, list[str]] = {a: [] for a in agents}
        self.dot: Optional[str] = None
        self.diagnostics: Optional[DiagnosticArray] = None
        #: (parameter, value) of the planner's parameter changes, in order.
        self.parameter_changes: list[tuple[str, object]] = []
        self.client = PlannerClient(self, planner, agents=agents)
        self.client.on_feasible = self._on_feasible
        self.client.on_assignments = lambda doc: self._notify(
            lambda: setattr(self, 'assignments', doc))
        self.client.on_event = lambda event: self._notify(lambda: self.events.append(event))
        self.client.on_next_action = self._on_next
        self.client.follow(GRAPH_DOT, lambda text: self._notify(
            lambda: setattr(self, 'dot', text)), raw=True)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, lambda msg: self._notify(
            lambda: setattr(self, 'diagnostics', msg)), 10)
        self.create_subscription(ParameterEvent, '/parameter_events',
                                 self._on_parameter_event, 100)
        self.triggers = {name: self.client.service(name) for name in (GET_PLAN, UNDO, RESET)}
        self._set_parameters = self.create_client(SetParameters,
                                                  f'{planner}/set_parameters')
        self._get_parameters = self.create_client(GetParameters,
                                                  f'{planner}/get_parameters')

    @property
    def publishers_by_kind(self) -> dict:
        """The client's report publishers (for tests that publish raw serialized data)."""
        return self.client.publishers

    # recording -----------------------------------------------------------------------
    def _notify(self, change: Callable[[], None]) -> None:
        with self.changed:
            change()
            self.changed.notify_all()

    def _on_feasible(self, doc: dict) -> None:
        def change() -> None:
            self.feasible = doc
            self.feasible_count += 1
        self._notify(change)

    def _on_parameter_event(self, msg: ParameterEvent) -> None:
        if msg.node != self.planner:
            return
        changes = [(p.name, parameter_value_to_python(p.value))
                   for p in msg.changed_parameters]
        self._notify(lambda: self.parameter_changes.extend(changes))

    def wait_parameter(self, name: str, value, after: int = 0) -> None:
        """Wait until the planner announces (on /parameter_events) that `name` changed to
        `value`, in a change after the first `after` ones."""
        self.wait_for(lambda: (name, value) in self.parameter_changes[after:],
                      f'parameter {name} set to {value!r}')

    def _on_next(self, agent: str, action: str) -> None:
        def change() -> None:
            self.next_action[agent] = action
            self.next_action_history[agent].append(action)
        self._notify(change)

    def wait_for(self, condition: Callable[[], bool], what: str,
                 timeout: float = TIMEOUT) -> None:
        """Wait until condition() holds (checked on every message), else fail the test."""
        wait_on(self.changed, condition, what, timeout, lambda: f'last feasible: {self.feasible}')

    # talking to the planner ------------------------------------------------------------
    def wait_connected(self) -> None:
        """Wait until the planner hears our reports and answers our services."""
        self.wait_for(lambda: all(p.get_subscription_count() > 0
                                  for p in self.client.publishers.values())
                      and self.client.hears_events() and self.feasible is not None,
                      'the planner node')
        for client in (*self.triggers.values(), self._set_parameters):
            assert client.wait_for_service(timeout_sec=TIMEOUT), client.srv_name

    def send(self, kind: str, payload: str) -> None:
        """Publish a report's text, expecting no particular answer."""
        self.client.send(kind, payload)

    def send_and_wait_event(self, kind: str, payload: str) -> dict:
        """Send one report and return the planner's answer to it (the client matches it by
        topic and item: the node's own events, a graph switch or a failed journal, may come
        in between, and so may the answers to other clients' reports on the same topic)."""
        return answer_of(self.client.report(kind, payload), lambda: f'last feasible: '
                         f'{self.feasible}')

    def call(self, service: str) -> Trigger.Response:
        if service == GET_PLAN:
            # Read-only, so it may be asked again: a request sent the moment the service is
            # discovered can go unanswered, the planner's response writer not having matched
            # our reader yet (DDS discovery, outside the test's control).
            deadline = time.monotonic() + TIMEOUT
            while time.monotonic() < deadline:
                response = self.triggers[service].call(
                    Trigger.Request(), timeout_sec=min(5.0, deadline - time.monotonic()))
                if response is not None:
                    return response
            raise AssertionError(f'{service} did not answer within {TIMEOUT} s')
        response = self.triggers[service].call(Trigger.Request(), timeout_sec=TIMEOUT)
        assert response is not None, f'{service} did not answer'
        return response

    def set_planner_parameter(self, name: str, value) -> 'SetParameters.Response':
        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        response = self._set_parameters.call(request, timeout_sec=TIMEOUT)
        assert response is not None, 'set_parameters did not answer'
        return response.results[0]

    def planner_parameter(self, name: str):
        response = self._get_parameters.call(GetParameters.Request(names=[name]),
                                             timeout_sec=TIMEOUT)
        assert response is not None, 'get_parameters did not answer'
        return parameter_value_to_python(response.values[0])


def answer_of(report: Report, last: Callable[[], str], timeout: float = TIMEOUT) -> dict:
    """The planner's answer to `report` (another thread spins its client); else fail the
    test, saying what was awaited and last() (the state last seen)."""
    try:
        return report.future.result(timeout)
    except concurrent.futures.TimeoutError:
        report.future.cancel()
        raise AssertionError(f'timed out after {timeout} s waiting for the event for '
                             f'{report.text!r}; {last()}') from None


def answers_reach(client: PlannerClient, timeout: float = TIMEOUT) -> None:
    """Wait until the planner's answers reach `client`: a planner that has just appeared is
    matched on our side (our ~/events reader knows its writer) a moment before its writer
    knows our reader, and an answer sent in between is lost (~/events is volatile; resending
    unanswered reports needs the report ids of the exactly-once work). A report of a name
    no graph has changes nothing: its answer, once one comes, shows the way back is open.
    What is waited for is DDS discovery on the planner's side, outside the test's control."""
    deadline = time.monotonic() + timeout
    while True:
        probe = client.report('node', 'no_such_node_answers_path_probe')
        try:
            probe.future.result(min(2.0, max(0.1, deadline - time.monotonic())))
            return
        except concurrent.futures.TimeoutError:
            probe.future.cancel()
            if time.monotonic() >= deadline:
                raise AssertionError(f'no answer of {client.planner} reached us within '
                                     f'{timeout} s') from None


def diagnostic_values(probe: Probe) -> dict[str, str]:
    """The key/values of the last /diagnostics status the probe received."""
    return {kv.key: kv.value for kv in probe.diagnostics.status[0].values}


class ExpectedState:
    """The core's own answer, computed by a parallel Session fed the same reports."""

    def __init__(self, session: Session):
        self.session = session

    @property
    def planner(self):
        return self.session.planner

    def feasible(self) -> dict:
        return as_json(feasible_document(self.planner))

    def assignments(self) -> dict:
        return as_json(assignments_document(self.planner))

    def plan(self) -> dict:
        return as_json(plan_document(self.planner))

    def next_actions(self) -> dict[str, str]:
        return {agent: '' if arc is None else scoped_name(self.planner.arc_item(arc))
                for agent, arc in self.planner.assignments().items()}

    def event(self, outcome, source: str) -> dict:
        return as_json(event_document(outcome, self.planner.revision, source))


def assert_probe_matches(probe: Probe, expected: ExpectedState, what: str) -> None:
    """Wait until everything latched equals the core's answer, then check it field by
    field (a clear diff when it never does)."""
    want_feasible = expected.feasible()
    want_assignments = expected.assignments()
    want_next = expected.next_actions()
    try:
        probe.wait_for(lambda: probe.feasible == want_feasible
                       and probe.assignments == want_assignments
                       and all(probe.next_action.get(a) == v for a, v in want_next.items()),
                       what)
    except AssertionError:
        assert probe.feasible == want_feasible, what
        assert probe.assignments == want_assignments, what
        assert {a: probe.next_action.get(a) for a in want_next} == want_next, what
        raise


class Spinner:
    """One executor spinning the nodes of a test in a background thread."""

    def __init__(self, context: Context):
        self.executor = SingleThreadedExecutor(context=context)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.executor.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        return node

    def stop(self) -> None:
        """Stop spinning, and only then let the caller destroy the nodes: a node destroyed
        while the executor still walks its wait set can crash the process."""
        self._stop.set()
        # One spin_once is 50 ms plus a callback's time; a machine under heavy load may
        # take seconds, so wait long rather than go on beside a live executor.
        self._thread.join(timeout=120)
        if self._thread.is_alive():
            raise AssertionError('the test executor did not stop spinning within 120 s')
        self.executor.shutdown(timeout_sec=5)


_probe_names = itertools.count()


class PlannerUnderTest:
    """Starts planner nodes and probes in the shared context, and cleans them up."""

    def __init__(self, context: Context):
        self.context = context
        self.spinner = Spinner(context)
        self._nodes: list[Node] = []

    def planner(self, report_queue_limit: Optional[int] = None,
                graph_loader: Optional[Callable] = None, **parameters) -> PlannerNode:
        """A planner node with these ROS parameters (and, to test overload, a report queue
        shorter than the default; to hold a graph switch mid-load, a graph loader)."""
        options: dict = {} if report_queue_limit is None else {
            'report_queue_limit': report_queue_limit}
        if graph_loader is not None:
            options['graph_loader'] = graph_loader
        node = PlannerNode(context=self.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in parameters.items()], **options)
        self._nodes.append(self.spinner.add(node))
        return node

    def probe(self, agents: tuple[str, ...] = ('robot', 'human')) -> Probe:
        probe = Probe(f'probe_{next(_probe_names)}', agents, context=self.context)
        self._nodes.append(self.spinner.add(probe))
        probe.wait_connected()
        return probe

    def close(self) -> None:
        self.spinner.stop()
        for node in reversed(self._nodes):
            node.destroy_node()


#: Domains on which this test process SIGKILLed a ROS process (see `LocalhostRos.close`).
_killed_on: set[int] = set()
#: Contexts whose DDS participant is kept until the process ends (see `LocalhostRos.close`).
_kept: list[LocalhostRos] = []


def sigkill(process: subprocess.Popen, domain: int) -> None:
    """SIGKILL `process`'s group (it was started in a session of its own) and remember
    that a ROS process of `domain` died without cleaning up."""
    _killed_on.add(domain)
    os.killpg(process.pid, signal.SIGKILL)


def kept_participants() -> int:
    """How many DDS participants this process keeps until it ends (conftest.py then ends
    the process without deleting them)."""
    return len(_kept)


class LocalhostRos:
    """A context of the test's own on `domain` that discovers processes on this machine
    only, spun in the background; probes of processes are made in it.

    Its DDS participant is held by a node without endpoints, so that probes can come and
    go on one participant (a probe per life of a process that is killed and restarted).
    """

    def __init__(self, domain: int):
        self.domain = domain
        saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        # Read when the context and its participant (with its first node) are made;
        # conftest.py set OFF for the in-process tests.
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        try:
            rclpy.init(context=self.context, domain_id=domain)
            self._holder = Node('participant_holder', context=self.context,
                                enable_rosout=False, start_parameter_services=False)
        finally:
            if saved is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            else:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
        self.spinner = Spinner(self.context)
        self._nodes: list[Node] = []
        self._names = itertools.count()

    def probe(self, planner: str, connect: bool = True) -> Probe:
        """A probe of the planner called `planner`, spun here; with `connect`, returned
        once it has matched the planner's endpoints."""
        probe = self.add(Probe(f'localhost_probe_{next(self._names)}', planner=planner,
                               context=self.context))
        if connect:
            probe.wait_connected()
        return probe

    def add(self, node: Node) -> Node:
        """Spin another node of this context; it is destroyed on close."""
        self._nodes.append(self.spinner.add(node))
        return node

    def release(self, node: Node) -> None:
        """Destroy one node before the others (the probe of a process that is gone). The
        executor stops first and a new one spins the rest: a node is never destroyed
        beside a live executor."""
        self.spinner.stop()
        self._nodes.remove(node)
        node.destroy_node()
        self.spinner = Spinner(self.context)
        for rest in self._nodes:
            self.spinner.add(rest)

    def close(self) -> None:
        """Destroy the nodes; then the participant, unless a ROS process of this domain
        was SIGKILLed while this process ran.

        Fast DDS 2.14 (as Jazzy ships it) crashed this whole test process, now and then,
        when it deleted a participant after a peer on the machine had been SIGKILLed: the
        core dump has SIGSEGV in SharedMemChannelResource::release, locking the
        participant's own shared-memory port, under DomainParticipantFactory::
        delete_participant, from rmw_destroy_node of the context's last node. Destroying
        nodes alone leaves the transports alone, so such a participant is kept, idle,
        until the test process ends, and conftest.py then ends the process with os._exit
        so that no destructor deletes it either."""
        self.spinner.stop()
        for node in self._nodes:
            node.destroy_node()
        self._nodes.clear()
        if self.domain in _killed_on:
            _kept.append(self)
            return
        self._holder.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def localhost_ros(domain: int) -> Iterator[LocalhostRos]:
    """A `LocalhostRos` for the block, closed after it."""
    ros = LocalhostRos(domain)
    try:
        yield ros
    finally:
        ros.close()

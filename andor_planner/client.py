"""The one client of the planner node's interface: what executors, the dashboard, scripts,
the live `andor` verbs and the tests talk to a planner through (rclpy).

Two ways to use it (docs/client.md has the whole API and a complete executor):

* `PlannerClient(node, planner)`: endpoints on an rclpy node the caller spins. The latched
  documents (``~/feasible``, with ``~/feasible_delta`` applied on big graphs,
  ``~/assignments``, each agent's ``next_action``, ``~/graph``) and the events arrive in
  callbacks; `report()` returns a `Report` whose future gets the planner's answer to that
  report; `call()` returns a service future; `on_presence` says when the planner appeared,
  went away or was replaced by a new run.
* `BlockingClient(planner, timeout)`: a hidden node in a context of its own, for scripts and
  the command line; every call spins until it is answered, or raises `NoPlannerError` when
  the timeout passes.

Names and QoS profiles come from `andor_planner.ros.interface`, as the node's own do.
"""
from __future__ import annotations

from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
import enum
import json
import os
import threading
import time
from typing import Any, Callable, Optional

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import String
from std_srvs.srv import Trigger

from .core.feasible_delta import apply_delta
from .core.outcomes import excerpt
from .ros.interface import (ASSIGNMENTS, DEFAULT_PLANNER, DELTA_QOS, EVENTS, EVENTS_QOS,
                            FEASIBLE, FEASIBLE_DELTA, GRAPH, LATCHED_QOS, next_action_topic,
                            planner_topic, REPORT_QOS, REPORT_TOPICS)
from .ros.wire import EXCERPT_CHARACTERS

#: The report kinds (`Session.submit`'s) and the topic each goes on: the `source` of its
#: answer. Kinds: node, hyperarc, failed, availability.
KIND_TOPICS = {kind: topic for topic, kind in REPORT_TOPICS.items()}
#: How often the client looks whether the planner is there and sends what waited for it.
WATCH_PERIOD = 0.25
#: How long one spin of a `BlockingClient` may block, so deadlines are checked often.
_SPIN_SLICE = 0.1


class NoPlannerError(Exception):
    """No planner answered (or matched our endpoints) before the deadline."""


class PlannerNameError(ValueError):
    """The planner name given is not a valid ROS node name."""


class PlannerGone(Exception):
    """The planner went away, or was replaced by a new run, before it answered a report."""


class PlannerChange(str, enum.Enum):
    """What `on_presence` is told: the planner's topics got a publisher (appeared), lost
    it (gone), or got another one than before (replaced: a new run of the planner)."""

    APPEARED = 'appeared'
    GONE = 'gone'
    REPLACED = 'replaced'


def decode(data: str) -> Optional[dict]:
    """A JSON object from a String message; None for anything else (never raises: what
    arrives on a topic is not ours to trust)."""
    try:
        value = json.loads(data)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def split_action(scoped: str) -> tuple[str, str]:
    """A next action ``TableAssembly:h1:ConnectLegPlate:h2`` as (scope, arc name):
    (``TableAssembly:h1:ConnectLegPlate``, ``h2``), the two a report names."""
    scope, _, name = scoped.rpartition(':')
    return scope, name


_UNREADABLE = object()


def _payload_value(text: str) -> Any:
    """What the planner will read in a report's text: JSON, or a bare name."""
    stripped = text.strip()
    if not stripped or stripped[0] not in '[{"':
        return stripped or _UNREADABLE
    try:
        return json.loads(stripped)
    except ValueError:
        return _UNREADABLE


def _item_name(value: Any) -> Optional[str]:
    """The name an answer to one report item carries (an availability names its agent)."""
    if isinstance(value, str):
        return value
    if isinstance(value, dict):
        name = value.get('name', value.get('agent'))
        return name if isinstance(name, str) else None
    return None


@dataclass
class Report:
    """One report sent to the planner; `future` gets the planner's event answering it (or
    `PlannerGone`).

    Its answer is matched by topic and item: the event comes from the report's topic and
    names its item (and its graph and agent, where the report gave them), or names the
    start of its text (a message refused as a whole: overloaded, unreadable). `names` None:
    any answer from the topic (a payload the planner cannot read item by item). An id the
    planner echoes would be matched first in `answered_by`; nothing else has to change.
    """

    kind: str
    text: str
    names: Optional[frozenset[str]]
    graph: Optional[str] = None
    agent: Optional[str] = None
    future: Future = field(default_factory=Future, compare=False, repr=False)

    @property
    def topic(self) -> str:
        """The relative topic it goes on, which its answer names as `source`."""
        return KIND_TOPICS[self.kind]

    @property
    def excerpt(self) -> str:
        """How the planner names this report when it refuses the message as a whole."""
        return excerpt(self.text, EXCERPT_CHARACTERS)

    def answered_by(self, event: dict) -> bool:
        """Whether `event` is the planner's answer to this report."""
        if event.get('source') != self.topic:
            return False
        if self.names is None:
            return True
        name = event.get('name')
        if name == self.excerpt and not event.get('accepted'):
            return True
        if name not in self.names:
            return False
        return all(want is None or event.get(key) == want
                   for key, want in (('graph', self.graph), ('agent', self.agent)))


def make_report(kind: str, payload: Any) -> Report:
    """A `Report` of `kind` (node, hyperarc, failed, availability) carrying `payload`: a
    dict or list (sent as compact JSON) or the text to send as it is."""
    if kind not in KIND_TOPICS:
        raise ValueError(f'no report kind {kind!r}; one of {", ".join(KIND_TOPICS)}')
    if isinstance(payload, str):
        text, value = payload, _payload_value(payload)
    else:
        text, value = json.dumps(payload, separators=(',', ':')), payload
    if isinstance(value, list):
        names = [_item_name(item) for item in value]
        return Report(kind, text, None if None in names or not names else frozenset(names))
    name = _item_name(value)
    if name is None:
        return Report(kind, text, None)
    scope = value if isinstance(value, dict) else {}
    return Report(kind, text, frozenset({name}), _text(scope.get('graph')),
                  _text(scope.get('agent')))


def _text(value: Any) -> Optional[str]:
    return value if isinstance(value, str) else None


def _settle(future: Future, result: Any = None, error: Optional[BaseException] = None) -> None:
    """Give a future its outcome unless it has one (or whoever waited gave up)."""
    if future.done():
        return
    try:
        if error is None:
            future.set_result(result)
        else:
            future.set_exception(error)
    except InvalidStateError:   # cancelled meanwhile
        pass


class PlannerClient:
    """A client of the planner node `planner`, with its endpoints on `node` (the caller
    spins it; `report` and `call` may be called from any thread).

    Follows ``~/feasible`` and ``~/assignments`` (with `follow_state`; with `deltas`, it
    keeps ``~/feasible`` up to date from ``~/feasible_delta`` and reads the whole document
    only at the start and after a gap), ``<agent>/next_action`` of each of `agents`,
    ``~/graph`` (with `graph`) and ``~/events``. Publishes on the four report topics.

    Callbacks (attributes, may be set after construction; each runs in the spinning thread):
    ``on_feasible(doc)``, ``on_assignments(doc)``, ``on_state(feasible, assignments)`` (the
    two describe one revision), ``on_next_action(agent, action)`` (``''``: nothing to do),
    ``on_graph(doc)``, ``on_event(event)`` (every event, answers of other clients too),
    ``on_presence(PlannerChange)``.
    """

    def __init__(self, node: Node, planner: str = DEFAULT_PLANNER, *,
                 agents: tuple[str, ...] = (), follow_state: bool = True,
                 deltas: bool = False, graph: bool = False,
                 watch_period: float = WATCH_PERIOD):
        self.node = node
        self.planner = planner
        self.on_feasible: Optional[Callable[[dict], None]] = None
        self.on_assignments: Optional[Callable[[dict], None]] = None
        self.on_state: Optional[Callable[[dict, dict], None]] = None
        self.on_next_action: Optional[Callable[[str, str], None]] = None
        self.on_graph: Optional[Callable[[dict], None]] = None
        self.on_event: Optional[Callable[[dict], None]] = None
        self.on_presence: Optional[Callable[[PlannerChange], None]] = None
        #: The latest documents (None until the first arrives).
        self.feasible: Optional[dict] = None
        #: Source time stamp (s since the epoch) of the last whole ~/feasible received.
        self.feasible_stamp: Optional[float] = None
        self.assignments: Optional[dict] = None
        self.graph: Optional[dict] = None
        self.next_actions: dict[str, Optional[str]] = dict.fromkeys(agents)
        #: Whether the planner is there now (a publisher on its ~/feasible).
        self.present = False
        #: Distinct planner runs seen (a new publisher of ~/feasible is a new run).
        self.runs = 0
        self._writers: frozenset = frozenset()
        self._lock = threading.RLock()
        self._pending: list[Report] = []
        self._outbox: list[Report] = []
        self._services: dict[str, Any] = {}
        self._deltas = deltas
        self._feasible_sub = None
        self._events = node.create_subscription(String, self.topic(EVENTS), self._on_event,
                                                EVENTS_QOS)
        self.publishers = {kind: node.create_publisher(String, self.topic(topic), REPORT_QOS)
                           for kind, topic in KIND_TOPICS.items()}
        if follow_state or deltas:
            self._subscribe_feasible()
            self.follow(ASSIGNMENTS, self._on_assignments)
        if deltas:
            node.create_subscription(String, self.topic(FEASIBLE_DELTA), self._on_delta,
                                     DELTA_QOS)
        if graph:
            self.follow(GRAPH, self._on_graph)
        for agent in agents:
            self.follow(next_action_topic(agent),
                        lambda text, agent=agent: self._on_next_action(agent, text), raw=True)
        self._timer = node.create_timer(watch_period, self.watch)

    def topic(self, name: str) -> str:
        """The absolute name of one of the planner's topics or services."""
        return planner_topic(self.planner, name)

    def follow(self, topic: str, callback: Callable[[Any], None], raw: bool = False):
        """Follow another latched document of the planner: callback(doc) for each JSON
        object (with `raw`, callback(text) for each message). Returns the subscription."""
        def received(msg: String) -> None:
            value = msg.data if raw else decode(msg.data)
            if value is not None:
                callback(value)
        return self.node.create_subscription(String, self.topic(topic), received, LATCHED_QOS)

    # ------------------------------------------------------------------------------------
    # the latched documents
    def _subscribe_feasible(self) -> None:
        if self._feasible_sub is None:
            self._feasible_sub = self.node.create_subscription(
                String, self.topic(FEASIBLE), self._on_feasible_message, LATCHED_QOS)

    def _on_feasible_message(self, msg: String, info) -> None:
        doc = decode(msg.data)
        if doc is None:
            return
        self.feasible_stamp = info['source_timestamp'] / 1e9
        if self._deltas and self.feasible is None:
            # The deltas carry the rest; the node then serializes ~/feasible for nobody.
            self.node.destroy_subscription(self._feasible_sub)
            self._feasible_sub = None
        self._new_feasible(doc)

    def _on_delta(self, msg: String) -> None:
        delta = decode(msg.data)
        current = self.feasible
        if delta is None or (current is None and delta.get('base_revision') is not None):
            return
        base, revision = delta.get('base_revision'), (current or {}).get('revision', -1)
        if base is not None and base < revision:
            return                      # older than what we have
        try:
            doc = apply_delta(current or {}, delta)
        except (ValueError, KeyError, TypeError):
            self._subscribe_feasible()   # a gap: read the latched document again
            self.feasible = None
            return
        self._new_feasible(doc)

    def _new_feasible(self, doc: dict) -> None:
        self.feasible = doc
        if self.on_feasible is not None:
            self.on_feasible(doc)
        self._state_changed()

    def _on_assignments(self, doc: dict) -> None:
        self.assignments = doc
        if self.on_assignments is not None:
            self.on_assignments(doc)
        self._state_changed()

    def _state_changed(self) -> None:
        if self.on_state is not None and self.consistent():
            self.on_state(self.feasible, self.assignments)

    def consistent(self) -> bool:
        """Whether the latest ``~/feasible`` and ``~/assignments`` describe one state (the
        node publishes them one after the other)."""
        return (self.feasible is not None and self.assignments is not None
                and self.feasible.get('revision') == self.assignments.get('revision'))

    def _on_next_action(self, agent: str, action: str) -> None:
        self.next_actions[agent] = action
        if self.on_next_action is not None:
            self.on_next_action(agent, action)

    def _on_graph(self, doc: dict) -> None:
        self.graph = doc
        if self.on_graph is not None:
            self.on_graph(doc)

    # ------------------------------------------------------------------------------------
    # reports and their answers
    def report(self, kind: str, payload: Any) -> Report:
        """Send one report (`payload`: {"name", "graph"?, "agent"?, ...}, a list of such,
        or the text to send) of `kind`: node, hyperarc, failed or availability. Returns the
        `Report`; its future gets the planner's answer. Sent at once when the planner
        listens and we hear its events, else as soon as both have matched."""
        report = make_report(kind, payload)
        with self._lock:
            self._outbox.append(report)
        self._flush()
        return report

    def matched(self, kind: str) -> bool:
        """Whether a report of `kind` sent now reaches every subscriber the graph knows of
        (the planner among them) and its answer reaches us."""
        publisher = self.publishers[kind]
        readers = publisher.get_subscription_count()
        writers = self._events.get_publisher_count()
        return (readers > 0 and readers >= self.node.count_subscribers(publisher.topic_name)
                and writers > 0 and writers >= self.node.count_publishers(self._events.topic_name))

    def takes(self, kind: str) -> bool:
        """Whether the planner subscribes to reports of `kind` (failed: the failures issue)."""
        return self.node.count_subscribers(self.publishers[kind].topic_name) > 0

    def hears_events(self) -> bool:
        """Whether the planner's ~/events has matched us (answers can reach us)."""
        return self._events.get_publisher_count() > 0

    def send(self, kind: str, text: str) -> None:
        """Publish a report's text now and expect no answer (for tests of odd input)."""
        self.publishers[kind].publish(String(data=text))

    def pending(self) -> list[Report]:
        """Reports sent or waiting to be sent, not answered yet."""
        with self._lock:
            return [*self._outbox, *self._pending]

    def _flush(self) -> None:
        with self._lock:
            ready = [r for r in self._outbox if self.matched(r.kind)]
            for report in ready:
                self._outbox.remove(report)
                if report.future.done():      # given up on by its sender
                    continue
                self._pending.append(report)
                self.publishers[report.kind].publish(String(data=report.text))

    def _on_event(self, msg: String) -> None:
        event = decode(msg.data)
        if event is None:
            return
        with self._lock:
            self._pending = [r for r in self._pending if not r.future.done()]
            answered = next((r for r in self._pending if r.answered_by(event)), None)
            if answered is not None:
                self._pending.remove(answered)
        if answered is not None:
            _settle(answered.future, event)
        if self.on_event is not None:
            self.on_event(event)

    # ------------------------------------------------------------------------------------
    # services
    def service(self, name: str):
        """The rclpy client of one of the planner's ``std_srvs/Trigger`` services."""
        with self._lock:
            if name not in self._services:
                self._services[name] = self.node.create_client(Trigger, self.topic(name))
            return self._services[name]

    def call(self, name: str):
        """Call get_plan, undo or reset; returns the rclpy future of its response (its
        ``message`` holds the JSON answer)."""
        return self.service(name).call_async(Trigger.Request())

    # ------------------------------------------------------------------------------------
    # is the planner there?
    def watch(self) -> None:
        """Look whether the planner is there (or is a new run), and send what waited for it
        (the timer calls this; a caller may too)."""
        writers = frozenset(bytes(info.endpoint_gid) for info in
                            self.node.get_publishers_info_by_topic(self.topic(FEASIBLE)))
        was, known = self.present, self._writers
        change = None
        if writers and not was:
            # The same writer back (discovery lost it for a moment) is no new run.
            change = PlannerChange.APPEARED if self.runs == 0 or writers & known \
                else PlannerChange.REPLACED
        elif was and not writers:
            change = PlannerChange.GONE
        elif writers and not writers & known:
            change = PlannerChange.REPLACED
        if writers:
            # Kept while the planner is gone: a different one coming back is a new run.
            self._writers = writers
        self.present = bool(writers)
        if change is not None:
            self._planner_changed(change)
        if self._outbox:
            self._flush()

    def _planner_changed(self, change: PlannerChange) -> None:
        first = change is PlannerChange.APPEARED and self.runs == 0
        if first or change is PlannerChange.REPLACED:
            self.runs += 1
        if change is not PlannerChange.APPEARED:
            # Their answers will not come (the next issue's report ids make them resendable).
            with self._lock:
                lost, self._pending = self._pending, []
            what = 'went away' if change is PlannerChange.GONE else 'was replaced'
            for report in lost:
                _settle(report.future, error=PlannerGone(
                    f'{self.planner} {what} before it answered {report.text!r}'))
            if change is PlannerChange.REPLACED and self._deltas:
                self.feasible = None
                self._subscribe_feasible()
        if self.on_presence is not None:
            self.on_presence(change)

    def destroy(self) -> None:
        """Stop watching the planner (the endpoints go with the node, which is the caller's)."""
        self.node.destroy_timer(self._timer)


class BlockingClient:
    """A `PlannerClient` on a hidden node in a context of its own, for scripts and the
    command line: every call spins until it is answered or `timeout` seconds pass (then
    `NoPlannerError`). `client` is the `PlannerClient`, with its documents and callbacks.

    The environment decides the ROS domain; ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to
    LOCALHOST here, as in the run scripts, so nothing leaves the machine unless asked.
    """

    def __init__(self, planner: Optional[str] = None, timeout: float = 10.0, *,
                 agents: tuple[str, ...] = (), **options):
        self.planner = planner or DEFAULT_PLANNER
        if not self.planner.startswith('/'):
            self.planner = '/' + self.planner
        try:
            validate_full_topic_name(planner_topic(self.planner, FEASIBLE))
        except InvalidTopicNameException as err:
            raise PlannerNameError(f'{self.planner!r} is not a valid node name: {err}') \
                from None
        self.timeout = timeout
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self._context = Context()
        # No signal handlers: Ctrl-C stays an ordinary KeyboardInterrupt for the caller.
        rclpy.init(args=[], context=self._context,
                   signal_handler_options=SignalHandlerOptions.NO)
        # A hidden name (leading underscore): `ros2 node list` does not show the client.
        self.node = Node(f'_andor_client_{os.getpid()}', context=self._context,
                         start_parameter_services=False, enable_rosout=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.client = PlannerClient(self.node, self.planner, agents=tuple(agents), **options)

    def close(self) -> None:
        """Destroy the node and shut the client's context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)

    def __enter__(self) -> 'BlockingClient':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def spin_once(self, timeout: float = _SPIN_SLICE) -> None:
        """Handle what has arrived, waiting at most `timeout` seconds for something."""
        self._executor.spin_once(timeout_sec=timeout)

    def spin_until(self, condition: Callable[[], bool], timeout: Optional[float] = None) -> bool:
        """Spin until condition() holds (True) or `timeout` (default: the client's) passes
        (False)."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._executor.spin_once(timeout_sec=min(remaining, _SPIN_SLICE))
        return True

    def no_planner(self, what: str) -> NoPlannerError:
        """The error for a planner that did not answer, with what may help the user."""
        domain = os.environ.get('ROS_DOMAIN_ID', '0 (unset)')
        discovery = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        text = (f'no planner answered at {self.planner} within {self.timeout:g} s ({what}); '
                f'is planner_node running with ROS_DOMAIN_ID={domain} and '
                f'ROS_AUTOMATIC_DISCOVERY_RANGE={discovery}?')
        others = [p for p in self.planners_seen() if p != self.planner]
        if others:
            text += ' planner(s) seen: ' + ', '.join(others) + ' (pass --node NAME)'
        return NoPlannerError(text)

    def planners_seen(self) -> list[str]:
        """Names of the planner nodes visible now: whoever has both a ``feasible`` and an
        ``events`` topic under its name."""
        names = {name for name, _ in self.node.get_topic_names_and_types()}
        suffix = '/' + FEASIBLE
        return sorted(name[:-len(suffix)] for name in names if name.endswith(suffix)
                      and name[:-len(suffix)] + '/' + EVENTS in names)

    def state(self, revision: Optional[int] = None,
              timeout: Optional[float] = None) -> tuple[dict, Optional[dict]]:
        """The planner's latest ``~/feasible`` and ``~/assignments`` (the latter None only
        if it did not arrive in time); with `revision`, once they are of that revision or
        a later one (an answer's ``revision`` is that of the state it led to)."""
        client = self.client

        def arrived() -> bool:
            return client.feasible is not None and (
                revision is None or client.feasible.get('revision', -1) >= revision)
        if not self.spin_until(arrived, timeout):
            raise self.no_planner(f'nothing on {client.topic(FEASIBLE)}' if revision is None
                                  else f'no revision {revision} on {client.topic(FEASIBLE)}')
        # Both are latched and published together; give the second the same time.
        self.spin_until(client.consistent, timeout)
        return client.feasible, client.assignments

    def report(self, kind: str, payload: Any, timeout: Optional[float] = None) -> dict:
        """Send one report (see `PlannerClient.report`) and return the planner's answer."""
        client = self.client
        topic = client.topic(KIND_TOPICS[kind])
        if not self.spin_until(lambda: client.matched(kind), timeout):
            if client.hears_events():
                raise NoPlannerError(
                    f'the planner at {self.planner} does not listen on {topic} (nothing '
                    f'matched within {self.timeout:g} s); does this planner take such '
                    'reports?')
            raise self.no_planner(f'nothing matched {topic} and {client.topic(EVENTS)}')
        report = client.report(kind, payload)
        if not self.spin_until(report.future.done, timeout):
            report.future.cancel()
            raise NoPlannerError(f'the planner at {self.planner} took no notice of the '
                                 f'report within {self.timeout:g} s (no event for it on '
                                 f'{client.topic(EVENTS)})')
        try:
            return report.future.result()
        except PlannerGone as err:
            raise NoPlannerError(str(err)) from None

    def call(self, service: str, timeout: Optional[float] = None) -> Trigger.Response:
        """Call get_plan, undo or reset and return the response."""
        ros_client = self.client.service(service)
        if not self.spin_until(ros_client.service_is_ready, timeout):
            raise self.no_planner(f'no service {ros_client.srv_name}')
        future = ros_client.call_async(Trigger.Request())
        if not self.spin_until(future.done, timeout):
            raise NoPlannerError(f'{ros_client.srv_name} did not answer within '
                                 f'{self.timeout:g} s')
        return future.result()

    def next_action(self, agent: str, timeout: Optional[float] = None) -> Optional[str]:
        """The latest next action of `agent` (one of the client's `agents`; '' for none),
        waiting for the first; None if none came in time."""
        self.spin_until(lambda: self.client.next_actions.get(agent) is not None, timeout)
        return self.client.next_actions.get(agent)

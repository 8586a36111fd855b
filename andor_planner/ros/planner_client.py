"""A short-lived client of a running planner node: what the live `andor` verbs talk through.

One `PlannerClient` is one hidden rclpy node in a context of its own. It finds the planner
by its name (``--node``), reads its latched state, publishes reports and waits for the
planner's answer on ``~/events``, and calls its services. Every wait spins the client's own
single-threaded executor until a condition holds or the client's deadline passes, so a
command never hangs: when nothing answers in time it raises `NoPlannerError`.

Names and QoS profiles come from `andor_planner.ros.interface`, like the node's own.
"""
from __future__ import annotations

import json
import os
import time
from typing import Callable, Optional

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.outcomes import excerpt
from .interface import (ASSIGNMENTS, DEFAULT_PLANNER, EVENTS, EVENTS_QOS, FEASIBLE,
                        LATCHED_QOS, planner_topic, REPORT_QOS)

#: How long one spin of the executor may block, so deadlines are checked often enough.
_SPIN_SLICE = 0.1


class NoPlannerError(Exception):
    """No planner node answered (or matched our endpoints) before the deadline."""


class PlannerNameError(ValueError):
    """The planner name given is not a valid ROS node name."""


def _decode(data: str) -> Optional[dict]:
    """A JSON document from a String message; None for anything else (never raises: what
    arrives on a topic is not ours to trust)."""
    try:
        value = json.loads(data)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


class PlannerClient:
    """A client of the planner node named `planner`, giving up `timeout` seconds after it
    was created.

    Endpoints are created on first use only, so a command pays for what it needs:

    * `state()`: subscribes to ``~/feasible`` and ``~/assignments`` (latched) and returns
      the latest of both;
    * `report()`: subscribes to ``~/events`` first, then publishes one report once both
      ends have matched the planner, and returns the planner's event for it;
    * `call()`: calls one of the ``std_srvs/Trigger`` services;
    * `follow()`: hands every state and event to callbacks while the caller spins.

    The environment decides the ROS domain; ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to
    LOCALHOST here, as in the run scripts, so nothing leaves the machine unless asked.
    """

    def __init__(self, planner: Optional[str] = None, timeout: float = 10.0):
        self.planner = planner or DEFAULT_PLANNER
        if not self.planner.startswith('/'):
            self.planner = '/' + self.planner
        try:
            validate_full_topic_name(planner_topic(self.planner, FEASIBLE))
        except InvalidTopicNameException as err:
            raise PlannerNameError(f'{self.planner!r} is not a valid node name: {err}') \
                from None
        self.timeout = timeout
        self.deadline = time.monotonic() + timeout
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self._context = Context()
        # No signal handlers: Ctrl-C stays an ordinary KeyboardInterrupt for the command.
        rclpy.init(args=[], context=self._context,
                   signal_handler_options=SignalHandlerOptions.NO)
        # A hidden name (leading underscore): `ros2 node list` does not show the client.
        self.node = Node(f'_andor_cli_{os.getpid()}', context=self._context,
                         start_parameter_services=False, enable_rosout=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.feasible: Optional[dict] = None
        self.assignments: Optional[dict] = None
        self.events: list[dict] = []
        self._state_subscriptions: list = []
        self._events_subscription = None
        self._report_publishers: dict = {}
        self._on_state: Optional[Callable[[dict, dict], None]] = None
        self._on_event: Optional[Callable[[dict], None]] = None

    # ------------------------------------------------------------------------------------
    # life cycle
    def close(self) -> None:
        """Destroy the node and shut the client's context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)

    def __enter__(self) -> 'PlannerClient':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def topic(self, name: str) -> str:
        """The absolute name of one of the planner's topics or services."""
        return planner_topic(self.planner, name)

    def spin_until(self, condition: Callable[[], bool],
                   deadline: Optional[float] = None) -> bool:
        """Spin until condition() holds (True) or the deadline passes (False)."""
        deadline = self.deadline if deadline is None else deadline
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._executor.spin_once(timeout_sec=min(remaining, _SPIN_SLICE))
        return True

    def spin_once(self, timeout: float = _SPIN_SLICE) -> None:
        """Handle what has arrived, waiting at most `timeout` seconds for something."""
        self._executor.spin_once(timeout_sec=timeout)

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

    # ------------------------------------------------------------------------------------
    # latched state
    def _subscribe_state(self) -> None:
        if self._state_subscriptions:
            return
        self._state_subscriptions = [
            self.node.create_subscription(String, self.topic(FEASIBLE),
                                          lambda msg: self._on_document('feasible', msg),
                                          LATCHED_QOS),
            self.node.create_subscription(String, self.topic(ASSIGNMENTS),
                                          lambda msg: self._on_document('assignments', msg),
                                          LATCHED_QOS)]

    def _on_document(self, attribute: str, msg: String) -> None:
        doc = _decode(msg.data)
        if doc is None:
            return
        setattr(self, attribute, doc)
        if self._on_state is not None and self.consistent():
            self._on_state(self.feasible, self.assignments)

    def consistent(self) -> bool:
        """Whether the latest ``~/feasible`` and ``~/assignments`` describe one state (the
        node publishes them one after the other)."""
        return (self.feasible is not None and self.assignments is not None
                and self.feasible.get('revision') == self.assignments.get('revision'))

    def state(self) -> tuple[dict, Optional[dict]]:
        """The planner's latest ``~/feasible`` and ``~/assignments`` documents (the latter
        None only if it did not arrive in time)."""
        self._subscribe_state()
        if not self.spin_until(lambda: self.feasible is not None):
            raise self.no_planner(f'nothing on {self.topic(FEASIBLE)}')
        # Both are latched and published together; give the second the same deadline.
        self.spin_until(self.consistent)
        return self.feasible, self.assignments

    # ------------------------------------------------------------------------------------
    # reports and their answers
    def _subscribe_events(self):
        if self._events_subscription is None:
            self._events_subscription = self.node.create_subscription(
                String, self.topic(EVENTS), self._on_event_message, EVENTS_QOS)
        return self._events_subscription

    def _on_event_message(self, msg: String) -> None:
        event = _decode(msg.data)
        if event is None:
            return
        self.events.append(event)
        if self._on_event is not None:
            self._on_event(event)

    def report(self, topic: str, payload: dict) -> dict:
        """Publish one report (`payload`: {"name", "graph"?, "agent"?, ...}) on the
        planner's `topic` and return the planner's event for it.

        ``~/events`` is volatile: an answer given before our subscription matched the
        planner would be lost, and a report published before the planner's subscription
        matched ours would never arrive. So both ends are matched first."""
        events = self._subscribe_events()
        publisher = self._report_publishers.get(topic)
        if publisher is None:
            publisher = self.node.create_publisher(String, self.topic(topic), REPORT_QOS)
            self._report_publishers[topic] = publisher
        report_topic, events_topic = self.topic(topic), self.topic(EVENTS)

        def matched() -> bool:
            # Every subscriber the graph knows of, the planner among them, has matched.
            readers = publisher.get_subscription_count()
            writers = events.get_publisher_count()
            return (readers > 0 and readers >= self.node.count_subscribers(report_topic)
                    and writers > 0 and writers >= self.node.count_publishers(events_topic))

        if not self.spin_until(matched):
            if events.get_publisher_count() > 0:
                raise NoPlannerError(
                    f'the planner at {self.planner} does not listen on {report_topic} '
                    f'(nothing matched within {self.timeout:g} s); does this planner '
                    'take such reports?')
            raise self.no_planner(f'nothing matched {report_topic} and {events_topic}')
        seen = len(self.events)
        text = json.dumps(payload)
        publisher.publish(String(data=text))

        def answer() -> Optional[dict]:
            for event in self.events[seen:]:
                if _answers(event, topic, payload, text):
                    return event
            return None

        if not self.spin_until(lambda: answer() is not None):
            raise NoPlannerError(f'the planner at {self.planner} took no notice of the '
                                 f'report within {self.timeout:g} s (no event for it on '
                                 f'{events_topic})')
        return answer()

    # ------------------------------------------------------------------------------------
    # services
    def call(self, service: str) -> Trigger.Response:
        """Call one of the planner's ``std_srvs/Trigger`` services and return its
        response."""
        client = self.node.create_client(Trigger, self.topic(service))
        try:
            if not self.spin_until(client.service_is_ready):
                raise self.no_planner(f'no service {self.topic(service)}')
            future = client.call_async(Trigger.Request())
            if not self.spin_until(future.done):
                raise NoPlannerError(f'{self.topic(service)} did not answer within '
                                     f'{self.timeout:g} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    # ------------------------------------------------------------------------------------
    # following the planner
    def follow(self, on_state: Callable[[dict, dict], None],
               on_event: Callable[[dict], None]) -> None:
        """From now on, call on_state(feasible, assignments) for every consistent state and
        on_event(event) for every event, while the caller spins (`spin_once`)."""
        self._on_state, self._on_event = on_state, on_event
        self._subscribe_events()
        self._subscribe_state()


def _answers(event: dict, topic: str, payload: dict, text: str) -> bool:
    """Whether `event` is the planner's answer to our `payload` (sent as `text`) on `topic`:
    the same source topic and name, and the same graph and agent where the report gave them
    (an event names the scope the name resolved to, so a report without a graph matches any).
    A message refused as a whole (the planner overloaded, say) is named by the start of its
    text instead."""
    if event.get('source') != topic:
        return False
    if not event.get('accepted') and event.get('name') == excerpt(text):
        return True
    if event.get('name') != payload.get('name', payload.get('agent')):
        return False
    return all(payload.get(key) is None or event.get(key) == payload[key]
               for key in ('graph', 'agent'))

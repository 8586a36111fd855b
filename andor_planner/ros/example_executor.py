"""An example executor: how a robot (or a simulated human) talks to the planner node.

For each of its agents it follows ``<planner>/<agent>/next_action``, "executes" the hyper-arc
(waits ``--delay`` seconds on a timer, never blocking the executor) and reports it on
``<planner>/solved_hyperarcs`` as ``{"name", "graph", "agent"}``. With ``--confirm-states``
(the default) it also plays perception: every node ``<planner>/feasible`` offers is confirmed
on ``<planner>/solved_nodes``. It follows ``<planner>/events`` for the answers to its own
reports, matching them by their ``code``: a report the planner refused as ``overloaded`` is
sent again after a short while; other refusals are logged. With ``--fail-probability`` it
reports some actions as failed on ``<planner>/failed_hyperarcs`` instead, and tries one
again when the planner still wants it (its ``failures_to_block`` not reached yet). Beside
the planner on the shipped graph, ``--agent robot`` alone plays the table assembly to the
end; add ``--agent human`` to simulate the human too.

    example_executor --agent robot --agent human --delay 0.5 --exit-when-solved
"""
from __future__ import annotations

import argparse
import json
import random
import sys
from typing import Optional

import rclpy
import rclpy.logging
from rclpy.node import Node
from rclpy.timer import Timer
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String

from ..core.outcomes import excerpt, RejectionCode
from .interface import (DEFAULT_PLANNER, EVENTS, EVENTS_QOS, FEASIBLE, LATCHED_QOS,
                        next_action_topic, planner_topic, REPORT_QOS, REPORT_TOPICS)
from .process import EXIT_USAGE, init_ros, RosArgumentsError, spin_until_shutdown
from .wire import EXCERPT_CHARACTERS

#: Exit code with --exit-when-solved when the planner reached a dead end instead.
EXIT_DEAD_END = 1
#: Seconds before a report the planner refused as overloaded is sent again.
RESEND_DELAY = 0.5
#: Refusals that only mean someone else was quicker (the plan has moved on): not warnings.
_OVERTAKEN = frozenset({RejectionCode.ALREADY_SOLVED, RejectionCode.NOT_OFFERED,
                        RejectionCode.CONSUMED})


def split_scoped_name(scoped: str) -> tuple[str, str]:
    """``TableAssembly:h1:ConnectLegPlate:h2`` -> (``TableAssembly:h1:ConnectLegPlate``,
    ``h2``): the arc name is the last field, the scope all before it."""
    scope, _, name = scoped.rpartition(':')
    return scope, name


class ExampleExecutor(Node):
    """Executes the next actions the planner gives its agents, and confirms states.

    Subscriptions: ``<planner>/<agent>/next_action`` for each agent and, with confirm_states,
    ``<planner>/feasible`` (both latched); ``<planner>/events``. Publishers:
    ``<planner>/solved_hyperarcs`` and ``<planner>/solved_nodes`` (the planner node's report
    QoS).
    """

    def __init__(self, agents: list[str], delay: float, planner: str = DEFAULT_PLANNER,
                 confirm_states: bool = True, exit_when_solved: bool = False,
                 fail_probability: float = 0.0, seed: Optional[int] = None, **kwargs):
        super().__init__('example_executor', **kwargs)
        self.delay = delay
        self.exit_when_solved = exit_when_solved
        #: Each action fails with this probability (reported on failed_hyperarcs), so a
        #: cell can be shown routing around failures end to end.
        self.fail_probability = fail_probability
        self._rng = random.Random(seed)
        self.failed = 0
        #: Failed actions tried again because the planner still wanted them (a count).
        self.retried = 0
        self.done = False
        #: Why the planner is at a dead end, while it is (None: it is not).
        self.dead_end: Optional[str] = None
        #: Reports refused as overloaded and sent again (a count, for the log and tests).
        self.resent = 0
        self._report_pubs = {kind: self.create_publisher(String, planner_topic(planner, topic),
                                                         REPORT_QOS)
                             for topic, kind in REPORT_TOPICS.items()}
        # Per agent: the action the planner wants now, and the one being executed.
        self._wanted: dict[str, str] = {}
        self._running: dict[str, tuple[str, Timer]] = {}
        for agent in agents:
            self.create_subscription(
                String, planner_topic(planner, next_action_topic(agent)),
                lambda msg, agent=agent: self._on_next_action(agent, msg.data), LATCHED_QOS)
        # Nodes already confirmed and still offered: not confirmed twice while the planner
        # works through the report.
        self._confirmed: set[tuple[str, str]] = set()
        self._confirm_states = confirm_states
        if confirm_states or exit_when_solved:
            self.create_subscription(String, planner_topic(planner, FEASIBLE),
                                     self._on_feasible, LATCHED_QOS)
        # Reports sent and not answered yet (payload -> kind), and those to send again.
        self._unanswered: dict[str, str] = {}
        self._to_resend: set[str] = set()
        self._resend_timer: Optional[Timer] = None
        self.create_subscription(String, planner_topic(planner, EVENTS), self._on_event,
                                 EVENTS_QOS)
        self.get_logger().info(f'executing for {", ".join(agents)} (delay {delay} s), '
                               f'planner {planner}; confirming states: {confirm_states}')

    def _on_next_action(self, agent: str, action: str) -> None:
        self._wanted[agent] = action
        if action and agent not in self._running:
            self._start(agent, action)

    def _start(self, agent: str, action: str) -> None:
        self.get_logger().info(f'{agent}: executing {action}')
        timer = self.create_timer(self.delay, lambda: self._finish(agent))
        self._running[agent] = (action, timer)

    def _finish(self, agent: str) -> None:
        action, timer = self._running.pop(agent)
        self.destroy_timer(timer)
        if self._wanted.get(agent) == action:
            scope, name = split_scoped_name(action)
            if self.fail_probability and self._rng.random() < self.fail_probability:
                self.failed += 1
                self._send('failed', failure_payload(name, scope, agent))
                self.get_logger().warning(f'{agent}: FAILED {action}')
                return
            self._send('hyperarc', report_payload(name, scope, agent))
            self.get_logger().info(f'{agent}: done {action}')
        else:
            # The plan moved on while we worked (someone else acted): drop it, as a real
            # executor would abort, and take up what is wanted now.
            self.get_logger().info(f'{agent}: {action} is no longer wanted; dropped')
            wanted = self._wanted.get(agent)
            if wanted:
                self._start(agent, wanted)

    def _on_feasible(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            self.get_logger().error('feasible: not JSON; is this the planner?')
            return
        if doc.get('solved'):
            self.get_logger().info('the graph is solved')
            if self.exit_when_solved:
                self.done = True
        elif doc.get('dead_end') and self.dead_end is None:
            # Nothing an executor does gets the task done any more: say so once, and with
            # --exit-when-solved end (exit code 1) instead of waiting for ever.
            self.dead_end = str(doc.get('dead_end_reason') or 'no reason given')
            self.get_logger().error(f'the planner is at a dead end: {self.dead_end}')
            if self.exit_when_solved:
                self.done = True
        elif not doc.get('dead_end'):
            self.dead_end = None             # undone or reset: work again
        if not self._confirm_states:
            return
        offered = {(item['graph'], item['name']) for item in doc.get('feasible', [])
                   if item.get('kind') == 'node'}
        self._confirmed &= offered
        for graph, name in sorted(offered - self._confirmed):
            self._confirmed.add((graph, name))
            self._send('node', report_payload(name, graph))
            self.get_logger().info(f'perception: {graph}:{name} confirmed')

    # ------------------------------------------------------------------------------------
    # reports out, answers in
    def _send(self, kind: str, payload: str) -> None:
        self._unanswered[payload] = kind
        self._report_pubs[kind].publish(String(data=payload))

    def _on_event(self, msg: String) -> None:
        """Match the planner's answer to one of our reports by its code."""
        try:
            event = json.loads(msg.data)
        except ValueError:
            return
        if not isinstance(event, dict) or event.get('action') not in self._report_pubs:
            return
        if event.get('code') == RejectionCode.OVERLOADED:
            self._resend_later(event.get('name'))
            return
        action = event['action']
        agent = event.get('agent') if action in ('hyperarc', 'failed') else None
        if action == 'failed':
            payload = failure_payload(event.get('name'), event.get('graph'), agent)
        else:
            payload = report_payload(event.get('name'), event.get('graph'), agent)
        if self._unanswered.pop(payload, None) is None:
            return
        if event.get('accepted'):
            if action == 'failed':
                self._try_again(agent, f'{event.get("graph")}:{event.get("name")}')
            return
        code = event.get('code')
        log = self.get_logger().info if code in _OVERTAKEN else self.get_logger().warning
        log(f'{event["action"]} {event.get("graph")}:{event.get("name")} refused '
            f'[{code}]: {event.get("reason")}')

    def _try_again(self, agent: str, action: str) -> None:
        """The planner took our failure of `action`. If it still wants it of us (its
        failures_to_block was not reached, and nothing better came up), try it again, as a
        real executor would retry a failed grasp; if it wants something else, the new
        next_action has started that already."""
        if agent in self._running or self._wanted.get(agent) != action:
            return
        self.retried += 1
        self.get_logger().info(f'{agent}: the planner still wants {action}; trying again')
        self._start(agent, action)

    def _resend_later(self, named: object) -> None:
        """The planner read nothing of a report it refused as overloaded; the event names it
        by the start of its text: send every unanswered report of ours so named again."""
        refused = [p for p in self._unanswered if excerpt(p, EXCERPT_CHARACTERS) == named]
        self._to_resend.update(refused)
        if refused and self._resend_timer is None:
            self._resend_timer = self.create_timer(RESEND_DELAY, self._resend)

    def _resend(self) -> None:
        self.destroy_timer(self._resend_timer)
        self._resend_timer = None
        for payload in sorted(self._to_resend):
            kind = self._unanswered.get(payload)
            if kind is not None:
                self.resent += 1
                self.get_logger().info(f'the planner was overloaded; sending again: {payload}')
                self._send(kind, payload)
        self._to_resend.clear()


def report_payload(name: str, scope: str, agent: Optional[str] = None) -> str:
    """A report as the executor sends it: one JSON object naming the item's scope (and who
    did it), compact, so that its start names it in the planner's overload refusal."""
    report = {'name': name, 'graph': scope}
    if agent is not None:
        report['agent'] = agent
    return json.dumps(report, separators=(',', ':'))


def failure_payload(name: str, scope: str, agent: str) -> str:
    """A simulated failure as the executor reports it on failed_hyperarcs."""
    return json.dumps({'name': name, 'graph': scope, 'agent': agent,
                       'reason': 'simulated failure (--fail-probability)'},
                      separators=(',', ':'))


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """The executor's command line (ROS arguments already removed)."""
    parser = argparse.ArgumentParser(prog='example_executor', description=__doc__.split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--agent', action='append', metavar='NAME',
                        help='agent to execute for (repeat for several); default: robot')
    parser.add_argument('--delay', type=float, default=0.5, metavar='SECONDS',
                        help='how long executing one hyper-arc takes (default 0.5)')
    parser.add_argument('--planner', default=DEFAULT_PLANNER, metavar='NAMESPACE',
                        help=f'the planner node\'s name (default {DEFAULT_PLANNER})')
    parser.add_argument('--confirm-states', action=argparse.BooleanOptionalAction,
                        default=True, help='also confirm every offered node, like a '
                        'perception node (default on)')
    parser.add_argument('--exit-when-solved', action='store_true',
                        help='exit once the planner says the graph is solved (exit code '
                        '0), or that it is at a dead end (exit code 1)')
    parser.add_argument('--fail-probability', type=float, default=0.0, metavar='P',
                        help='report each action as failed with probability P instead of '
                        'done (on failed_hyperarcs), to show the planner routing around '
                        'failures (default 0)')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of --fail-probability (default: a different run each time)')
    args = parser.parse_args(argv)
    if args.delay < 0:
        parser.error('--delay must be >= 0')
    if not 0.0 <= args.fail_probability <= 1.0:
        parser.error('--fail-probability must be between 0 and 1')
    args.agent = args.agent or ['robot']
    return args


def main(argv: Optional[list[str]] = None) -> int:
    """Run the example executor until the graph is solved (with --exit-when-solved) or
    SIGINT/SIGTERM."""
    argv = sys.argv if argv is None else argv
    args = parse_arguments(remove_ros_args(argv)[1:])
    try:
        init_ros(argv)
    except RosArgumentsError as err:
        rclpy.logging.get_logger('example_executor').fatal(f'not started: {err}')
        return EXIT_USAGE
    node = ExampleExecutor(args.agent, args.delay, args.planner, args.confirm_states,
                           args.exit_when_solved, args.fail_probability, args.seed)

    def spin() -> None:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.5)

    spin_until_shutdown(node, spin)
    return EXIT_DEAD_END if node.done and node.dead_end is not None else 0


if __name__ == '__main__':
    sys.exit(main())

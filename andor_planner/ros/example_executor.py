"""An example executor: how a robot (or a simulated human) talks to the planner node.

For each of its agents it follows ``<planner>/<agent>/next_action``, "executes" the hyper-arc
(waits ``--delay`` seconds on a timer, never blocking the executor) and reports it on
``<planner>/solved_hyperarcs`` as ``{"name", "graph", "agent"}``. With ``--confirm-states``
(the default) it also plays perception: every node ``<planner>/feasible`` offers is confirmed
on ``<planner>/solved_nodes``. It talks through `andor_planner.client`, which gives back the
planner's answer to each of its reports; it acts on their ``code``: a report the planner
refused as ``overloaded`` is sent again after a short while; other refusals are logged.
With ``--fail-probability`` it reports some actions as failed on
``<planner>/failed_hyperarcs`` instead, and tries one again when the planner still wants
it (its ``failures_to_block`` not reached yet). Beside the planner on the shipped graph,
``--agent robot`` alone plays the table assembly to the end; add ``--agent human`` to
simulate the human too.

    example_executor --agent robot --agent human --delay 0.5 --exit-when-solved
"""
from __future__ import annotations

import argparse
import json
import random
import sys
from concurrent.futures import Future
from typing import Optional

import rclpy
import rclpy.logging
from rclpy.node import Node
from rclpy.timer import Timer
from rclpy.utilities import remove_ros_args

from ..client import PlannerClient, Report, split_action
from ..core.outcomes import RejectionCode
from .interface import DEFAULT_PLANNER
from .process import EXIT_USAGE, init_ros, RosArgumentsError, spin_until_shutdown

#: Exit code with --exit-when-solved when the planner reached a dead end instead.
EXIT_DEAD_END = 1
#: Seconds before a report the planner refused as overloaded is sent again.
RESEND_DELAY = 0.5
#: Refusals that only mean someone else was quicker (the plan has moved on): not warnings.
_OVERTAKEN = frozenset({RejectionCode.ALREADY_SOLVED, RejectionCode.NOT_OFFERED,
                        RejectionCode.CONSUMED})
#: The old name of `andor_planner.client.split_action`.
split_scoped_name = split_action


class ExampleExecutor(Node):
    """Executes the next actions the planner gives its agents, and confirms states.

    Talks to the planner through one `andor_planner.client.PlannerClient`: it follows
    ``<planner>/<agent>/next_action`` for each agent and, with confirm_states or
    exit_when_solved, ``<planner>/feasible``; each report's answer comes back to it.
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
        # Per agent: the action the planner wants now, and the one being executed.
        self._wanted: dict[str, str] = {}
        self._running: dict[str, tuple[str, Timer]] = {}
        # Nodes already confirmed and still offered: not confirmed twice while the planner
        # works through the report.
        self._confirmed: set[tuple[str, str]] = set()
        self._confirm_states = confirm_states
        # Reports the planner refused as overloaded, to send again: (kind, payload).
        self._to_resend: list[tuple[str, str]] = []
        self._resend_timer: Optional[Timer] = None
        self.planner = PlannerClient(self, planner, agents=tuple(agents),
                                     follow_state=confirm_states or exit_when_solved)
        self.planner.on_next_action = self._on_next_action
        self.planner.on_feasible = self._on_feasible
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
            scope, name = split_action(action)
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

    def _on_feasible(self, doc: dict) -> None:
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
        report = self.planner.report(kind, payload)
        report.future.add_done_callback(lambda future: self._answered(report, future))

    def _answered(self, report: Report, future: Future) -> None:
        """The planner's answer to one of our reports (matched to it by the client)."""
        if future.cancelled():
            return
        error = future.exception()
        if error is not None:
            self.get_logger().warning(f'no answer to {report.text}: {error}')
            return
        event = future.result()
        code = event.get('code')
        if code == RejectionCode.OVERLOADED:
            self._resend_later(report)
        elif event.get('accepted'):
            if report.kind == 'failed':
                self._try_again(event.get('agent'), f'{event.get("graph")}:{event.get("name")}')
        else:
            log = self.get_logger().info if code in _OVERTAKEN else self.get_logger().warning
            log(f'{event.get("action")} {event.get("graph")}:{event.get("name")} refused '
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

    def _resend_later(self, report: Report) -> None:
        """The planner read nothing of a report it refused as overloaded: send it again
        after a short while."""
        self._to_resend.append((report.kind, report.text))
        if self._resend_timer is None:
            self._resend_timer = self.create_timer(RESEND_DELAY, self._resend)

    def _resend(self) -> None:
        self.destroy_timer(self._resend_timer)
        self._resend_timer = None
        resend, self._to_resend = self._to_resend, []
        for kind, payload in resend:
            self.resent += 1
            self.get_logger().info(f'the planner was overloaded; sending again: {payload}')
            self._send(kind, payload)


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

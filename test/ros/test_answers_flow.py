"""The answers' flow control (answers.py) through the node's process: a subscriber of
~/events that stops taking answers holds the node back only for a while, a live subscriber
loses nothing meanwhile, and the node stops at once on SIGTERM while it waits.

The stuck subscriber is a process of its own (stuck_client.py) that never spins. Every
party is in a process apart from the node: Fast DDS delivers between the nodes of one
process without its reliable resend, and a keep-all reader there that fills was seen to
miss answers for good (see docs/reliability.md).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from andor_planner.core.generate import write_table
from andor_planner.ros.interface import (ANSWER_PATIENCE, ANSWER_WINDOW, EVENTS,
                                         planner_topic, SOLVED_NODES)

from reliability_harness import (EventLog, localhost_ros, PlannerProcess, ros_environment,
                                 unique_namespace)
from ros_harness import sigkill, subprocess_domain, TIMEOUT

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: More answers than the window (and so than a stuck reader holds).
REPORTS = ANSWER_WINDOW + 1000
STUCK_CLIENT = os.path.join(os.path.dirname(__file__), 'stuck_client.py')


class Cell:
    """The node, a stuck client, and in this process a reporter and a live subscriber."""

    def __init__(self, tmp_path, ros, domain: int):
        self.domain = domain
        top = write_table(str(tmp_path / 'graph'), 2, hierarchical=True)
        env = ros_environment(tmp_path, domain)
        self.node = PlannerProcess(tmp_path, env, unique_namespace('flow'),
                                   {'graph_file': top})
        events = planner_topic(self.node.planner, EVENTS)
        self.stuck = subprocess.Popen([sys.executable, STUCK_CLIENT, events], env=env,
                                      stdout=subprocess.PIPE, text=True,
                                      start_new_session=True)
        self.probe = ros.probe(self.node.planner)
        self.live = ros.add(EventLog(planner=self.node.planner, qos=KEEP_ALL,
                                     context=ros.context))
        reporter = ros.add(Node('flow_reporter', context=ros.context))
        self.writer = reporter.create_publisher(
            String, planner_topic(self.node.planner, SOLVED_NODES),
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPORTS,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE))
        assert self.stuck.stdout.readline().strip() == 'matched'
        self.probe.wait_for(lambda: self.writer.get_subscription_count() > 0
                            and self.live.count_publishers(events) > 0, 'matched')

    def send_burst(self) -> None:
        for i in range(REPORTS):
            self.writer.publish(String(data=f'nothing_{i}'))

    def wait_for_log(self, text: str, timeout: float) -> None:
        """Wait until the node's log holds `text` (a file: nothing to wait on but its
        contents, so it is looked at again every 50 ms until the limit)."""
        deadline = time.monotonic() + timeout
        while text not in self.node.log():
            assert time.monotonic() < deadline, f'no {text!r} in:\n{self.node.log()}'
            time.sleep(0.05)

    def close(self) -> None:
        sigkill(self.stuck, self.domain)
        self.stuck.wait(timeout=TIMEOUT)
        self.node.close()


def test_a_stuck_subscriber_holds_the_node_back_only_for_a_while(tmp_path):
    domain = subprocess_domain()
    with localhost_ros(domain) as ros:
        cell = Cell(tmp_path, ros, domain)
        try:
            cell.send_burst()
            live = cell.live
            with live.changed:
                assert live.changed.wait_for(lambda: len(live.events) >= REPORTS,
                                             TIMEOUT + 4 * ANSWER_PATIENCE), len(live.events)
            assert [e['name'] for e in live.events] == [f'nothing_{i}'
                                                        for i in range(REPORTS)]
            log = cell.node.log()
            assert log.count('has not acknowledged the answers for '
                             f'{ANSWER_PATIENCE:.0f} s') == 1, log
            assert cell.node.stop() == 0
        finally:
            cell.close()


def test_sigterm_ends_a_node_that_waits_for_a_stuck_subscriber(tmp_path):
    domain = subprocess_domain()
    with localhost_ros(domain) as ros:
        cell = Cell(tmp_path, ros, domain)
        try:
            cell.send_burst()
            cell.wait_for_log('waiting for the subscribers before sending more', TIMEOUT)
            assert cell.node.stop(signal.SIGTERM) == 0
            log = cell.node.log()
            # It stopped because it was told to, not because its patience ran out.
            assert 'has not acknowledged the answers' not in log, log
            assert 'Traceback' not in log, log
        finally:
            cell.close()

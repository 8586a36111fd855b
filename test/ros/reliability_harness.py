"""Helpers of the reliability tests: recorders of events and log lines, and the node as a
separate process, started, killed and restarted.

Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS domain of the test's own
(`ros_harness.subprocess_domain`), ROS_LOG_DIR in the test's tmp folder and a session of its
own (so a SIGKILL of its group reaches nothing else). Each start may get a namespace of its
own: a probe made for that namespace then hears that process only, never a killed one whose
last messages are still on their way.
"""
from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import threading
import time
from typing import Optional

from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from andor_planner.ros.interface import REPORT_QOS

from ros_harness import entry_point, PLANNER, sigkill, TIMEOUT
# Re-exported: the reliability tests take all their subprocess helpers from here.
from ros_harness import (localhost_ros, LocalhostRos, ros_environment,  # noqa: F401
                         unique_namespace)

STOP_TIMEOUT = 20.0
#: How long a node's process may take to start (Python, rclpy, the graph, the first
#: publication): about a second here, many on a machine loaded with other test runs.
#: Discovery is waited for after it, with the harness's TIMEOUT.
START_TIMEOUT = 120.0
#: The line planner_node logs once its first state is published.
READY = 'ready: first state published'


class EventLog(Node):
    """Every event the planner sends, with a queue as deep as the planner's (a list of a
    thousand items is a thousand events at once; the probe's queue holds 100), or the
    `qos` given (a keep-all one, say)."""

    def __init__(self, planner: str = PLANNER, qos: QoSProfile = REPORT_QOS, **kwargs):
        super().__init__('event_log', **kwargs)
        self.events: list[dict] = []
        self.changed = threading.Condition()
        self.create_subscription(String, f'{planner}/events', self._on_event, qos)

    def _on_event(self, msg: String) -> None:
        with self.changed:
            self.events.append(json.loads(msg.data))
            self.changed.notify_all()

    def wait_count(self, count: int, what: str) -> list[dict]:
        """Wait until `count` events have come; return all of them."""
        with self.changed:
            if not self.changed.wait_for(lambda: len(self.events) >= count, TIMEOUT):
                raise AssertionError(f'{what}: {len(self.events)} events, waited for {count}')
            return list(self.events)


class LogRecorder(Node):
    """Records what the nodes of this process log (on /rosout)."""

    def __init__(self, **kwargs):
        super().__init__('log_recorder', **kwargs)
        self.records: list[Log] = []
        self.changed = threading.Condition()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(Log, '/rosout', self._on_log, qos)

    def _on_log(self, msg: Log) -> None:
        with self.changed:
            self.records.append(msg)
            self.changed.notify_all()

    def wait_for(self, text: str, level: int) -> Log:
        """The first line at `level` that contains `text` (waits for it)."""
        def found() -> Optional[Log]:
            return next((r for r in self.records if text in r.msg and r.level == level), None)
        with self.changed:
            if not self.changed.wait_for(found, TIMEOUT):
                raise AssertionError(f'no log line at level {level} with {text!r}: '
                                     + '\n'.join(r.msg for r in self.records))
            return found()


def add_to(ros, node: Node) -> Node:
    """Spin `node` with the in-process test's nodes; it is destroyed with them."""
    ros.spinner.add(node)
    ros._nodes.append(node)
    return node


class PlannerProcess:
    """One run of planner_node; its stderr goes to a file the test can read."""

    def __init__(self, tmp_path, env: dict[str, str], namespace: str,
                 parameters: dict[str, object], prefix: Optional[list[str]] = None,
                 name: str = 'planner_node'):
        self.namespace = namespace
        self.planner = f'{namespace}/andor_planner'
        self.domain = int(env['ROS_DOMAIN_ID'])
        command = list(prefix or []) + entry_point('planner_node') + [
            '--ros-args', '-r', f'__ns:={namespace}']
        for key, value in parameters.items():
            command += ['-p', f'{key}:={_ros_value(value)}']
        # Append mode: the child's writes go to the end of the file whatever is read of it
        # meanwhile (a file object shared with the child shares its offset, so reading it
        # from the start while the child wrote made the child overwrite its own first lines).
        self._log_path = tmp_path / f'{name}{namespace.replace("/", "_")}.stderr'
        self._stderr = open(self._log_path, 'a', encoding='utf-8')
        self.process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                        stderr=self._stderr, start_new_session=True)

    def wait_ready(self, timeout: float = START_TIMEOUT) -> None:
        """Wait until the process says it is up (its log is a file: nothing to wait on
        but its contents, so it is looked at again every 50 ms); fail at once if it
        ended."""
        deadline = time.monotonic() + timeout
        while READY not in self.log():
            code = self.process.poll()
            assert code is None, f'{self.planner} ended with {code} before it was ready:\n' \
                f'{self.log()}'
            assert time.monotonic() < deadline, \
                f'{self.planner} not ready within {timeout} s:\n{self.log()}'
            time.sleep(0.05)

    def log(self) -> str:
        with open(self._log_path, encoding='utf-8', errors='replace') as stream:
            return stream.read()

    def kill(self) -> None:
        """SIGKILL: no clean-up, no last words."""
        with contextlib.suppress(ProcessLookupError):
            sigkill(self.process, self.domain)
        self.process.wait(timeout=STOP_TIMEOUT)

    def stop(self, signum: int = signal.SIGTERM) -> int:
        self.process.send_signal(signum)
        return self.process.wait(timeout=STOP_TIMEOUT)

    def close(self) -> None:
        if self.process.poll() is None:
            self.kill()
        self._stderr.close()


def _ros_value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)

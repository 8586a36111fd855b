#!/usr/bin/env python3
"""Benchmark of the planner node at its edges: a run-time switch to a large graph, bursts.

Usage (from the checkout, with the project's venv, after scripts/setup_venv.sh):

    .venv/bin/python benchmarks/bench_node_edges.py                 # both parts
    .venv/bin/python benchmarks/bench_node_edges.py --switch-legs 3000 30000 --bursts

Every process is on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS domain of
the benchmark's own, logs in a temporary folder); the node is the venv's ``planner_node``
with a journal.

* switch: the node runs on a 2-leg table; this process sets ``graph_file`` to a generated
  hierarchical table of ``--switch-legs`` legs and measures the set-parameters reply, the
  time until ``graph_switched`` on ~/events, and meanwhile (every 20 ms) the round trip of
  ``~/get_plan`` and of a report (sent, answered on ~/events) on the old graph. The node's
  resident memory (VmRSS, VmHWM from /proc) before and after.
* bursts: a sender process (this script with ``--sender``) publishes N reports of names
  the graph does not have as fast as it can, from a writer N deep; this process counts
  the answers with a reliable keep-all subscriber. Printed: the sending time, the time
  until the last answer, answers per second, lost (sent, never answered), refused as
  overloaded, and how often and how long the node's answers waited for subscribers (from
  /diagnostics).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from typing import Optional

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,  # noqa: E402
                       ReliabilityPolicy)
from rcl_interfaces.srv import SetParameters  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from andor_planner.core.generate import write_table  # noqa: E402
from andor_planner.ros.interface import (DEFAULT_PLANNER, DIAGNOSTICS, EVENTS,  # noqa: E402
                                         GET_PLAN, planner_topic, REPORT_QOS, SOLVED_NODES)

PLANNER = DEFAULT_PLANNER
TIMEOUT = 60.0
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def deep_writer_qos(depth: int) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def planner_command() -> list[str]:
    script = os.path.join(sysconfig.get_path('scripts'), 'planner_node')
    if os.access(script, os.X_OK):
        return [script]
    return [sys.executable, '-m', 'andor_planner.ros.planner_node']


def memory(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM of a process, in MiB."""
    values = {}
    with open(f'/proc/{pid}/status', encoding='ascii') as status:
        for line in status:
            key, _, rest = line.partition(':')
            if key in ('VmRSS', 'VmHWM'):
                values[key] = int(rest.split()[0]) // 1024
    return values


class Monitor(Node):
    """Counts the planner's events; calls its services; keeps the last diagnostics."""

    def __init__(self, **kwargs):
        super().__init__('edges_monitor', **kwargs)
        self.events: list[dict] = []
        self.changed = threading.Condition()
        self.diagnostics: Optional[dict] = None
        self.create_subscription(String, planner_topic(PLANNER, EVENTS), self._on_event,
                                 KEEP_ALL)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, 10)
        self.get_plan = self.create_client(Trigger, planner_topic(PLANNER, GET_PLAN))
        self.set_parameters = self.create_client(SetParameters, f'{PLANNER}/set_parameters')
        self.reports = self.create_publisher(String, planner_topic(PLANNER, SOLVED_NODES),
                                             REPORT_QOS)

    def _on_event(self, msg: String) -> None:
        event = json.loads(msg.data)
        with self.changed:
            self.events.append(event)
            self.changed.notify_all()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self.changed:
            self.diagnostics = {kv.key: kv.value for kv in msg.status[0].values}
            self.changed.notify_all()

    def wait(self, condition, timeout: float = TIMEOUT) -> bool:
        with self.changed:
            return self.changed.wait_for(condition, timeout)


class Cell:
    """The node as a subprocess and the monitor in this process."""

    def __init__(self, folder: str, domain: int, top: str):
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                        ROS_LOG_DIR=os.path.join(folder, 'log'))
        self.node = subprocess.Popen(
            planner_command() + ['--ros-args', '-p', f'graph_file:={top}', '-p',
                                 f'journal_file:={os.path.join(folder, "journal")}', '-p',
                                 'diagnostics_period:=0.2', '--log-level', 'warn'],
            env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.monitor = Monitor(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.monitor)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        assert self.monitor.get_plan.wait_for_service(timeout_sec=TIMEOUT)
        assert self.monitor.set_parameters.wait_for_service(timeout_sec=TIMEOUT)
        assert self.monitor.wait(lambda: self.monitor.reports.get_subscription_count() > 0
                                 and self.monitor.count_publishers(
                                     planner_topic(PLANNER, EVENTS)) > 0)

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.node.terminate()
        self.node.wait(timeout=TIMEOUT)
        self._stop.set()
        self._thread.join(timeout=10)
        self.monitor.destroy_node()
        rclpy.try_shutdown(context=self.context)


# --------------------------------------------------------------------------------------
def run_switch(folder: str, domain: int, legs: int) -> dict:
    small = write_table(os.path.join(folder, 'small'), 2, hierarchical=True)
    large = write_table(os.path.join(folder, f'large{legs}'), legs, hierarchical=True)
    cell = Cell(folder, domain, small)
    monitor = cell.monitor
    try:
        before = memory(cell.node.pid)
        plan_times, report_times = [], []
        done = threading.Event()

        def keep_asking() -> None:
            i = 0
            while not done.is_set():
                start = time.perf_counter()
                assert monitor.get_plan.call(Trigger.Request(), timeout_sec=TIMEOUT)
                plan_times.append(time.perf_counter() - start)
                name = f'during_{i}'
                start = time.perf_counter()
                monitor.reports.publish(String(data=name))
                assert monitor.wait(lambda: any(e['name'] == name
                                                for e in monitor.events[-20:]))
                report_times.append(time.perf_counter() - start)
                i += 1
                done.wait(0.02)

        asker = threading.Thread(target=keep_asking)
        asker.start()
        start = time.perf_counter()
        request = SetParameters.Request(parameters=[
            Parameter('graph_file', value=large).to_parameter_msg()])
        response = monitor.set_parameters.call(request, timeout_sec=TIMEOUT)
        replied = time.perf_counter() - start
        assert response.results[0].successful, response.results[0].reason
        assert monitor.wait(lambda: any(e['action'] == 'graph_switched'
                                        for e in monitor.events), 600)
        switched = time.perf_counter() - start
        done.set()
        asker.join()
        after = memory(cell.node.pid)
        return {'legs': legs, 'reply_ms': replied * 1000, 'switch_s': switched,
                'plan_median_ms': statistics.median(plan_times) * 1000,
                'plan_max_ms': max(plan_times) * 1000, 'plans': len(plan_times),
                'report_median_ms': statistics.median(report_times) * 1000,
                'report_max_ms': max(report_times) * 1000,
                'rss_before': before['VmRSS'], 'rss_after': after['VmRSS'],
                'hwm_after': after['VmHWM']}
    finally:
        cell.close()


def run_burst(folder: str, domain: int, reports: int) -> dict:
    top = write_table(os.path.join(folder, 'graph'), 4, hierarchical=True)
    cell = Cell(folder, domain, top)
    monitor = cell.monitor
    try:
        start = time.perf_counter()
        sender = subprocess.run([sys.executable, __file__, '--sender', str(reports),
                                 '--domain', str(domain)], env=cell.env, capture_output=True,
                                text=True, timeout=600)
        assert sender.returncode == 0, sender.stderr
        sent = json.loads(sender.stdout.strip().splitlines()[-1])

        def answered() -> int:
            return sum(e['source'] == SOLVED_NODES for e in monitor.events)
        monitor.wait(lambda: answered() >= reports, 600)
        seconds = time.perf_counter() - start
        got = answered()
        overloaded = sum(e['code'] == 'overloaded' for e in monitor.events)
        monitor.diagnostics = None
        monitor.wait(lambda: monitor.diagnostics is not None)
        values = monitor.diagnostics or {}
        return {'reports': reports, 'send_s': sent['seconds'], 'answered_s': seconds,
                'rate': got / seconds, 'lost': reports - got, 'overloaded': overloaded,
                'waits': values.get('answer_waits'),
                'waited_s': values.get('answer_wait_seconds'),
                'hwm': memory(cell.node.pid)['VmHWM']}
    finally:
        cell.close()


def run_sender(reports: int, domain: int) -> int:
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('burst_sender', context=context)
    writer = node.create_publisher(String, planner_topic(PLANNER, SOLVED_NODES),
                                   deep_writer_qos(reports))
    deadline = time.monotonic() + TIMEOUT
    while writer.get_subscription_count() == 0:
        assert time.monotonic() < deadline, 'the planner never subscribed'
        time.sleep(0.05)
    start = time.perf_counter()
    for i in range(reports):
        writer.publish(String(data=f'nothing_{i}'))
    seconds = time.perf_counter() - start
    from rclpy.duration import Duration
    writer.wait_for_all_acked(Duration(seconds=600))
    print(json.dumps({'seconds': seconds}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--switch-legs', type=int, nargs='*', default=[3000, 30000])
    parser.add_argument('--bursts', type=int, nargs='*', default=[20000, 50000, 100000])
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    parser.add_argument('--sender', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--domain', type=int, default=150 + os.getpid() % 50)
    args = parser.parse_args(argv)
    if args.sender:
        return run_sender(args.sender, args.domain)
    with tempfile.TemporaryDirectory(prefix='andor_bench_edges_') as folder:
        for legs in args.switch_legs:
            r = run_switch(os.path.join(folder, f'switch{legs}'), args.domain, legs)
            if args.json:
                print(json.dumps({'case': 'switch', **r}), flush=True)
                continue
            print(f'switch to a {r["legs"]}-leg hierarchical table: reply {r["reply_ms"]:.1f}'
                  f' ms, graph_switched after {r["switch_s"]:.1f} s; meanwhile get_plan '
                  f'median {r["plan_median_ms"]:.1f} / max {r["plan_max_ms"]:.0f} ms '
                  f'({r["plans"]} calls), a report answered median '
                  f'{r["report_median_ms"]:.1f} / max {r["report_max_ms"]:.0f} ms; node '
                  f'RSS {r["rss_before"]} -> {r["rss_after"]} MiB (peak {r["hwm_after"]})',
                  flush=True)
        for reports in args.bursts:
            r = run_burst(os.path.join(folder, f'burst{reports}'), args.domain, reports)
            if args.json:
                print(json.dumps({'case': 'burst', **r}), flush=True)
                continue
            print(f'burst of {r["reports"]}: sent in {r["send_s"]:.1f} s, all answered '
                  f'after {r["answered_s"]:.1f} s ({r["rate"]:.0f}/s), lost {r["lost"]}, '
                  f'overloaded {r["overloaded"]}; answers waited {r["waits"]} times, '
                  f'{r["waited_s"]} s; node peak RSS {r["hwm"]} MiB', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

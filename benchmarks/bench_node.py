#!/usr/bin/env python3
"""Benchmark of the planner node as a client sees it: latency next to the transport floor,
start-up time and memory.

Usage (from the checkout, with the project's venv, after scripts/setup_venv.sh):

    .venv/bin/python benchmarks/bench_node.py                   # shipped, flat-1000, flat-10000
    .venv/bin/python benchmarks/bench_node.py --graphs flat-1000 --reports 100 --json
    .venv/bin/python benchmarks/bench_node.py --phases flat-10000   # where start-up goes

Per graph (``shipped``: the package's example; ``flat-N`` / ``hierarchical-N``: a table of N
legs from `andor_planner.core.generate.write_table`), three processes on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS domain of the benchmark's own, logs in a
temporary folder):

* the node: the venv's ``planner_node`` on that graph, defaults otherwise (no journal);
* the echo (this script with ``--echo``): the transport floor. Asked for a size, it publishes
  a latched std_msgs/String of that size at once, from the subscription's callback;
* the client (this process): plays the cheapest-first policy, one report at a time at
  ``--rate`` reports/s (closed loop: it waits for the answer before the next one is due).

Measured per report: from publishing the report until a ``~/feasible`` with the revision it
leads to arrives (and, when the node has it, the same for ``~/feasible_delta``); then, half
a period later, the floor: from asking the echo for a message of the size that ``~/feasible``
had until it arrives. Both are taken as serialized messages (arrival time before any
decoding), so the ratio compares like with like. Also measured: from starting the node to
the first ``~/feasible``, and the node's resident memory once it is idle after start-up and
after the run.

``--phases CASE`` measures start-up piece by piece in a fresh process instead: importing
rclpy, a bare rclpy node, loading the graph, the session (planner state), the first
documents, the plan and the DOT, each with its time and the RSS after it.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from typing import Optional

ROS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
os.environ.update(ROS_ENV)

HERE = os.path.dirname(os.path.abspath(__file__))
TIMEOUT = 120.0
#: This run's own namespace: a planner (or echo) another run left on the same domain is then
#: none of ours. The echo listens and answers beside the planner.
NAMESPACE = f'/bench_node_{os.getpid()}'
FLOOR_REQUEST = 'floor_request'
FLOOR_REPLY = 'floor_reply'
_REVISION = re.compile(rb'"revision":(\d+)')
#: The node's own account of its start-up (planner_node logs it once ready).
_READY = re.compile(r'ready: first state published ([\d.]+) s after the node was created '
                    r'\(graph loaded in ([\d.]+) s, planner state ([\d.]+) s, endpoints and '
                    r'first publication ([\d.]+) s\)(?:, ([\d.]+) s after the process started)?')


def rss_mib(pid: int) -> float:
    """Resident set size of a process, MiB."""
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    return float('nan')


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time a process has used."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def wait_idle(pid: int, limit: float = 20.0) -> None:
    """Until the process uses under 2 % of a core over half a second (or `limit` s)."""
    deadline = time.monotonic() + limit
    before = cpu_seconds(pid)
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = cpu_seconds(pid)
        if now - before < 0.01:
            return
        before = now


def free_domain(first: int = 150, last: int = 232, listen: float = 1.0) -> int:
    """A ROS domain on which no process of this machine shows itself within `listen`
    seconds: two benchmarks (or a benchmark and a test) on one domain hear each other's
    planner, which reads as lost or reordered reports."""
    import random

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    candidates = list(range(first, last + 1))
    random.shuffle(candidates)
    for domain in candidates[:20]:
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            node = rclpy.create_node(f'andor_bench_look_{os.getpid()}', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + listen
            others = []
            while time.monotonic() < deadline and not others:
                executor.spin_once(timeout_sec=0.1)
                others = [n for n, _ in node.get_node_names_and_namespaces()
                          if n != node.get_name()]
            executor.shutdown()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        if not others:
            return domain
    raise SystemExit(f'no free ROS domain between {first} and {last}')


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def graph_file(case: str, folder: str) -> str:
    """The top graph file of a case (``shipped``, ``flat-N``, ``hierarchical-N``)."""
    from andor_planner.core.generate import write_table
    from andor_planner.ros.share import default_graph_path
    if case == 'shipped':
        return default_graph_path()
    shape, _, legs = case.partition('-')
    if shape not in ('flat', 'hierarchical') or not legs.isdigit():
        raise SystemExit(f'unknown graph {case!r}: shipped, flat-N or hierarchical-N')
    return write_table(os.path.join(folder, case), int(legs), hierarchical=shape != 'flat')


# --------------------------------------------------------------------------------------
# the echo process: the transport floor
def run_echo(args) -> int:
    """Answer each request ``<seq> <size>`` with a latched String of that size."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from std_msgs.msg import String

    from andor_planner.ros.interface import LATCHED_QOS, REPORT_QOS

    rclpy.init(domain_id=args.domain)
    node = Node('andor_bench_echo', namespace=args.namespace)
    reply = node.create_publisher(String, FLOOR_REPLY, LATCHED_QOS)
    filler = ['']

    def on_request(msg: String) -> None:
        seq, size = msg.data.split()
        head = seq + ' '
        if len(filler[0]) < int(size):
            filler[0] = 'x' * int(size)
        reply.publish(String(data=head + filler[0][:max(0, int(size) - len(head))]))

    node.create_subscription(String, FLOOR_REQUEST, on_request, REPORT_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --------------------------------------------------------------------------------------
# the client (this process)
def make_client(context, namespace: str):
    """The benchmark's client node in `namespace`, beside the planner and the echo (built
    here: rclpy is imported only when needed)."""
    from rclpy.node import Node
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from andor_planner.ros import interface

    class Client(Node):
        """Sends reports and floor requests; records arrivals, undecoded."""

        def __init__(self):
            super().__init__('andor_bench_client', namespace=namespace, context=context)
            planner = f'{namespace}/{interface.NODE_NAME}'
            topic = lambda name: interface.planner_topic(planner, name)  # noqa: E731
            self.reports = {kind: self.create_publisher(String, topic(name),
                                                        interface.REPORT_QOS)
                            for name, kind in interface.REPORT_TOPICS.items()}
            self.floor = self.create_publisher(String, FLOOR_REQUEST, interface.REPORT_QOS)
            self.reset = self.create_client(Trigger, topic(interface.RESET))
            self.changed = threading.Condition()
            self.feasible: list[tuple[float, int, int]] = []     # (time, revision, bytes)
            self.deltas: list[tuple[float, int, int]] = []
            self.replies: list[tuple[float, int, int]] = []      # (time, seq, bytes)
            self.floor_seq = 0                  # over the whole run: the reply is latched
            self.create_subscription(String, topic(interface.FEASIBLE),
                                     lambda raw: self._record(self.feasible, raw, True),
                                     interface.LATCHED_QOS, raw=True)
            delta = getattr(interface, 'FEASIBLE_DELTA', None)
            if delta is not None:
                self.create_subscription(String, topic(delta),
                                         lambda raw: self._record(self.deltas, raw, True),
                                         getattr(interface, 'DELTA_QOS'), raw=True)
            self.create_subscription(String, FLOOR_REPLY,
                                     lambda raw: self._record(self.replies, raw, False),
                                     interface.LATCHED_QOS, raw=True)

        def _record(self, into: list, raw: bytes, document: bool) -> None:
            now = time.perf_counter()
            if document:
                found = _REVISION.search(raw, 0, 400)
                number = int(found.group(1)) if found else -1
            else:
                number = int(bytes(raw[8:28]).split(b' ', 1)[0])
            with self.changed:
                into.append((now, number, len(raw)))
                self.changed.notify_all()

        def wait_for(self, records: list, number: int, timeout: float = TIMEOUT
                     ) -> tuple[float, int, int]:
            """The first record at or past `number` (waits for it)."""
            with self.changed:
                ok = self.changed.wait_for(
                    lambda: records and records[-1][1] >= number, timeout)
                if not ok:
                    raise SystemExit(f'bench_node: nothing at {number} within {timeout} s '
                                     f'(last: {records[-1][1] if records else None})')
                return next(r for r in records if r[1] >= number)

    return Client()


def play(top: str, count: int) -> tuple[list[tuple[str, str]], bool]:
    """The first `count` reports of a cheapest-first run (the whole run when shorter),
    and whether they end solved."""
    from andor_planner.core.graph import load_graph
    from andor_planner.core.policy import cheapest
    from andor_planner.core.session import Session

    session = Session(load_graph(top))
    reports = []
    while len(reports) < count and not session.planner.solved:
        item, _ = cheapest(session.planner.feasible())
        payload = json.dumps({'name': item.name, 'graph': item.scope})
        [outcome] = session.submit(item.kind, payload)
        assert outcome.accepted, outcome.reason
        reports.append((item.kind, payload))
    return reports, session.planner.solved


def spin_in_background(node, context):
    """An executor thread for `node`; returns a function that stops it."""
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()

    def halt() -> None:
        stop.set()
        thread.join(timeout=10)
        executor.shutdown(timeout_sec=5)
    return halt


def run_case(case: str, args, client, env: dict, folder: str) -> dict:
    """Start the node on one graph, measure start-up, memory and the closed loop."""
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    top = graph_file(case, folder)
    reports, solved = play(top, args.reports)
    command = args.node.split() + ['--ros-args', '-r', f'__ns:={args.namespace}',
                                   '-p', f'graph_file:={top}']
    for parameter in args.param:
        command += ['-p', parameter]
    log = open(os.path.join(folder, f'node-{case}.log'), 'w+', encoding='utf-8')
    with client.changed:
        client.feasible.clear()
        client.deltas.clear()
    started = time.perf_counter()
    node = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=log,
                            start_new_session=True)
    try:
        first = client.wait_for(client.feasible, 0)
        startup = first[0] - started
        revision = first[1]
        wait_idle(node.pid)
        rss_idle = rss_mib(node.pid)
        log.seek(0)
        ready = _READY.search(log.read())
        deadline = time.monotonic() + TIMEOUT
        while any(p.get_subscription_count() == 0 for p in client.reports.values()):
            if time.monotonic() > deadline:
                raise SystemExit('bench_node: the planner does not subscribe to reports')
            time.sleep(0.05)
        if not client.reset.wait_for_service(timeout_sec=TIMEOUT):
            raise SystemExit('bench_node: no ~/reset service')
        latencies, delta_latencies, floors, sizes = [], [], [], []
        interval = 1.0 / args.rate
        due = time.perf_counter()
        step = 0
        for k in range(args.reports + args.warmup):
            if step == len(reports):       # solved: start over (not timed)
                response = client.reset.call(Trigger.Request(), timeout_sec=TIMEOUT)
                if response is None or not response.success:
                    raise SystemExit(f'bench_node: reset failed: {response}')
                revision += 1
                step = 0
            kind, payload = reports[step]
            step += 1
            revision += 1
            due = max(due + interval, time.perf_counter())
            time.sleep(max(0.0, due - time.perf_counter()))
            sent = time.perf_counter()
            client.reports[kind].publish(String(data=payload))
            arrived, _, size = client.wait_for(client.feasible, revision)
            delta = (client.wait_for(client.deltas, revision, 5.0)[0]
                     if client.deltas else None)
            time.sleep(max(0.0, due + interval / 2 - time.perf_counter()))
            client.floor_seq += 1
            asked = time.perf_counter()
            client.floor.publish(String(data=f'{client.floor_seq} {size - 9}'))
            replied = client.wait_for(client.replies, client.floor_seq)[0]
            if k < args.warmup:
                continue
            latencies.append(arrived - sent)
            floors.append(replied - asked)
            sizes.append(size)
            if delta is not None:
                delta_latencies.append(delta - sent)
        wait_idle(node.pid, 5.0)
        rss_after = rss_mib(node.pid)
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(node.pid, signal.SIGKILL)
    median, floor = statistics.median(latencies), statistics.median(floors)
    return {
        'graph': case, 'reports': len(latencies), 'feasible_bytes': int(statistics.median(sizes)),
        'latency_ms': {'median': 1000 * median, 'p99': 1000 * percentile(latencies, 0.99),
                       'max': 1000 * max(latencies)},
        'floor_ms': {'median': 1000 * floor, 'p99': 1000 * percentile(floors, 0.99)},
        'ratio': median / floor,
        'delta_ms': ({'median': 1000 * statistics.median(delta_latencies),
                      'p99': 1000 * percentile(delta_latencies, 0.99)}
                     if delta_latencies else None),
        'startup_s': startup, 'rss_idle_mib': rss_idle, 'rss_after_mib': rss_after,
        # As the node says (None: a node that does not say): process start to first state,
        # and of that, the graph loader's, the planner's and the node's own part.
        'node_startup_s': ({'process': float(ready.group(5)) if ready.group(5) else None,
                            'node': float(ready.group(1)), 'load': float(ready.group(2)),
                            'planner': float(ready.group(3)),
                            'publication': float(ready.group(4))} if ready else None),
    }


def run_all(args) -> list[dict]:
    import rclpy
    from rclpy.context import Context

    results = []
    with tempfile.TemporaryDirectory(prefix='andor_bench_node_') as folder:
        env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
                   ROS_LOG_DIR=os.path.join(folder, 'log'), **ROS_ENV)
        echo = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--echo',
                                 '--domain', str(args.domain), '--namespace', args.namespace],
                                env=env, start_new_session=True)
        context = Context()
        rclpy.init(context=context, domain_id=args.domain)
        client = make_client(context, args.namespace)
        halt = spin_in_background(client, context)
        try:
            deadline = time.monotonic() + TIMEOUT
            while client.floor.get_subscription_count() == 0:
                if time.monotonic() > deadline:
                    raise SystemExit('bench_node: the echo process did not come up')
                time.sleep(0.05)
            for case in args.graphs.split(','):
                results.append(run_case(case, args, client, env, folder))
                if not args.json:
                    print_row(results[-1], header=len(results) == 1)
        finally:
            os.killpg(echo.pid, signal.SIGINT)
            echo.wait(timeout=30)
            halt()
            client.destroy_node()
            rclpy.try_shutdown(context=context)
    return results


def print_row(r: dict, header: bool) -> None:
    if header:
        print(f'{"graph":<16} {"~/feasible":>10} {"median":>8} {"p99":>8} {"floor":>8} '
              f'{"f. p99":>8} {"ratio":>6} {"delta":>8} {"start":>7} {"idle RSS":>9} '
              f'{"after":>7}  start as the node says (process; load, planner, node)')
    delta = r['delta_ms']
    delta_text = f'{delta["median"]:.2f}ms' if delta else '-'
    print(f'{r["graph"]:<16} {r["feasible_bytes"]:>9}B {r["latency_ms"]["median"]:>6.2f}ms '
          f'{r["latency_ms"]["p99"]:>6.2f}ms {r["floor_ms"]["median"]:>6.2f}ms '
          f'{r["floor_ms"]["p99"]:>6.2f}ms {r["ratio"]:>6.2f} {delta_text:>8} '
          f'{r["startup_s"]:>6.2f}s {r["rss_idle_mib"]:>6.0f}MiB {r["rss_after_mib"]:>4.0f}MiB  '
          + _node_startup_text(r['node_startup_s']), flush=True)


def _node_startup_text(said: Optional[dict]) -> str:
    if said is None:
        return '-'
    process = '?' if said['process'] is None else f'{said["process"]:.2f}'
    return (f'{process} s ({said["load"]:.2f} + {said["planner"]:.2f} + '
            f'{said["publication"]:.2f} s)')


# --------------------------------------------------------------------------------------
# start-up piece by piece
def run_phases(case: str) -> list[dict]:
    """Time and RSS after each start-up step, in this (fresh) process."""
    phases = []
    clock = time.perf_counter()

    def phase(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        phases.append({'phase': name, 'ms': 1000 * (now - clock),
                       'rss_mib': rss_mib(os.getpid())})
        clock = time.perf_counter()

    phase('interpreter')
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from andor_planner.ros.process import defer_unused_imports
    defer_unused_imports()      # as the node's main does: numpy only if used
    phase('import rclpy')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    context = Context()
    rclpy.init(context=context)
    bare = Node('andor_bench_bare', context=context)
    phase('rclpy init + bare node')
    from andor_planner.core.documents import dumps, feasible_document, plan_summary
    from andor_planner.core.feasible_delta import FeasibleWriter
    from andor_planner.core.session import Session
    from andor_planner.ros.parameters import load_task_graph
    phase('import andor_planner')
    with tempfile.TemporaryDirectory(prefix='andor_bench_phases_') as folder:
        top = graph_file(case, folder)
        clock = time.perf_counter()
        loaded = load_task_graph(top)
        phase('load graph')
    session = Session(loaded.graph)
    phase('session (planner state)')
    gc.freeze()     # as the node does here: no full collection over the run in what follows
    session.planner.feasible()
    phase('feasible()')
    summary = plan_summary(session.planner)
    phase('plan summary (counted, as the node does)')
    writer = FeasibleWriter(session.planner)
    text = writer.text(summary)
    phase(f'first ~/feasible text ({len(text)} B)')
    writer.text(summary)
    phase('~/feasible text again (items cached)')
    session.planner.plan()
    phase('(plan(), for ~/get_plan)')
    text = dumps(feasible_document(session.planner))
    phase('(the same with feasible_document + dumps)')
    from andor_planner.core.dot import to_dot
    dot = to_dot(session.planner)
    phase(f'(DOT, built only for a subscriber: {len(dot)} B)')
    del dot, text
    bare.destroy_node()
    rclpy.try_shutdown(context=context)
    return phases


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--graphs', default='shipped,flat-1000,flat-10000',
                        help='comma-separated: shipped, flat-N, hierarchical-N')
    parser.add_argument('--reports', type=int, default=50, help='timed reports per graph')
    parser.add_argument('--warmup', type=int, default=3, help='untimed reports first')
    parser.add_argument('--rate', type=float, default=5.0, help='reports per second')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter for the node, e.g. publish_dot:=false')
    parser.add_argument('--node', default=os.path.join(sysconfig.get_path('scripts'),
                                                       'planner_node'),
                        help='the node command (default: this venv\'s planner_node)')
    parser.add_argument('--phases', metavar='GRAPH', help='start-up piece by piece instead')
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    parser.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--namespace', default=NAMESPACE, help=argparse.SUPPRESS)
    parser.add_argument('--domain', type=int, default=None,
                        help='the ROS domain (default: one no other process uses)')
    args = parser.parse_args(argv)
    # As in the node: a hand-over between this process's threads must not wait 5 ms.
    sys.setswitchinterval(0.001)
    if args.echo:
        return run_echo(args)
    if args.domain is None and not args.phases:
        args.domain = free_domain()
    if args.phases:
        phases = run_phases(args.phases)
        for p in phases:
            if args.json:
                print(json.dumps(dict(p, graph=args.phases)))
            else:
                print(f'{p["phase"]:<44} {p["ms"]:>9.1f} ms {p["rss_mib"]:>7.1f} MiB')
        return 0
    results = run_all(args)
    if args.json:
        for r in results:
            print(json.dumps(r))
    return 0


if __name__ == '__main__':
    sys.exit(main())

#!/usr/bin/env python3
"""Load benchmark of the planner node: sustained reports/s, loss, report-to-state latency.

Usage (from the checkout, with the project's venv, after scripts/setup_venv.sh):

    .venv/bin/python benchmarks/bench_load.py                    # 100, 1000, 5000 reports/s, 30 s
    .venv/bin/python benchmarks/bench_load.py --rates 1000 --duration 10 --no-journal
    .venv/bin/python benchmarks/bench_load.py --rates 1000,5000 --runs 3   # the targets

Three processes per rate, all on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a
ROS domain of the benchmark's own, logs in a temporary folder):

* the node: the venv's ``planner_node`` (or ``--node``) on a generated hierarchical table
  (``--legs``), with ``auto_solve_parents:=true`` and a fresh journal (one fsync per batch
  of reports) unless ``--no-journal``;
* the publisher (this script with ``--publisher``): plays the table to its end again and
  again, paced at the target rate. A play is the top graph's leaves on ``~/solved_nodes``,
  then every hyper-arc of the cheapest solution on ``~/solved_hyperarcs``, then a
  ``~/reset`` call; every ``--reject-every``-th hyper-arc is sent twice, and the second copy
  is rejected (already solved). The two topics are not ordered relative to each other, so
  the publisher waits for ``~/feasible`` to show its leaves before it sends the arcs that
  need them, and for the end of a play before the reset; it never waits otherwise, and
  sends late reports at once to keep to the schedule;
* the monitor (this process): counts the events on ``~/events`` (one per report), checks
  that each topic's events come in the order of its reports and say accepted or rejected
  as the core predicts, compares the final ``~/feasible`` with the core's own, and calls
  ``~/get_plan`` every 0.1 s to see that the node stays responsive.

Printed per rate: reports sent per second (sustained: all reports over the sending time),
the node's answers per second, lost reports (sent without an event), reports refused as
``overloaded`` (by the events' code: answered, not applied), order and final-state checks,
the latency from sending an accepted report to receiving a ``~/feasible`` that includes it
(median, p99, max; measured in the publisher, which listens to ``~/feasible`` only), and the
``~/get_plan`` round trips of the monitor during the load (median/max and the number of
calls), the node's CPU time per report (all its threads, over the run), and what an
fsync of the journal's disk takes just after the run (append a line, fsync: median and p99;
a journaled report waits for one). At the 5000/s target the publisher sends as fast as the
node lets it: it waits for ``~/feasible`` twice a play, so the sustained rate is the node's
capacity. ``--runs N`` repeats everything N times and ends with a summary (the p99 of each
run at each rate, and the capacity). Each rate runs on a ROS domain no other process shows
itself on (two benchmarks on one domain would hear each other's planner).
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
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

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from andor_planner.core.documents import dumps, feasible_document  # noqa: E402
from andor_planner.core.generate import write_table  # noqa: E402
from andor_planner.core.graph import load_graph  # noqa: E402
from andor_planner.core.planner import HYPERARC, NODE  # noqa: E402
from andor_planner.core.session import Session  # noqa: E402
from andor_planner.core.outcomes import RejectionCode  # noqa: E402
from andor_planner.ros.interface import (EVENTS, FEASIBLE, NODE_NAME,  # noqa: E402
                                         GET_PLAN, LATCHED_QOS, planner_topic, REPORT_QOS,
                                         REPORT_TOPICS, RESET)
from andor_planner.ros.planner_node import GIL_SWITCH_INTERVAL  # noqa: E402
from bench_node import cpu_seconds, free_domain  # noqa: E402 - beside this file

TOPIC = {kind: topic for topic, kind in REPORT_TOPICS.items()}
TIMEOUT = 30.0
_RUN_NUMBERS = itertools.count(1)


class Spinner:
    """An executor spinning one node in a background thread until stopped."""

    def __init__(self, node: Node, context: Context):
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.executor.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.executor.shutdown(timeout_sec=5)


# --------------------------------------------------------------------------------------
# the publisher process
class Play:
    """One play of the table: reports with what the core says of each, and sync points."""

    def __init__(self, top_file: str, reject_every: int):
        session = Session(load_graph(top_file), auto_solve_parents=True)
        planner = session.planner
        self.leaves: list[tuple[str, str, bool]] = []     # (kind, payload, accepted)
        self.arcs: list[tuple[str, str, bool]] = []
        arcs = 0
        while not planner.solved:
            item = min(planner.feasible(), key=lambda pair: pair[1])[0]
            payload = json.dumps({'name': item.name, 'graph': item.scope})
            [outcome] = session.submit(item.kind, payload)
            assert outcome.accepted, outcome.reason
            if item.kind == NODE:
                self.leaves.append((NODE, payload, True))
            else:
                arcs += 1
                self.arcs.append((HYPERARC, payload, True))
                if reject_every and arcs % reject_every == 0 and not planner.solved:
                    self.arcs.append((HYPERARC, payload, False))
        # Revisions over one play: +1 per accepted report, +1 for the reset.
        self.accepted_leaves = len(self.leaves)
        self.accepted_arcs = sum(1 for _, _, ok in self.arcs if ok)
        self.final_feasible = json.loads(dumps(feasible_document(planner)))


class LoadPublisher(Node):
    """Sends the plays at a steady rate; waits on ~/feasible only where order needs it."""

    def __init__(self, planner: str, **kwargs):
        super().__init__('load_publisher', **kwargs)
        self.pubs = {kind: self.create_publisher(String, planner_topic(planner, topic), REPORT_QOS)
                     for kind, topic in TOPIC.items()}
        self.reset = self.create_client(Trigger, planner_topic(planner, RESET))
        self.revision = 0
        self.received: list[tuple[float, int]] = []     # (time, revision) of ~/feasible
        self.changed = threading.Condition()
        self.create_subscription(String, planner_topic(planner, FEASIBLE), self._on_feasible,
                                 LATCHED_QOS)

    def _on_feasible(self, msg: String) -> None:
        now = time.monotonic()
        revision = json.loads(msg.data)['revision']
        with self.changed:
            self.revision = revision
            self.received.append((now, revision))
            self.changed.notify_all()

    def wait_revision(self, revision: int) -> None:
        with self.changed:
            if not self.changed.wait_for(lambda: self.revision >= revision, TIMEOUT):
                raise SystemExit(f'publisher: ~/feasible stuck at revision {self.revision}, '
                                 f'waiting for {revision}')

    def wait_connected(self) -> None:
        deadline = time.monotonic() + TIMEOUT
        while any(p.get_subscription_count() == 0 for p in self.pubs.values()) \
                or self.revision == 0:
            if time.monotonic() > deadline:
                raise SystemExit('publisher: the planner node was not found')
            with self.changed:
                self.changed.wait(0.05)
        if not self.reset.wait_for_service(timeout_sec=TIMEOUT):
            raise SystemExit('publisher: no ~/reset service')


def run_publisher(args) -> int:
    """Play the table at args.rate for args.duration seconds; write what was sent."""
    play = Play(args.graph, args.reject_every)
    context = Context()
    rclpy.init(context=context, domain_id=args.domain)
    node = LoadPublisher(args.planner, context=context)
    spinner = Spinner(node, context)
    node.wait_connected()
    revision = node.revision
    # (time, topic, payload, accepted, the revision the node is at once it has applied it)
    sent: list[tuple[float, str, str, bool, int]] = []
    resets = 0
    interval = 1.0 / args.rate
    start = time.monotonic()
    end = start + args.duration

    def send(batch: list[tuple[str, str, bool]]) -> None:
        nonlocal revision
        for kind, payload, accepted in batch:
            due = start + len(sent) * interval
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            node.pubs[kind].publish(String(data=payload))
            revision += accepted
            sent.append((time.monotonic(), TOPIC[kind], payload, accepted, revision))

    while True:        # whole plays only: the last one ends solved
        send(play.leaves)
        node.wait_revision(revision)          # the arcs need the leaves
        send(play.arcs)
        node.wait_revision(revision)          # the reset must come after the whole play
        if time.monotonic() >= end:
            break
        response = node.reset.call(Trigger.Request(), timeout_sec=TIMEOUT)
        if response is None or not response.success:
            raise SystemExit(f'publisher: reset failed: {response}')
        revision += 1
        resets += 1
    with open(args.log, 'w', encoding='utf-8') as stream:
        json.dump({'sent': sent, 'resets': resets, 'final_revision': revision,
                   'feasible_received': node.received,
                   'final_feasible': play.final_feasible}, stream)
    spinner.stop()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


# --------------------------------------------------------------------------------------
# the monitor (this process) and the run of one rate
class Monitor(Node):
    """Records what the planner node says, with the time it arrives."""

    def __init__(self, planner: str, **kwargs):
        super().__init__('load_monitor', **kwargs)
        self.events: list[tuple[float, str]] = []
        self.feasible: list[tuple[float, int]] = []
        self.last_feasible: Optional[str] = None
        self.changed = threading.Condition()
        self.create_subscription(String, planner_topic(planner, EVENTS), self._on_event,
                                 REPORT_QOS)
        self.create_subscription(String, planner_topic(planner, FEASIBLE), self._on_feasible,
                                 LATCHED_QOS)
        self.get_plan = self.create_client(Trigger, planner_topic(planner, GET_PLAN))

    def _on_event(self, msg: String) -> None:
        # Decoded after the run: the monitor must keep up with the node.
        with self.changed:
            self.events.append((time.monotonic(), msg.data))
            self.changed.notify_all()

    def _on_feasible(self, msg: String) -> None:
        now = time.monotonic()
        revision = json.loads(msg.data)['revision']
        with self.changed:
            self.feasible.append((now, revision))
            self.last_feasible = msg.data
            self.changed.notify_all()

    def wait(self, condition, timeout: float) -> bool:
        with self.changed:
            return self.changed.wait_for(condition, timeout)


def fsync_times(folder: str, count: int = 300) -> dict:
    """What the journal's disk takes now for the node's kind of write: append a line,
    fsync (median and p99, ms). A journaled report is answered after one: on a disk
    shared with other work this is most of the p99."""
    path = os.path.join(folder, 'fsync-probe')
    times = []
    with open(path, 'ab') as stream:
        for _ in range(count):
            stream.write(b'{"op":"report","kind":"node","graph":"T","name":"x"}\n')
            stream.flush()
            before = time.perf_counter()
            os.fsync(stream.fileno())
            times.append(time.perf_counter() - before)
    os.unlink(path)
    return {'median': 1000 * statistics.median(times), 'p99': 1000 * percentile(times, 0.99)}


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_rate(args, rate: int, domain: int, folder: str) -> dict:
    """One rate: start the node and the publisher, watch, check, measure."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_LOG_DIR=os.path.join(folder, 'log'),
               **ROS_ENV)
    top = write_table(os.path.join(folder, 'graph'), args.legs, hierarchical=True)
    # A fresh journal each time: one left by an earlier run at this rate would be replayed,
    # and the node would resume that run's end state.
    number = next(_RUN_NUMBERS)
    journal = os.path.join(folder, f'journal-{number}-{rate}.jsonl')
    # A namespace of this run's own: a planner another run left on the same domain (its
    # discovery can take longer than free_domain listens) is then no planner of ours.
    namespace = f'/bench_load_{os.getpid()}_{domain}'
    planner_name = f'{namespace}/{NODE_NAME}'
    node_command = args.node.split() + ['--ros-args', '-r', f'__ns:={namespace}',
                                        '-p', f'graph_file:={top}',
                                        '-p', 'auto_solve_parents:=true']
    if args.journal:
        node_command += ['-p', f'journal_file:={journal}']
    for parameter in args.param:
        node_command += ['-p', parameter]
    node_log = open(os.path.join(folder, f'node-{number}-{rate}.log'), 'w+', encoding='utf-8')
    planner = subprocess.Popen(node_command, env=env, stdout=subprocess.DEVNULL,
                               stderr=node_log, start_new_session=True)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    monitor = Monitor(planner_name, context=context)
    spinner = Spinner(monitor, context)
    publisher = None
    try:
        if not (monitor.wait(lambda: monitor.last_feasible is not None, TIMEOUT)
                and monitor.get_plan.wait_for_service(timeout_sec=TIMEOUT)):
            raise SystemExit('monitor: the planner node did not come up')
        deadline = time.monotonic() + TIMEOUT
        while monitor.count_publishers(planner_topic(planner_name, EVENTS)) == 0:
            if time.monotonic() > deadline:
                raise SystemExit('monitor: no ~/events publisher')
            time.sleep(0.05)
        log = os.path.join(folder, f'sent-{rate}.json')
        cpu_before = cpu_seconds(planner.pid)
        publisher = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), '--publisher', '--graph', top,
             '--rate', str(rate), '--duration', str(args.duration), '--log', log,
             '--domain', str(domain), '--reject-every', str(args.reject_every),
             '--planner', planner_name],
            env=env, start_new_session=True)
        plan_times: list[float] = []
        plan_failures = 0
        while publisher.poll() is None:
            before = time.monotonic()
            response = monitor.get_plan.call(Trigger.Request(), timeout_sec=5.0)
            if response is None or not response.success:
                plan_failures += 1
            else:
                plan_times.append(time.monotonic() - before)
            time.sleep(0.1)
        if publisher.returncode != 0:
            node_log.seek(0)
            tail = ''.join(node_log.readlines()[-15:])
            last = '\n'.join(data for _, data in monitor.events[-5:])
            raise SystemExit(f'the publisher failed (exit code {publisher.returncode}); the '
                             f'node\'s log ends with:\n{tail}\nthe last events:\n{last}')
        with open(log, encoding='utf-8') as stream:
            record = json.load(stream)
        sent = record['sent']
        monitor.wait(lambda: len(monitor.events) - record['resets'] >= len(sent), 10.0)
        monitor.wait(lambda: monitor.feasible[-1][1] >= record['final_revision'], 10.0)
        node_cpu = cpu_seconds(planner.pid) - cpu_before
    finally:
        if publisher is not None and publisher.poll() is None:
            os.killpg(publisher.pid, signal.SIGKILL)
        planner.send_signal(signal.SIGINT)
        try:
            planner.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(planner.pid, signal.SIGKILL)
        spinner.stop()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)
    return dict(measure(rate, record, monitor, plan_times, plan_failures),
                node_cpu_ms_per_report=1000 * node_cpu / len(record['sent']),
                fsync_ms=fsync_times(folder) if args.journal else None)


def measure(rate: int, record: dict, monitor: Monitor, plan_times: list[float],
            plan_failures: int) -> dict:
    sent = record['sent']
    events = [(t, json.loads(data)) for t, data in monitor.events]
    reports = [(t, e) for t, e in events if e['source'] in TOPIC.values()]
    # Per topic, the k-th event answers the k-th report sent on it.
    by_topic: dict[str, list] = {topic: [] for topic in TOPIC.values()}
    for t, event in reports:
        by_topic[event['source']].append((t, event))
    in_order = True
    counters = dict.fromkeys(TOPIC.values(), 0)
    for _, topic, payload, accepted, revision in sent:
        k = counters[topic]
        counters[topic] += 1
        if k >= len(by_topic[topic]):
            continue
        _, event = by_topic[topic][k]
        if event['name'] != json.loads(payload)['name'] or event['accepted'] != accepted \
                or (accepted and event['revision'] != revision):
            in_order = False
    # Latency as the publisher saw it (a client listening to ~/feasible only): from sending
    # an accepted report to the first ~/feasible at or past the revision it leads to.
    latencies: list[float] = []
    feasible = record['feasible_received']
    position = 0
    for t_sent, _, _, accepted, revision in sent:
        if not accepted:
            continue
        while position < len(feasible) and feasible[position][1] < revision:
            position += 1
        if position < len(feasible):
            latencies.append(feasible[position][0] - t_sent)
    duration = sent[-1][0] - sent[0][0] if len(sent) > 1 else float('nan')
    last_answer = reports[-1][0] if reports else float('nan')
    final = json.loads(monitor.last_feasible)
    # Revisions count changes since the node started: compare the state, not the number.
    final.pop('revision')
    record['final_feasible'].pop('revision')
    return {
        'rate': rate,
        'sent': len(sent),
        'rejected_sent': sum(1 for s in sent if not s[3]),
        'resets': record['resets'],
        'sent_per_s': len(sent) / duration,
        'answered_per_s': len(reports) / (last_answer - sent[0][0]),
        'lost': len(sent) - len(reports),
        # Refused because the node's queue was full (answered, but not applied).
        'overloaded': sum(e['code'] == RejectionCode.OVERLOADED for _, e in reports),
        'in_order': in_order,
        'final_state_ok': final == record['final_feasible'],
        'latency_ms': {name: 1000 * value for name, value in (
            ('median', statistics.median(latencies)), ('p99', percentile(latencies, 0.99)),
            ('max', max(latencies)))} if latencies else None,
        'get_plan_ms': {'calls': len(plan_times), 'failed': plan_failures,
                        'median': 1000 * statistics.median(plan_times),
                        'max': 1000 * max(plan_times)} if plan_times else None,
    }


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', default='100,1000,5000',
                        help='target reports per second, comma-separated')
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per rate')
    parser.add_argument('--legs', type=int, default=20, help='legs of the generated table')
    parser.add_argument('--reject-every', type=int, default=10,
                        help='send every n-th hyper-arc twice (the copy is rejected); 0: never')
    parser.add_argument('--no-journal', dest='journal', action='store_false')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter for the node, e.g. publish_period:=0.0')
    parser.add_argument('--node', default=os.path.join(sysconfig.get_path('scripts'),
                                                       'planner_node'),
                        help='the node command (default: this venv\'s planner_node)')
    parser.add_argument('--runs', type=int, default=1,
                        help='run every rate this many times, one after the other')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--graph', help=argparse.SUPPRESS)
    parser.add_argument('--rate', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--log', help=argparse.SUPPRESS)
    parser.add_argument('--planner', help=argparse.SUPPRESS)
    parser.add_argument('--domain', type=int, default=None,
                        help='the ROS domain (default: for each rate, one no other process '
                        'uses)')
    args = parser.parse_args(argv)
    # As in the node: the receiving thread must not wait 5 ms for the sending one, or the
    # latency measured would be this script's own.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    if args.publisher:
        return run_publisher(args)
    runs: list[list[dict]] = []
    failed: list[str] = []
    rates = [int(r) for r in args.rates.split(',')]
    with tempfile.TemporaryDirectory(prefix='andor_bench_load_') as folder:
        for run in range(args.runs):
            runs.append([])
            for i, rate in enumerate(rates):
                domain = free_domain() if args.domain is None else args.domain + i
                try:
                    runs[-1].append(run_rate(args, rate, domain, folder))
                except SystemExit as failure:      # this rate failed: say so, go on
                    failed.append(f'run {run + 1}, {rate}/s: {failure}')
                    print(f'{rate:>9} FAILED: {failure}', flush=True)
                    continue
                if not args.json:
                    print_row(runs[-1][-1], header=run == 0 and i == 0,
                              journal=args.journal)
    if args.json:
        print(json.dumps(runs if args.runs > 1 else runs[0], indent=1))
    elif args.runs > 1 or len(rates) > 1:
        print_summary(runs)
    for failure in failed:
        print(f'FAILED: {failure}')
    return 0 if not failed and all(r['lost'] == 0 and r['in_order'] and r['final_state_ok']
                                   for run in runs for r in run) else 1


def print_row(r: dict, header: bool, journal: bool) -> None:
    if header:
        print(f'journal: {"on (one fsync per batch of reports)" if journal else "off"}')
        print(f'{"target/s":>9} {"sent":>7} {"sent/s":>8} {"answered/s":>10} {"lost":>5} '
              f'{"ovld":>5} {"order":>5} {"final":>5} {"lat med":>8} {"p99":>7} {"max":>7} '
              f'{"get_plan med/max (n)":>22} {"node CPU/report":>15} {"fsync med/p99":>14}')
    lat = r['latency_ms'] or {'median': float('nan'), 'p99': float('nan'),
                              'max': float('nan')}
    plan = r['get_plan_ms']
    plan_text = (f'{plan["median"]:.1f}/{plan["max"]:.1f} ms ({plan["calls"]})'
                 if plan else '-')
    fsync = (f'{r["fsync_ms"]["median"]:.2f}/{r["fsync_ms"]["p99"]:.1f}ms' if r['fsync_ms']
             else '-')
    print(f'{r["rate"]:>9} {r["sent"]:>7} {r["sent_per_s"]:>8.0f} {r["answered_per_s"]:>10.0f} '
          f'{r["lost"]:>5} {r["overloaded"]:>5} {"ok" if r["in_order"] else "BAD":>5} '
          f'{"ok" if r["final_state_ok"] else "BAD":>5} {lat["median"]:>6.1f}ms '
          f'{lat["p99"]:>5.1f}ms {lat["max"]:>5.1f}ms {plan_text:>22} '
          f'{r["node_cpu_ms_per_report"]:>13.3f}ms {fsync:>14}', flush=True)


def print_summary(runs: list[list[dict]]) -> None:
    """The figures the targets are about, over all runs: p99 at each rate, and the
    capacity (the most sustained at a target the node could not keep up with; else the
    most the node's CPU time per report allows)."""
    for rate in sorted({r['rate'] for run in runs for r in run}):
        at = [r for run in runs for r in run if r['rate'] == rate]
        p99 = ', '.join(f'{r["latency_ms"]["p99"]:.1f}' for r in at if r['latency_ms'])
        sustained = ', '.join(f'{r["sent_per_s"]:.0f}' for r in at)
        print(f'{rate}/s target: sustained {sustained}; p99 {p99} ms')
    if not any(runs):
        return
    best = max((r for run in runs for r in run), key=lambda r: r['sent_per_s'])
    cpu = statistics.median(r['node_cpu_ms_per_report'] for run in runs for r in run)
    print(f'capacity: {best["sent_per_s"]:.0f} reports/s sustained at the {best["rate"]}/s '
          f'target; the node\'s CPU time per report ({cpu:.3f} ms, median) allows about '
          f'{1000 / cpu:.0f}/s on one core')


if __name__ == '__main__':
    sys.exit(main())

"""A burst of 22 000 reports in a few seconds, with undo, reset and get_plan called all the
while: every report gets exactly one answer on ~/events (a verdict, or an explicit
`overloaded` refusal), counted one by one by a reliable keep-all subscriber.

The node runs as a subprocess, as a user runs it, with a journal. This process sends the
burst from a writer deep enough to hold all of it (what docs/reliability.md asks of a
client that must lose nothing) and listens with a keep-all subscriber that shares its
interpreter with three service callers, so it takes the answers more slowly than the node
gives them: the case in which a review counted 3346 answers lost, and in which the node,
with one window of 9000 answers, gave up on this live subscriber (answers.py). Each report
names something no other report names (most are names the graph does not have; one in
eight is an item of the table, whose verdict depends on how the resets and undos raced
it), so each answer is matched to its report. At the end the node's state is the journal's.
"""
from __future__ import annotations

import collections
import json
import threading

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from andor_planner.core.documents import plan_document
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import read_journal
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import Planner
from andor_planner.core.session import replay
from andor_planner.ros.interface import planner_topic, REPORT_TOPICS

from reliability_harness import (EventLog, localhost_ros, PlannerProcess, ros_environment,
                                 unique_namespace)
from ros_harness import as_json, diagnostic_values, subprocess_domain, TIMEOUT

REPORTS = 22_000
LEGS = 4
#: Seconds between two calls of each service during the burst.
CALL_PERIOD = 0.05
#: Waiting for the whole burst to be answered: the node slows to its slowest subscriber.
BURST_TIMEOUT = 300.0
TOPIC = {kind: topic for topic, kind in REPORT_TOPICS.items()}
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def burst(top: str) -> list[tuple[str, str]]:
    """(topic, name) of the burst: unknown names, and one in eight a node or hyper-arc of
    the table (accepted or not as the races decide)."""
    graph = load_graph(top)
    items = [(TOPIC['node'], n.name) for n in graph.nodes] + [
        (TOPIC['hyperarc'], a.name) for a in graph.arcs]
    reports = []
    for i in range(REPORTS):
        if i % 8 == 0:
            topic, name = items[(i // 8) % len(items)]
            reports.append((topic, name))
        else:
            reports.append((TOPIC['node' if i % 2 else 'hyperarc'], f'nothing_{i}'))
    return reports


class Reporter(Node):
    """Publishes the burst from writers deep enough to hold it whole."""

    def __init__(self, planner: str, **kwargs):
        super().__init__('burst_reporter', **kwargs)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPORTS,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.writers = {topic: self.create_publisher(String, planner_topic(planner, topic),
                                                     qos)
                        for topic in (TOPIC['node'], TOPIC['hyperarc'])}


def test_a_burst_of_22000_reports_is_answered_one_for_one(tmp_path):
    top = write_table(str(tmp_path / 'graph'), LEGS, hierarchical=True)
    journal = str(tmp_path / 'journal.jsonl')
    reports = burst(top)
    domain = subprocess_domain()
    node = PlannerProcess(tmp_path, ros_environment(tmp_path, domain), unique_namespace('burst'),
                          {'graph_file': top, 'journal_file': journal,
                           'diagnostics_period': 0.5})
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            log = ros.add(EventLog(planner=node.planner, qos=KEEP_ALL, context=ros.context))
            reporter = ros.add(Reporter(node.planner, context=ros.context))
            probe.wait_for(lambda: log.count_publishers(f'{node.planner}/events') > 0
                           and all(w.get_subscription_count() > 0
                                   for w in reporter.writers.values()), 'matched')
            calls: collections.Counter[str] = collections.Counter()
            plans_ok: list[bool] = []
            stop = threading.Event()

            def keep_calling(service: str) -> None:
                # Paced (20 calls a second each), not waited on: every reset starts a
                # journal segment, and a free-running caller would turn the burst into
                # a benchmark of file renames.
                while not stop.wait(CALL_PERIOD):
                    response = probe.triggers[service].call(Trigger.Request(),
                                                            timeout_sec=TIMEOUT)
                    assert response is not None, f'{service} did not answer'
                    calls[service] += 1
                    if service == 'get_plan':
                        plans_ok.append(response.success)

            callers = [threading.Thread(target=keep_calling, args=(service,))
                       for service in ('undo', 'reset', 'get_plan')]
            for caller in callers:
                caller.start()
            try:
                for topic, payload in reports:
                    reporter.writers[topic].publish(String(data=payload))

                counted = [0, 0]    # events looked at, answers to reports among them

                def answered() -> int:
                    # Counted as they come, not all again at every event: the subscriber's
                    # callback waits for this lock meanwhile (at 20 000 events that cost
                    # 2 ms an event, and slowed the subscriber to 50 answers a second).
                    for event in log.events[counted[0]:]:
                        counted[1] += event['source'] in (TOPIC['node'], TOPIC['hyperarc'])
                    counted[0] = len(log.events)
                    return counted[1]
                with log.changed:
                    done = log.changed.wait_for(lambda: answered() >= REPORTS, BURST_TIMEOUT)
                assert done, (f'{answered()} of {REPORTS} reports answered; the node says '
                              f'{diagnostic_values(probe) if probe.diagnostics else None}')
            finally:
                stop.set()
                for caller in callers:
                    caller.join(timeout=TIMEOUT)
            # Every service call was answered on ~/events too.
            events = log.wait_count(REPORTS + calls['undo'] + calls['reset'],
                                    'an event per report and per undo and reset')
            by_source = collections.Counter(e['source'] for e in events)
            assert by_source['undo'] == calls['undo'] and by_source['reset'] == calls['reset']
            assert len(events) == REPORTS + calls['undo'] + calls['reset']
            assert plans_ok and all(plans_ok), 'get_plan failed during the burst'

            # One answer per report: the same reports, each once.
            answers = [e for e in events if e['source'] in (TOPIC['node'], TOPIC['hyperarc'])]
            overloaded = [e for e in answers if e['code'] == RejectionCode.OVERLOADED]
            sent = collections.Counter((t, p) for t, p in reports)
            got = collections.Counter((e['source'], e['name']) for e in answers)
            assert got == sent
            # Verdicts come in the order of their topic's reports (a refusal as overloaded
            # may overtake: it is given before the queue is reached).
            for topic in (TOPIC['node'], TOPIC['hyperarc']):
                refused = collections.Counter(e['name'] for e in overloaded
                                              if e['source'] == topic)
                expected = []
                for t, payload in reports:
                    name = payload
                    if t != topic:
                        continue
                    if refused[name]:
                        refused[name] -= 1
                    else:
                        expected.append(name)
                assert [e['name'] for e in answers if e['source'] == topic
                        and e['code'] != RejectionCode.OVERLOADED] == expected, topic
            assert sum(e['accepted'] for e in answers) > 0, 'no report of the table was taken'

            # The state the node ends in is the journal's, revision included.
            contents = read_journal(journal)
            planner = Planner(load_graph(top), first_revision=contents.run_first_revision,
                              unavailable=dict(contents.header.unavailable))
            replay(planner, contents.run_entries, lambda message: None)
            assert json.loads(probe.call('get_plan').message) == as_json(
                plan_document(planner))
            probe.diagnostics = None
            probe.wait_for(lambda: probe.diagnostics is not None, '/diagnostics')
            values = diagnostic_values(probe)
            print(f'\nburst of {REPORTS}: {len(overloaded)} refused as overloaded; '
                  f'{calls["undo"]} undo, {calls["reset"]} reset, {calls["get_plan"]} get_plan '
                  f'calls; the answers waited for subscribers {values["answer_waits"]} '
                  f'times, {values["answer_wait_seconds"]} s')
        assert node.stop() == 0
        assert 'Traceback' not in node.log()
        # A slow subscriber is not a stuck one: given up on, it would miss answers once the
        # writer ran more than its depth ahead (what a CI run saw: 21 707 of 22 000).
        assert 'has not acknowledged the answers' not in node.log(), node.log()
    finally:
        node.close()

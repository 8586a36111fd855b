"""What the node publishes, and that it computes nothing nobody reads (real rclpy and DDS).

~/feasible_delta, applied from the latched ~/feasible, rebuilds every ~/feasible the node
sends; the DOT is built only while someone subscribes to ~/graph_dot, and a subscriber who
comes later gets the latest one; on a big graph, ~/feasible's progress catches up with the
plan without another report.
"""
from __future__ import annotations

import json
import signal
import threading
from typing import Iterator

import pytest

from rclpy.node import Node
from std_msgs.msg import String

from andor_planner.core.documents import feasible_document
from andor_planner.core.dot import to_dot
from andor_planner.core.feasible_delta import apply_delta
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.policy import cheapest
from andor_planner.core.session import Session
from andor_planner.ros import state_out
from andor_planner.ros.interface import (DELTA_QOS, FEASIBLE, FEASIBLE_DELTA, GRAPH_DOT,
                                         LATCHED_QOS, planner_topic)
from andor_planner.ros.share import default_graph_path

from ros_harness import (as_json, entry_point, PLANNER, ros_environment, subprocess_domain,
                         TIMEOUT, unique_namespace)
from test_ros_processes import localhost_probe, Processes, stop


class Follower(Node):
    """A client of a big graph: every ~/feasible and every delta, in arrival order; the
    DOT only when asked to subscribe to it."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.changed = threading.Condition()
        self.documents: list[dict] = []
        self.deltas: list[dict] = []
        self.dots: list[str] = []
        self._dot_subscription = None
        self.create_subscription(String, planner_topic(PLANNER, FEASIBLE),
                                 lambda m: self._add(self.documents, json.loads(m.data)),
                                 LATCHED_QOS)
        self.create_subscription(String, planner_topic(PLANNER, FEASIBLE_DELTA),
                                 lambda m: self._add(self.deltas, json.loads(m.data)),
                                 DELTA_QOS)

    def _add(self, into: list, value) -> None:
        with self.changed:
            into.append(value)
            self.changed.notify_all()

    def subscribe_dot(self) -> None:
        self._dot_subscription = self.create_subscription(
            String, planner_topic(PLANNER, GRAPH_DOT), lambda m: self._add(self.dots, m.data),
            LATCHED_QOS)

    def unsubscribe_dot(self) -> None:
        self.destroy_subscription(self._dot_subscription)

    def wait_for(self, condition, what: str) -> None:
        with self.changed:
            assert self.changed.wait_for(condition, TIMEOUT), \
                f'timed out waiting for {what}; last: {self.documents[-1:]}'


def follower(ros, planner) -> Follower:
    node = Follower(f'follower_{id(ros)}', context=ros.context)
    ros._nodes.append(ros.spinner.add(node))
    delta_topic = planner_topic(PLANNER, FEASIBLE_DELTA)
    node.wait_for(lambda: node.documents and planner.count_subscribers(delta_topic) > 0,
                  'the planner to see the follower')
    return node


def play(probe, expected: Session, steps: int, follower: Follower) -> None:
    """The cheapest report `steps` times, each answered before the next."""
    for _ in range(steps):
        if expected.planner.solved:
            break
        item, _ = cheapest(expected.planner.feasible())
        payload = json.dumps({'name': item.name, 'graph': item.scope})
        event = probe.send_and_wait_event(item.kind, payload)
        assert event['accepted'], event
        expected.submit(item.kind, payload)
        revision = event['revision']
        follower.wait_for(lambda: follower.deltas and follower.deltas[-1]['revision']
                          >= revision, f'the delta of revision {revision}')


def assert_deltas_rebuild_documents(follower: Follower) -> None:
    """From the first document, the deltas in turn give every document the node sent
    since (a latched subscription of depth 1 may have skipped some of those: each one
    received is among the documents rebuilt), and the last. A publication's document and
    its delta travel on two topics: the delta of the last document may still be on its way,
    so that one is waited for."""
    def rebuilt_from(documents: list[dict], deltas: list[dict]) -> list[dict]:
        doc, rebuilt = documents[0], []
        for delta in deltas:
            doc = apply_delta(doc, delta)
            rebuilt.append(doc)
        return rebuilt

    follower.wait_for(lambda: rebuilt_from(follower.documents, follower.deltas)[-1:]
                      == follower.documents[-1:], 'the delta of the last ~/feasible')
    with follower.changed:
        documents, deltas = list(follower.documents), list(follower.deltas)
    rebuilt = rebuilt_from(documents, deltas)
    assert rebuilt[-1] == documents[-1]
    for received in documents[1:]:
        assert received in rebuilt, f'document of revision {received["revision"]}'


def test_deltas_rebuild_every_feasible_document_through_dds(ros):
    planner = ros.planner()
    watcher = follower(ros, planner)
    probe = ros.probe()
    expected = Session(load_graph(default_graph_path()))
    play(probe, expected, 4, watcher)
    assert probe.call('undo').success
    expected.undo()
    play(probe, expected, 30, watcher)                  # to the end: solved
    assert expected.planner.solved
    assert probe.call('reset').success
    expected.reset()
    play(probe, expected, 3, watcher)
    watcher.wait_for(lambda: watcher.deltas[-1]['revision'] == watcher.documents[-1]['revision']
                     and watcher.documents[-1]['feasible']
                     == as_json(feasible_document(expected.planner))['feasible'],
                     'the last state')
    assert watcher.deltas[0]['base_revision'] is None, \
        'a subscriber who came after the start gets every item first'
    assert all(d['base_revision'] is not None for d in watcher.deltas[1:])
    assert_deltas_rebuild_documents(watcher)


def test_no_picture_is_built_without_a_subscriber_and_a_late_one_gets_the_latest(
        ros, monkeypatch):
    built: list[int] = []

    def counted(planner):
        built.append(planner.revision)
        return to_dot(planner)
    monkeypatch.setattr(state_out, 'to_dot', counted)
    planner = ros.planner(dot_period=0.0)
    watcher = follower(ros, planner)
    probe = ros.probe()       # the probe watches ~/graph_dot: take it away first
    probe.destroy_subscription(next(s for s in probe.subscriptions
                                    if s.topic_name == planner_topic(PLANNER, GRAPH_DOT)))
    watcher.wait_for(lambda: planner.count_subscribers(planner_topic(PLANNER, GRAPH_DOT))
                     == 0, 'no ~/graph_dot subscriber left')
    expected = Session(load_graph(default_graph_path()))
    play(probe, expected, 3, watcher)
    built_before = len(built)
    play(probe, expected, 3, watcher)
    assert len(built) == built_before, 'a picture was built for nobody'
    watcher.subscribe_dot()
    want = to_dot(expected.planner)
    watcher.wait_for(lambda: watcher.dots and watcher.dots[-1] == want,
                     'the latest picture for the late subscriber')
    watcher.unsubscribe_dot()
    watcher.wait_for(lambda: planner.count_subscribers(planner_topic(PLANNER, GRAPH_DOT))
                     == 0, 'the picture subscriber gone')
    taken = len(built)
    play(probe, expected, 2, watcher)
    assert len(built) == taken, 'pictures went on being built after the subscriber left'


def test_on_a_big_graph_progress_catches_up_without_another_report(ros, tmp_path):
    """A 300-leg table (2405 nodes and hyper-arcs): the plan is never computed on a
    report's way out. ~/feasible goes out at once with the last plan's progress, then again
    at the same revision with this state's (at most progress_period after the last plan);
    the deltas follow both."""
    top = write_table(str(tmp_path / 'big'), 300)
    planner = ros.planner(graph_file=top, progress_period=0.2)
    watcher = follower(ros, planner)
    probe = ros.probe()
    expected = Session(load_graph(top))
    at_start = {key: watcher.documents[-1][key] for key in ('progress', 'human_needed')}
    play(probe, expected, 1, watcher)
    revision = probe.events[-1]['revision']
    # The deltas hold every publication (~/feasible, depth 1, may keep only the later one).
    first = next(d for d in watcher.deltas if d['revision'] == revision)
    assert {key: first[key] for key in at_start} == at_start, 'the plan was waited for'
    want = as_json(feasible_document(expected.planner))
    assert first['progress'] != want['progress']
    watcher.wait_for(lambda: watcher.documents[-1] == want, 'the current plan\'s progress')
    for _ in range(3):
        play(probe, expected, 1, watcher)
    want = as_json(feasible_document(expected.planner))
    watcher.wait_for(lambda: watcher.documents[-1] == want, 'the current plan\'s progress')
    assert_deltas_rebuild_documents(watcher)


def test_with_progress_period_zero_every_document_of_a_big_graph_is_exact(ros, tmp_path):
    top = write_table(str(tmp_path / 'big'), 300)
    planner = ros.planner(graph_file=top, progress_period=0.0)
    watcher = follower(ros, planner)
    probe = ros.probe()
    expected = Session(load_graph(top))
    for _ in range(4):
        play(probe, expected, 1, watcher)
        revision = probe.events[-1]['revision']
        first = next(d for d in watcher.documents if d['revision'] == revision)
        want = as_json(feasible_document(expected.planner))
        assert first == dict(want, revision=revision), 'an earlier plan\'s progress'


@pytest.fixture
def processes(tmp_path) -> Iterator[Processes]:
    started = Processes(tmp_path)
    yield started
    started.close()


def test_the_node_process_switches_graph_with_what_it_loaded_frozen(processes, tmp_path):
    """As a user runs it, the node freezes the run it loaded out of the garbage collector;
    a graph switch collects the old run first, and the new one is served like the first."""
    domain, namespace = subprocess_domain(), unique_namespace('freeze')
    other = write_table(str(tmp_path / 'other'), 3)
    node = processes.start('planner_node', entry_point('planner_node') + [
        '--ros-args', '-r', f'__ns:={namespace}'], ros_environment(tmp_path, domain))
    with localhost_probe(domain, namespace) as probe:
        probe.wait_connected()
        assert probe.set_planner_parameter('graph_file', other).successful
        expected = Session(load_graph(other))

        def shows() -> bool:
            return probe.feasible is not None and without_revision(probe.feasible) \
                == without_revision(as_json(feasible_document(expected.planner)))
        probe.wait_for(shows, 'the new graph')
        for _ in range(3):
            item, _ = cheapest(expected.planner.feasible())
            payload = json.dumps({'name': item.name, 'graph': item.scope})
            assert probe.send_and_wait_event(item.kind, payload)['accepted']
            expected.submit(item.kind, payload)
        probe.wait_for(shows, 'the state after three reports')
    assert stop(node, signal.SIGINT) == 0, processes.stderr(node)
    assert 'Traceback' not in processes.stderr(node)


def without_revision(doc: dict) -> dict:
    return {key: value for key, value in doc.items() if key != 'revision'}

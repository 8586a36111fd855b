"""~/graph and ~/graph_state through the node in this process, over real DDS.

~/graph is latched and published once per loaded graph: a subscriber that comes late gets
it, reports do not send it again, and a graph switch sends the new graph's. ~/graph_state
is latched too, follows every change, and goes out only while someone subscribes.
"""
from __future__ import annotations

import json
import threading
from typing import Callable

from rclpy.node import Node
from std_msgs.msg import String

from andor_planner.core.documents import dumps
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.graph_document import graph_document, graph_state_document
from andor_planner.core.planner import NODE
from andor_planner.core.session import Session
from andor_planner.ros.interface import GRAPH, GRAPH_STATE, LATCHED_QOS, planner_topic
from andor_planner.ros.share import default_graph_path

from ros_harness import ExpectedState, PLANNER, SOURCE, TIMEOUT

SEED = default_graph_path()


class GraphWatcher(Node):
    """Subscribes (latched, as the dashboard does) to ~/graph and ~/graph_state and keeps
    every message in order."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.changed = threading.Condition()
        self.graphs: list[dict] = []
        self.states: list[dict] = []
        for topic, kept in ((GRAPH, self.graphs), (GRAPH_STATE, self.states)):
            self.create_subscription(String, planner_topic(PLANNER, topic),
                                     lambda msg, kept=kept: self._add(kept, msg), LATCHED_QOS)

    def _add(self, kept: list, msg: String) -> None:
        with self.changed:
            kept.append(json.loads(msg.data))
            self.changed.notify_all()

    def wait_for(self, condition: Callable[[], bool], what: str) -> None:
        with self.changed:
            assert self.changed.wait_for(condition, TIMEOUT), f'timed out waiting for {what}'


def watcher(ros, name: str) -> GraphWatcher:
    node = GraphWatcher(name, context=ros.context)
    ros._nodes.append(ros.spinner.add(node))
    return node


def test_a_late_subscriber_gets_the_graph_once_and_a_switch_sends_the_new_one(ros, tmp_path):
    ros.planner()
    probe = ros.probe()           # the planner is up and has published its state
    expected = ExpectedState(Session(load_graph(SEED)))
    late = watcher(ros, 'late_graph_watcher')
    late.wait_for(lambda: late.graphs and late.states, 'the latched graph and graph_state')
    assert late.graphs == [json.loads(dumps(graph_document(expected.planner)))]
    assert late.graphs[0]['schema'] == 'andor_planner/graph/1'
    assert late.states[-1] == json.loads(dumps(graph_state_document(expected.planner)))

    # A report changes the state, not the structure.
    [outcome] = expected.session.submit(NODE, 'Plate_initialPose')
    assert probe.send_and_wait_event(NODE, 'Plate_initialPose') == expected.event(
        outcome, SOURCE[NODE])
    late.wait_for(lambda: late.states[-1]['revision'] == expected.planner.revision,
                  'the graph_state of the report')
    assert late.states[-1] == json.loads(dumps(graph_state_document(expected.planner)))
    assert late.states[-1]['nodes'][0] == 's'            # Plate_initialPose: solved
    assert len(late.graphs) == 1

    # A graph switch: the new graph's structure, latched for whoever comes next.
    table = write_table(str(tmp_path / 'table'), 3, hierarchical=True)
    result = probe.set_planner_parameter('graph_file', table)
    assert result.successful, result.reason
    late.wait_for(lambda: len(late.graphs) == 2, 'the switched graph')
    switched = load_graph(table)
    assert late.graphs[1]['content_hash'] == switched.content_hash != \
        late.graphs[0]['content_hash']
    assert [i['scope'] for i in late.graphs[1]['instances']] == [
        i.scope for i in switched.instances]
    late.wait_for(lambda: late.states[-1]['content_hash'] == switched.content_hash,
                  'the switched graph_state')
    later = watcher(ros, 'later_graph_watcher')
    later.wait_for(lambda: later.graphs and later.states, 'the latched switched graph')
    assert later.graphs == late.graphs[1:]
    assert later.states[-1]['content_hash'] == switched.content_hash


def test_a_reset_keeps_the_structure_and_sends_the_state(ros):
    ros.planner()
    probe = ros.probe()
    seen = watcher(ros, 'reset_graph_watcher')
    seen.wait_for(lambda: seen.graphs and seen.states, 'the latched graph and graph_state')
    assert probe.send_and_wait_event(NODE, 'Plate_initialPose')['accepted']
    seen.wait_for(lambda: seen.states[-1]['nodes'][0] == 's', 'the report in graph_state')
    assert probe.call('reset').success
    seen.wait_for(lambda: seen.states[-1]['nodes'][0] == 'f', 'the reset in graph_state')
    assert len(seen.graphs) == 1

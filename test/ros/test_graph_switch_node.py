"""Run-time graph switches through the node in this process: nothing blocks, nothing leaks.

A switch loads on a thread of its own. To know for certain that the node answers *while*
a graph loads, the node's own loader is held at the start of a switch's load until the
test lets it go (a large graph takes seconds, but "seconds" is no certainty on a shared
machine); the loading itself is the real one. The rest uses the node as it comes.
"""
from __future__ import annotations

import json
import os
import threading

import pytest
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import NODE
from andor_planner.core.session import Session
from andor_planner.ros.parameters import load_task_graph, LoadedGraph, PlannerConfigError
from andor_planner.ros.planner_node import PlannerNode
from andor_planner.ros.share import default_graph_path

from reliability_harness import add_to, LogRecorder
from ros_harness import (assert_probe_matches, diagnostic_values, ExpectedState, Probe,
                         SOURCE, TIMEOUT)

SEED = default_graph_path()
#: Words of the files below that must never reach a reply, an event or the log.
SECRETS = ('hunter2', 'AKIAIOSFODNN7EXAMPLE', 'MIIEvQIBADANBgkqhkiG9w0BAQEFAASC',
           'postgres://admin')
NOT_GRAPHS = {
    'service.env': 'DB_PASSWORD=hunter2\nAWS_KEY=AKIAIOSFODNN7EXAMPLE\n'
                   'DATABASE_URL=postgres://admin:hunter2@db/prod\n',
    'key.pem': '-----BEGIN PRIVATE KEY-----\nMIIEvQIBADANBgkqhkiG9w0BAQEFAASC\n'
               'hunter2hunter2\n-----END PRIVATE KEY-----\n',
    'pem_headerless.txt': 'MIIEvQIBADANBgkqhkiG9w0BAQEFAASC hunter2 AKIAIOSFODNN7EXAMPLE\n',
}


class HeldLoader:
    """The node's graph loader, held at the start of loading `held` until `release`."""

    def __init__(self, held: str):
        self.held = held
        self.loading = threading.Event()
        self.release = threading.Event()

    def __call__(self, value: str, allow_outside: bool) -> LoadedGraph:
        if value == self.held:
            self.loading.set()
            assert self.release.wait(TIMEOUT), 'the test never let the load go on'
        return load_task_graph(value, allow_outside)


def events_of(probe: Probe, action: str, start: int = 0) -> list[dict]:
    return [e for e in probe.events[start:] if e['action'] == action]


def test_the_node_answers_on_the_old_graph_while_the_new_one_loads(ros, tmp_path):
    table = write_table(str(tmp_path / 'table'), 3, hierarchical=True)
    loader = HeldLoader(table)
    ros.planner(graph_loader=loader, diagnostics_period=0.1)
    probe = ros.probe()
    old = ExpectedState(Session(load_graph(SEED)))
    assert_probe_matches(probe, old, 'the initial state')

    changes = len(probe.parameter_changes)
    result = probe.set_planner_parameter('graph_file', table)
    assert result.successful, result.reason          # answered before the load is done
    assert loader.loading.wait(TIMEOUT)
    probe.wait_parameter('graph_file', table, after=changes)
    # While it loads: reports, services and diagnostics are answered, on the old graph.
    [outcome] = old.session.submit(NODE, 'Plate_initialPose')
    assert probe.send_and_wait_event(NODE, 'Plate_initialPose') == old.event(
        outcome, SOURCE[NODE])
    assert_probe_matches(probe, old, 'a report while the new graph loads')
    assert json.loads(probe.call('get_plan').message) == old.plan()
    undo = probe.call('undo')
    assert undo.success and json.loads(undo.message)['graph'] == 'TableAssembly'
    old.session.undo()
    probe.diagnostics = None
    probe.wait_for(lambda: probe.diagnostics is not None
                   and diagnostic_values(probe)['graph_loading'] == table,
                   '/diagnostics naming the graph that loads')
    assert diagnostic_values(probe)['graph_file'] == SEED
    # A second switch while one loads is refused at once, with the reason; nothing lost.
    other = write_table(str(tmp_path / 'other'), 2)
    second = probe.set_planner_parameter('graph_file', other)
    assert not second.successful and f'a switch to {table} is still loading' in \
        second.reason, second.reason
    assert not events_of(probe, 'graph_switched')

    loader.release.set()
    probe.wait_for(lambda: events_of(probe, 'graph_switched'), 'the graph_switched event')
    [switched] = events_of(probe, 'graph_switched')
    assert switched['name'] == table and switched['revision'] == old.planner.revision + 1
    new = ExpectedState(Session(load_graph(table), first_revision=old.planner.revision + 1))
    assert_probe_matches(probe, new, 'the new graph, from its start')
    assert probe.planner_parameter('graph_file') == table
    # Now the other switch may come.
    assert probe.set_planner_parameter('graph_file', other).successful
    probe.wait_for(lambda: len(events_of(probe, 'graph_switched')) == 2, 'the second switch')


def test_a_named_pipe_as_graph_file_is_refused_at_once(ros, tmp_path):
    ros.planner()
    probe = ros.probe()
    pipe = tmp_path / 'graph.fifo'
    os.mkfifo(pipe)
    result = probe.set_planner_parameter('graph_file', str(pipe))
    assert not result.successful
    assert 'named pipe (FIFO), not a regular file' in result.reason, result.reason
    assert SEED in result.reason       # which graph it keeps
    assert probe.planner_parameter('graph_file') == ''
    expected = ExpectedState(Session(load_graph(SEED)))
    [outcome] = expected.session.submit(NODE, 'Plate_initialPose')
    assert probe.send_and_wait_event(NODE, 'Plate_initialPose') == expected.event(
        outcome, SOURCE[NODE])
    # A pipe as a lower graph of the new graph: refused by the load, unopened.
    folder = tmp_path / 'piped'
    top = write_table(str(folder), 2, hierarchical=True)
    os.remove(folder / 'basic_connection.txt')
    os.mkfifo(folder / 'basic_connection.txt')
    assert probe.set_planner_parameter('graph_file', top).successful
    probe.wait_for(lambda: events_of(probe, 'graph_refused'), 'the graph_refused event')
    [refused] = events_of(probe, 'graph_refused')
    assert 'named pipe (FIFO)' in refused['reason'], refused
    assert refused['code'] == RejectionCode.GRAPH_ERROR
    assert_probe_matches(probe, expected, 'the old graph, with its progress')


def test_a_file_that_is_not_a_graph_leaks_nothing(ros, tmp_path):
    logs = add_to(ros, LogRecorder(context=ros.context))
    ros.planner()
    probe = ros.probe()
    replies, refusals = [], []
    for name, text in NOT_GRAPHS.items():
        path = tmp_path / name
        path.write_text(text)
        refused_before = len(events_of(probe, 'graph_refused'))
        changes = len(probe.parameter_changes)
        result = probe.set_planner_parameter('graph_file', str(path))
        replies.append(result.reason)
        assert result.successful, result.reason
        probe.wait_for(lambda: len(events_of(probe, 'graph_refused')) > refused_before,
                       f'graph_refused for {name}')
        refusal = events_of(probe, 'graph_refused')[-1]
        refusals.append(refusal)
        probe.wait_parameter('graph_file', '', after=changes)      # put back
    logs.wait_for('not loaded, keeping', Log.ERROR)
    said = replies + [json.dumps(r) for r in refusals] + [r.msg for r in logs.records]
    for secret in SECRETS:
        assert not any(secret in text for text in said), secret
    assert all('not an AND/OR graph file' in r['reason'] for r in refusals), refusals


def a_graph_with_its_lower_graph_outside(tmp_path) -> str:
    """A top graph in cell/ whose lower graph is ../shared/basic_connection."""
    write_table(str(tmp_path / 'shared'), 1, hierarchical=True)
    folder = tmp_path / 'cell'
    top = write_table(str(folder), 2, hierarchical=True)
    os.remove(folder / 'basic_connection.txt')
    text = (folder / 'TableAssembly_hierarchical.txt').read_text()
    (folder / 'TableAssembly_hierarchical.txt').write_text(
        text.replace(' basic_connection', ' ../shared/basic_connection'))
    return top


def test_a_switch_to_lower_graphs_outside_says_how_to_allow_them(ros, tmp_path):
    top = a_graph_with_its_lower_graph_outside(tmp_path)
    ros.planner()
    probe = ros.probe()
    assert probe.set_planner_parameter('graph_file', top).successful
    probe.wait_for(lambda: events_of(probe, 'graph_refused'), 'the graph_refused event')
    [refused] = events_of(probe, 'graph_refused')
    assert 'outside the top graph' in refused['reason'] and \
        'allow_lower_outside:=true' in refused['reason'], refused
    assert 'Leg_Plate_Connected' not in refused['reason']    # the outside file unread
    result = probe.set_planner_parameter('allow_lower_outside', True)
    assert not result.successful and 'read-only' in result.reason


def test_allow_lower_outside_lets_the_node_start_on_them(ros_context, ros, tmp_path):
    top = a_graph_with_its_lower_graph_outside(tmp_path)
    with pytest.raises(PlannerConfigError) as refused:
        PlannerNode(context=ros_context,
                    parameter_overrides=[Parameter('graph_file', value=top)])
    assert 'allow_lower_outside:=true' in str(refused.value)
    node = ros.planner(graph_file=top, allow_lower_outside=True)
    assert node.get_parameter('allow_lower_outside').value is True
    values = {kv.key: kv.value for kv in node.diagnostic_status().values}
    assert values['graph'] == 'TableAssembly' and values['graph_file'] == top

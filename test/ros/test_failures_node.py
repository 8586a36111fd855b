"""Failures and availability through real DDS: what an executor and a cell see.

A failure on ~/failed_hyperarcs moves the next action to the alternative; an unavailable
human moves the work away (or says dead end); both are journaled and survive SIGKILL.
"""
from __future__ import annotations

import json
import signal

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.items import HYPERARC, NODE
from andor_planner.core.session import Session
from andor_planner.ros.share import default_graph_path

from reliability_harness import localhost_ros, PlannerProcess, ros_environment, unique_namespace
from ros_harness import (assert_probe_matches, diagnostic_values, ExpectedState,
                         subprocess_domain)

SHIPPED = default_graph_path()
LEG1 = 'TableAssembly:h1:ConnectLegPlate'
START = [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'), (NODE, 'Leg2_initialPose'),
         (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]


def send(probe, expected: ExpectedState, kind: str, payload: str) -> dict:
    """Send one report, check the event is the core's answer, return it."""
    [outcome] = expected.session.submit(kind, payload)
    event = probe.send_and_wait_event(kind, payload)
    assert event == expected.event(outcome, {'node': 'solved_nodes',
                                             'hyperarc': 'solved_hyperarcs',
                                             'failed': 'failed_hyperarcs',
                                             'availability': 'agent_availability'}[kind])
    return event


def test_failures_move_the_next_action_and_an_absent_human_is_a_dead_end(ros):
    ros.planner(diagnostics_period=0.1)
    probe = ros.probe()
    expected = ExpectedState(Session(load_graph(SHIPPED)))
    for kind, name in START:
        assert send(probe, expected, kind, name)['accepted']
    assert_probe_matches(probe, expected, 'the first leg active')
    assert probe.next_action['robot'] == f'{LEG1}:h2'

    failed = send(probe, expected, 'failed', json.dumps(
        {'name': 'h2', 'graph': LEG1, 'agent': 'robot', 'reason': 'grasp slipped'}))
    assert failed['accepted'] and failed['action'] == 'failed' and failed['code'] is None
    assert_probe_matches(probe, expected, 'h2 failed')
    assert probe.next_action['robot'] == f'{LEG1}:h1'
    assert probe.feasible['blocked'] == [{'graph': LEG1, 'name': 'h2', 'agent': 'robot',
                                          'planned_agent': 'robot',
                                          'reason': 'grasp slipped', 'failures': 1}]
    probe.wait_for(lambda: probe.diagnostics is not None and 'h2' in diagnostic_values(
        probe).get('blocked_hyperarcs', ''), 'the blocked arc in /diagnostics')

    send(probe, expected, HYPERARC, json.dumps({'name': 'h1', 'graph': LEG1,
                                                'agent': 'robot'}))
    send(probe, expected, NODE, json.dumps({'name': 'Leg_middlePose', 'graph': LEG1}))
    send(probe, expected, 'failed', json.dumps({'name': 'h3', 'graph': LEG1}))
    assert_probe_matches(probe, expected, 'h3 failed too')
    assert probe.next_action == {'robot': '', 'human': f'{LEG1}:h4_human'}

    # A failure of something not offered is refused with its code, and changes nothing.
    again = send(probe, expected, 'failed', json.dumps({'name': 'h3', 'graph': LEG1}))
    assert not again['accepted'] and again['code'] == 'blocked'

    away = send(probe, expected, 'availability',
                json.dumps({'agent': 'human', 'available': False, 'reason': 'on a call'}))
    assert away['accepted'] and away['action'] == 'availability'
    assert_probe_matches(probe, expected, 'the human away')
    assert probe.next_action['human'] == ''
    assert probe.feasible['dead_end'] is True
    assert 'h4_human is for human, who is unavailable (on a call)' in \
        probe.feasible['dead_end_reason']
    assert probe.feasible['agents']['human'] == {'available': False, 'reason': 'on a call'}
    plan = json.loads(probe.call('get_plan').message)
    assert plan['dead_end'] is True and plan['agents']['human']['available'] is False
    probe.wait_for(lambda: 'human (on a call)' in diagnostic_values(probe).get(
        'unavailable_agents', ''), 'the absent human in /diagnostics')

    send(probe, expected, 'availability', json.dumps({'agent': 'human', 'available': True}))
    assert_probe_matches(probe, expected, 'the human back')
    assert probe.next_action['human'] == f'{LEG1}:h4_human'
    bad = send(probe, expected, 'availability',
               json.dumps({'agent': 'nobody', 'available': False}))
    assert not bad['accepted'] and bad['code'] == 'unknown_agent'
    undo = json.loads(probe.call('undo').message)       # takes back the failure of h3
    assert undo['accepted'] and undo['name'] == 'h3'
    expected.session.undo()
    assert_probe_matches(probe, expected, 'the failure of h3 taken back')
    assert probe.next_action['robot'] == f'{LEG1}:h3'


def test_failures_and_absences_survive_sigkill_and_restart(tmp_path):
    top = write_table(str(tmp_path / 'graph'), 2, hierarchical=True)
    journal = str(tmp_path / 'journal.jsonl')
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain)
    leg1 = 'TableAssembly:h1:ConnectLegPlate'
    node = PlannerProcess(tmp_path, env, unique_namespace('fail'),
                          {'graph_file': top, 'journal_file': journal})
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            expected = ExpectedState(Session(load_graph(top)))
            for item, _ in expected.planner.feasible():
                if item.kind == NODE and item.scope == 'TableAssembly':
                    send(probe, expected, NODE, item.name)
            for kind, name in [(HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
                assert send(probe, expected, kind, name)['accepted'], name
            arcs = [i for i, _ in expected.planner.feasible() if i.kind == HYPERARC]
            target = next(i for i in arcs if i.scope == leg1)
            assert send(probe, expected, 'failed', json.dumps(
                {'name': target.name, 'graph': target.scope, 'reason': 'jammed'}))['accepted']
            assert send(probe, expected, 'availability', json.dumps(
                {'agent': 'human', 'available': False}))['accepted']
            assert_probe_matches(probe, expected, 'before the kill')
            shown = probe.feasible
        node.kill()
        node.close()
        node = PlannerProcess(tmp_path, env, unique_namespace('fail'),
                              {'graph_file': top, 'journal_file': journal})
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            probe.wait_for(lambda: probe.feasible == shown, 'the state from before the kill')
            assert probe.feasible['blocked'][0]['reason'] == 'jammed'
            assert probe.feasible['agents']['human']['available'] is False
        assert 'resumed from the journal' in node.log()
        assert node.stop(signal.SIGTERM) == 0
    finally:
        node.close()

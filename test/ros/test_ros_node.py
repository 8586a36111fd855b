"""The planner node in this process, driven only through its topics, services and parameters.

Each test feeds a parallel core `Session` the same reports and asserts that what the node
publishes is exactly the core's answer: the node must add nothing and lose nothing.
"""
from __future__ import annotations

import json
import math
import os

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter

from andor_planner.core.agents import load_agents_file
from andor_planner.core.dot import to_dot
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import Item, NODE, HYPERARC, Planner
from andor_planner.ros.parameters import PlannerConfigError
from andor_planner.ros.planner_node import OFFERED_LOGGED, PlannerNode
from andor_planner.core.session import Session
from andor_planner.ros.share import default_graph_path

from reliability_harness import add_to, LogRecorder
from ros_harness import (assert_code, assert_probe_matches, diagnostic_values, ExpectedState,
                         Probe, SOURCE)

SEED = default_graph_path()


def cheapest(planner: Planner) -> Item:
    """The golden-trace client policy: least cost, nodes before arcs, then file order."""
    item, _ = min(planner.feasible(), key=lambda pair: math.inf if pair[1] is None
                  else pair[1])
    return item


def payload_for(planner: Planner, item: Item) -> str:
    """A bare name where it is unambiguous (as a user would type it), else a JSON object."""
    if planner.resolve(item.kind, item.name) == item.id:
        return item.name
    return json.dumps({'name': item.name, 'graph': item.scope})


def play_to_end(probe: Probe, expected: ExpectedState, first_as_list: bool = False
                ) -> int:
    """Report the cheapest item until solved, checking every latched output at each step;
    return the number of reports."""
    assert_probe_matches(probe, expected, 'the initial state')
    planner = expected.planner
    events_before = len(probe.events)
    expected_events = []
    reports = 0
    if first_as_list:
        # One message, several items: applied in order, one event each.
        payload = json.dumps([{'name': i.name, 'graph': i.scope}
                              for i, _ in planner.feasible() if i.kind == NODE])
        outcomes = expected.session.submit(NODE, payload)
        assert outcomes and all(o.accepted for o in outcomes)
        expected_events += [expected.event(o, SOURCE[NODE]) for o in outcomes]
        probe.send(NODE, payload)
        reports += len(outcomes)
        assert_probe_matches(probe, expected, f'after the list {payload}')
    while not planner.solved:
        assert reports < 200, 'the run does not end'
        item = cheapest(planner)
        payload = payload_for(planner, item)
        [outcome] = expected.session.submit(item.kind, payload)
        assert outcome.accepted, outcome.reason
        expected_events.append(expected.event(outcome, SOURCE[item.kind]))
        probe.send(item.kind, payload)
        reports += 1
        assert_probe_matches(probe, expected, f'after report {reports}: {item.kind} '
                                              f'{payload}')
    assert probe.feasible['solved'] is True
    probe.wait_for(lambda: len(probe.events) == events_before + len(expected_events),
                   'one event per report')
    assert probe.events[events_before:] == expected_events
    return reports


def expected_for(path: str, **options) -> ExpectedState:
    return ExpectedState(Session(load_graph(path), **options))


def assert_no_repeats(history: list[str]) -> None:
    """next_action is republished only when its value changes."""
    assert all(a != b for a, b in zip(history, history[1:])), history


# ----------------------------------------------------------------------------------------
def test_shipped_example_played_to_the_end_through_the_topics(ros):
    ros.planner(diagnostics_period=0.1)
    probe = ros.probe()
    expected = expected_for(SEED)
    scopes = {item.scope for item, _ in expected.planner.feasible()}
    assert scopes == {'TableAssembly'}

    reports = play_to_end(probe, expected, first_as_list=True)

    assert reports == 13   # 3 leaves, h0, the plate, 2 x (h2, lower root, leg), h3, root
    assert probe.feasible['remaining_cost'] == 0 and probe.feasible['progress']['fraction'] \
        == 1.0
    for agent, history in probe.next_action_history.items():
        assert_no_repeats(history)
    assert 'TableAssembly:h1:ConnectLegPlate:h2' in probe.next_action_history['robot']
    assert 'TableAssembly:h2:ConnectLegPlate:h2' in probe.next_action_history['robot']
    probe.wait_for(lambda: probe.dot == to_dot(expected.planner), 'the final graph_dot')

    def diagnostics_say_solved():
        if probe.diagnostics is None:
            return False
        values = {kv.key: kv.value for kv in probe.diagnostics.status[0].values}
        return values['solved'] == 'true' and values['accepted_reports'] == '13'
    probe.wait_for(diagnostics_say_solved, '/diagnostics saying solved')
    status = probe.diagnostics.status[0]
    assert status.name == 'andor_planner: task planner' and status.level == DiagnosticStatus.OK
    assert status.message == 'solved'


@pytest.mark.parametrize('lower_leaves, reports', [('auto', 4 * 2 + 5), ('report', 6 * 2 + 5)])
def test_generated_hierarchical_table_played_to_the_end(ros, tmp_path, lower_leaves,
                                                        reports):
    path = write_table(str(tmp_path), 2, hierarchical=True)
    ros.planner(graph_file=path, lower_leaves=lower_leaves)
    probe = ros.probe()
    expected = expected_for(path, lower_leaves=lower_leaves)

    assert play_to_end(probe, expected) == reports
    assert probe.feasible['graph'] == 'TableAssembly'


def advance_to_first_lower_graph(probe: Probe, expected: ExpectedState) -> None:
    """Seed example: solve the leaves, h0 and the plate: TableAssembly:h1:ConnectLegPlate
    is active, TableAssembly:h2:ConnectLegPlate is not."""
    for kind, name in [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'),
                       (NODE, 'Leg2_initialPose'), (HYPERARC, 'h0'),
                       (NODE, 'Plate_assemblyPose')]:
        [outcome] = expected.session.submit(kind, name)
        assert outcome.accepted
        # The two topics are not ordered with respect to each other: wait for each answer.
        assert probe.send_and_wait_event(kind, name) == expected.event(outcome, SOURCE[kind])
    assert_probe_matches(probe, expected, 'the first lower graph active')
    assert {i.scope for i, _ in expected.planner.feasible()} == {
        'TableAssembly:h1:ConnectLegPlate'}


REJECTIONS = [
    ('unknown', NODE, 'Table_Nowhere', RejectionCode.UNKNOWN_NAME),
    ('ambiguous', NODE, 'Leg_middlePose', RejectionCode.AMBIGUOUS),
    ('not yet feasible', HYPERARC, 'h3', RejectionCode.NOT_FEASIBLE),
    ('inactive lower instance', HYPERARC,
     '{"name": "h2", "graph": "TableAssembly:h2:ConnectLegPlate"}',
     RejectionCode.INACTIVE_INSTANCE),
    ('malformed JSON', HYPERARC, '{"name": "h2", "graph": ', RejectionCode.MALFORMED),
    ('empty string', NODE, '', RejectionCode.MALFORMED),
    ('already solved and consumed', NODE, 'Plate_initialPose', RejectionCode.CONSUMED),
    ('arc on the nodes topic', NODE, 'h0', RejectionCode.WRONG_KIND),
    ('one bad item spoils the list', NODE, '[{"name": "Leg1_initialPose"}, 5]',
     RejectionCode.MALFORMED),
    ('unknown agent', HYPERARC, '{"name": "h2", "agent": "nobody"}',
     RejectionCode.UNKNOWN_AGENT),
]


def test_every_rejection_is_an_event_and_changes_nothing(ros):
    ros.planner(diagnostics_period=0.1)
    probe = ros.probe()
    expected = expected_for(SEED)
    advance_to_first_lower_graph(probe, expected)
    plan_before = expected.plan()
    feasible_messages = probe.feasible_count

    for case, kind, payload, code in REJECTIONS:
        [outcome] = expected.session.submit(kind, payload)
        assert not outcome.accepted, case
        event = probe.send_and_wait_event(kind, payload)
        assert event == expected.event(outcome, SOURCE[kind]), case
        assert event['accepted'] is False and event['reason'], case
        assert event['schema'] == 'andor_planner/event/2'
        assert_code(event, code)
        # get_plan is answered after the report was handled: the state did not move.
        assert json.loads(probe.call('get_plan').message) == plan_before, case
        assert probe.feasible_count == feasible_messages, f'{case}: feasible republished'
        assert_probe_matches(probe, expected, case)

    def rejected_count():
        if probe.diagnostics is None:
            return None
        values = {kv.key: kv.value for kv in probe.diagnostics.status[0].values}
        return values['rejected_reports']
    probe.wait_for(lambda: rejected_count() == str(len(REJECTIONS)),
                   f'/diagnostics counting {len(REJECTIONS)} rejections')
    # ... and the run goes on as if nothing had happened.
    [outcome] = expected.session.submit(HYPERARC, 'h2')
    assert outcome.accepted
    probe.send(HYPERARC, 'h2')
    assert_probe_matches(probe, expected, 'h2 after the rejections')


def test_get_plan_undo_and_reset_services(ros):
    ros.planner()
    probe = ros.probe()
    expected = expected_for(SEED)
    assert json.loads(probe.call('get_plan').message) == expected.plan()

    response = probe.call('undo')
    outcome = expected.session.undo()
    assert not response.success and json.loads(response.message) == \
        expected.event(outcome, 'undo')

    advance_to_first_lower_graph(probe, expected)
    response = probe.call('get_plan')
    assert response.success
    plan = json.loads(response.message)
    assert plan == expected.plan() and plan['schema'] == 'andor_planner/plan/1'
    assert plan['steps'][0]['graph'] == 'TableAssembly:h1:ConnectLegPlate'

    response = probe.call('undo')
    outcome = expected.session.undo()
    assert response.success and outcome.accepted
    assert json.loads(response.message) == expected.event(outcome, 'undo')
    assert_probe_matches(probe, expected, 'after undo')
    assert probe.feasible['feasible'][0]['name'] == 'Plate_assemblyPose'

    response = probe.call('reset')
    outcome = expected.session.reset()
    assert response.success
    assert json.loads(response.message) == expected.event(outcome, 'reset')
    assert_probe_matches(probe, expected, 'after reset')
    initial = expected_for(SEED).feasible()
    assert probe.feasible['revision'] > plan['revision']   # never goes back, even on reset
    assert probe.feasible == dict(initial, revision=probe.feasible['revision'])
    actions = ['undo', NODE, NODE, NODE, HYPERARC, NODE, 'undo', 'reset']
    probe.wait_for(lambda: len(probe.events) == len(actions), 'the events of the services')
    assert [e['action'] for e in probe.events] == actions


def test_a_late_subscriber_gets_the_current_state(ros):
    ros.planner()
    first = ros.probe()
    expected = expected_for(SEED)
    advance_to_first_lower_graph(first, expected)
    [outcome] = expected.session.submit(HYPERARC, 'h2')
    first.send(HYPERARC, 'h2')
    assert_probe_matches(first, expected, 'after h2')

    late = ros.probe()   # joins now: everything latched arrives without a new report
    assert_probe_matches(late, expected, 'the latched state, for a late joiner')
    late.wait_for(lambda: late.dot == to_dot(expected.planner), 'the latched graph_dot')
    assert late.dot.startswith('digraph')
    assert late.feasible_count == 1


def test_graph_file_change_at_run_time(ros, tmp_path):
    ros.planner()
    probe = ros.probe()
    expected = expected_for(SEED)
    advance_to_first_lower_graph(probe, expected)

    table = write_table(str(tmp_path / 'table'), 3, hierarchical=True)
    old_revision = expected.planner.revision
    events_before = len(probe.events)
    result = probe.set_planner_parameter('graph_file', table)
    assert result.successful, result.reason
    # From its start, at a revision above the old graph's: ordering by revision holds.
    switched = expected_for(table, first_revision=old_revision + 1)
    assert_probe_matches(probe, switched, 'the new graph, from its start')
    assert probe.feasible['revision'] == old_revision + 1
    assert probe.planner_parameter('graph_file') == table
    assert any(i['name'] == 'Plate_initPose' for i in probe.feasible['feasible'])
    probe.wait_for(lambda: len(probe.events) > events_before, 'the graph_switched event')
    [event] = probe.events[events_before:]
    assert event == {'schema': 'andor_planner/event/2', 'source': 'graph_file',
                     'accepted': True, 'code': None, 'action': 'graph_switched',
                     'name': table, 'graph': 'TableAssembly', 'agent': None,
                     'reason': event['reason'], 'effects': [], 'revision': old_revision + 1}
    assert table in event['reason']

    # A graph with errors: accepted for loading (it loads off the executor), then
    # refused on ~/events with the problems, and graph_file is put back.
    broken = tmp_path / 'broken.txt'
    broken.write_text('Broken 2 Root\nRoot 0\nLeaf x\nh1 1 Root 1 -\nLeaf\n')
    feasible_messages = probe.feasible_count
    changes = len(probe.parameter_changes)
    result = probe.set_planner_parameter('graph_file', str(broken))
    assert result.successful, result.reason
    probe.wait_for(lambda: len(probe.events) > events_before + 1, 'the graph_refused event')
    refused = probe.events[events_before + 1]
    assert (refused['action'], refused['accepted'], refused['code'], refused['name']) == (
        'graph_refused', False, 'graph_error', str(broken)), refused
    assert f'{broken}:3:6: error:' in refused['reason'], refused
    assert table in refused['reason']   # says which graph it keeps
    probe.wait_parameter('graph_file', table, after=changes)
    assert probe.planner_parameter('graph_file') == table
    assert json.loads(probe.call('get_plan').message) == switched.plan()
    assert probe.feasible_count == feasible_messages

    # The kept graph still takes reports.
    [outcome] = switched.session.submit(NODE, 'Plate_initPose')
    assert outcome.accepted
    assert probe.send_and_wait_event(NODE, 'Plate_initPose') == switched.event(
        outcome, SOURCE[NODE])
    assert [e['action'] for e in probe.events[events_before:]] == [
        'graph_switched', 'graph_refused', NODE]
    assert_probe_matches(probe, switched, 'a report after the refused change')

    # What cannot be a graph file at all is refused in the reply, and nothing changes.
    result = probe.set_planner_parameter('graph_file', str(tmp_path / 'missing.txt'))
    assert not result.successful and 'No such file' in result.reason, result.reason
    assert table in result.reason

    result = probe.set_planner_parameter('lower_leaves', 'report')
    assert not result.successful and 'read-only' in result.reason
    assert not probe.set_planner_parameter('diagnostics_period', 100.0).successful
    assert probe.set_planner_parameter('diagnostics_period', 0.5).successful


def test_next_action_topic_for_every_agent(ros, tmp_path):
    agents_file = tmp_path / 'agents.yaml'
    agents_file.write_text('agents: [robot, human, helper]\nassign:\n  h0: helper\n')
    ros.planner(agents_file=str(agents_file))
    probe = ros.probe(agents=('robot', 'human', 'helper'))
    expected = ExpectedState(Session(load_graph(SEED), load_agents_file(str(agents_file))))
    assert set(expected.next_actions()) == {'robot', 'human', 'helper'}
    assert_probe_matches(probe, expected, 'the initial state')
    assert probe.next_action == {'robot': '', 'human': '', 'helper': ''}

    for name in ('Plate_initialPose', 'Leg1_initialPose'):
        expected.session.submit(NODE, name)
        probe.send(NODE, name)
    assert_probe_matches(probe, expected, 'h0 feasible')
    assert probe.next_action == {'robot': '', 'human': '', 'helper': 'TableAssembly:h0'}
    assert probe.assignments['assignments']['helper']['name'] == 'h0'

    payload = json.dumps({'name': 'h0', 'graph': 'TableAssembly', 'agent': 'helper'})
    expected.session.submit(HYPERARC, payload)
    assert probe.send_and_wait_event(HYPERARC, payload)['agent'] == 'helper'
    assert_probe_matches(probe, expected, 'after the helper did h0')
    assert probe.next_action['helper'] == ''
    for history in probe.next_action_history.values():
        assert_no_repeats(history)


def test_a_broken_start_configuration_lists_every_problem(ros_context, tmp_path):
    broken = tmp_path / 'broken.txt'
    broken.write_text('Broken 2 Root\nRoot 0\nLeaf -1\nh1 1 Root 1 -\nNope\n')
    with pytest.raises(PlannerConfigError) as raised:
        PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('graph_file', value=str(broken)),
            Parameter('lower_leaves', value='sometimes'),
            Parameter('robot_agent', value='two words')])
    text = '\n'.join(raised.value.lines)
    assert f'{broken}:3:6: error:' in text
    assert f'{broken}:5:1: error:' in text
    assert "lower_leaves: 'sometimes'" in text
    assert "'two words'" in text


def test_shipped_files_are_found(ros):
    assert os.path.isfile(SEED) and SEED.endswith(os.path.join('graphs', 'TableAssembly.txt'))
    node = ros.planner()
    assert node.get_parameter('graph_file').value == ''
    assert node.get_name() == 'andor_planner'


def test_diagnostics_count_reports_since_the_node_started(ros, tmp_path):
    ros.planner(diagnostics_period=0.1)
    probe = ros.probe()
    expected = expected_for(SEED)
    advance_to_first_lower_graph(probe, expected)                  # 5 accepted
    assert probe.send_and_wait_event(NODE, 'Table_Nowhere')['accepted'] is False
    assert probe.call('undo').success and probe.call('reset').success
    assert probe.send_and_wait_event(NODE, 'Plate_initialPose')['accepted']
    table = write_table(str(tmp_path / 'table'), 2)
    assert probe.set_planner_parameter('graph_file', table).successful
    # Both graphs are called TableAssembly: wait for a state only the new one has.
    probe.wait_for(lambda: any(item['name'] == 'Plate_initPose'
                               for item in probe.feasible['feasible']),
                   'the switched graph offering Plate_initPose')
    assert probe.send_and_wait_event(NODE, 'Plate_initPose')['accepted']

    def counted():
        if probe.diagnostics is None:
            return None
        values = diagnostic_values(probe)
        return (values['accepted_reports'], values['accepted_reports_this_run'],
                values['rejected_reports'])
    # Neither undo, reset nor the switch takes a count back; this run is the new graph's.
    probe.wait_for(lambda: counted() == ('7', '1', '1'), '/diagnostics counting 7 reports')


def test_the_log_says_once_when_the_task_is_solved(ros):
    logs = add_to(ros, LogRecorder(context=ros.context))
    ros.planner()
    probe = ros.probe()
    play_to_end(probe, expected_for(SEED))
    line = logs.wait_for('task solved: TableAssembly', Log.INFO)
    assert '13 report(s) accepted' in line.msg
    # Later reports (answered, rejected) and publications say nothing more about it.
    assert probe.send_and_wait_event(NODE, 'Table_FinalPose')['accepted'] is False
    logs.wait_for("rejected 'Table_FinalPose'", Log.INFO)
    assert sum('task solved' in r.msg for r in logs.records) == 1


def test_the_start_up_log_lists_at_most_ten_offered_items(ros, tmp_path):
    logs = add_to(ros, LogRecorder(context=ros.context))
    ros.planner(graph_file=write_table(str(tmp_path / 'table'), 30))
    line = logs.wait_for('offered first:', Log.INFO)
    offered = line.msg.split('offered first: ')[1]
    # The plate and 30 legs are offered: the first ten are named, the rest counted.
    assert offered.count('node TableAssembly:') == OFFERED_LOGGED == 10
    assert 'node TableAssembly:Plate_initPose (cost ' in offered
    assert 'and 21 more; remaining cost' in offered, line.msg

"""andor_planner.client against real planner nodes over real DDS: each report gets its own
answer among the interleaved reports of two clients; the client says when the planner is
gone and when a new run replaced it. The matching itself is tested without DDS first."""
from __future__ import annotations

import os
import signal
import threading

import pytest
from rclpy.node import Node

from andor_planner.client import make_report, PlannerChange, PlannerClient, PlannerGone
from andor_planner.core.generate import write_table
from andor_planner.core.outcomes import RejectionCode

from reliability_harness import add_to, localhost_ros, PlannerProcess, ros_environment, \
    unique_namespace
from ros_harness import answer_of, answers_reach, PLANNER, subprocess_domain, TIMEOUT, wait_on


def event(**fields) -> dict:
    return {'source': 'solved_nodes', 'accepted': False, 'name': None, 'graph': None,
            'agent': None, **fields}


def test_a_report_matches_its_own_items_answer_only():
    plate = make_report('node', {'name': 'Plate', 'graph': 'TableAssembly'})
    assert plate.answered_by(event(name='Plate', graph='TableAssembly'))
    assert not plate.answered_by(event(name='Plate', graph='Other'))
    assert not plate.answered_by(event(name='Plate', source='solved_hyperarcs'))
    assert not plate.answered_by(event(name='Leg'))
    # A bare name, a JSON string and a list name their items; availability its agent.
    assert make_report('node', 'Plate').answered_by(event(name='Plate'))
    assert make_report('node', '"Plate"').answered_by(event(name='Plate'))
    both = make_report('node', [{'name': 'Plate'}, 'Leg'])
    assert both.answered_by(event(name='Leg')) and not both.answered_by(event(name='Top'))
    away = make_report('availability', {'agent': 'human', 'available': False})
    assert away.answered_by(event(source='agent_availability', name='human', agent='human'))
    # What the planner cannot read item by item is answered by whatever comes from its topic.
    assert make_report('node', '{not json').answered_by(event(name='{not json'))
    with pytest.raises(ValueError):
        make_report('solved', {'name': 'Plate'})


def _client(ros, name: str, **options) -> PlannerClient:
    node = Node(name, context=ros.context)
    client = PlannerClient(node, PLANNER, **options)
    add_to(ros, node)
    return client


def test_each_report_gets_its_own_answer_among_two_clients_reports(ros):
    ros.planner()
    probe = ros.probe()
    first, second = _client(ros, 'client_first'), _client(ros, 'client_second')
    probe.wait_for(lambda: first.matched('node') and second.matched('node')
                   and first.feasible is not None, 'both clients matched')
    seen = {id(first): [], id(second): []}
    for client in (first, second):
        client.on_event = seen[id(client)].append
    # Twenty refusals interleaved between the two on one topic, then one real leaf each.
    reports = [(client, f'absent_{tag}_{i}', client.report('node', f'absent_{tag}_{i}'))
               for i in range(10) for client, tag in ((first, 'a'), (second, 'b'))]
    leaves = [i for i in probe.feasible['feasible'] if i['kind'] == 'node']
    mine = first.report('node', {'name': leaves[0]['name'], 'graph': leaves[0]['graph']})
    theirs = second.report('node', {'name': leaves[1]['name'], 'graph': leaves[1]['graph']})
    for client, name, report in reports:
        answer = answer_of(report, lambda: 'no answer')
        assert answer['name'] == name and answer['code'] == RejectionCode.UNKNOWN_NAME, answer
    assert answer_of(mine, str)['name'] == leaves[0]['name']
    assert answer_of(theirs, str)['name'] == leaves[1]['name']
    assert answer_of(mine, str)['accepted'] and answer_of(theirs, str)['accepted']
    # Each client heard everyone's answers, not only its own: matching, not "the next one".
    probe.wait_for(lambda: all(len(events) >= 22 for events in seen.values()),
                   'every answer at both clients')
    # The same leaf again from the second client: refused, and the refusal is its answer.
    again = answer_of(second.report('node', {'name': leaves[0]['name'],
                                             'graph': leaves[0]['graph']}), str)
    assert not again['accepted'] and again['code'] == RejectionCode.ALREADY_SOLVED
    assert not first.pending() and not second.pending()


def test_the_client_says_when_the_planner_is_gone_and_when_a_new_run_replaced_it(tmp_path):
    env = ros_environment(tmp_path, subprocess_domain())
    namespace = unique_namespace('client')
    first = PlannerProcess(tmp_path, env, namespace, {})
    second = None
    changes: list[PlannerChange] = []
    changed = threading.Condition()
    with localhost_ros(int(env['ROS_DOMAIN_ID'])) as ros:
        try:
            node = Node('client_under_test', context=ros.context)
            client = PlannerClient(node, first.planner)

            def on_presence(change: PlannerChange) -> None:
                with changed:
                    changes.append(change)
                    changed.notify_all()
            client.on_presence = on_presence
            ros.add(node)

            def wait(condition, what: str, timeout: float = TIMEOUT) -> None:
                wait_on(changed, condition, what, timeout, lambda: f'changes {changes}')
            wait(lambda: changes and client.feasible is not None and client.matched('node'),
                 'the first planner')
            assert changes == [PlannerChange.APPEARED] and client.present and client.runs == 1
            # A report it can no longer answer (stopped, then killed): it ends PlannerGone.
            os.kill(first.process.pid, signal.SIGSTOP)
            report = client.report('node', 'Plate_initialPose')
            first.kill()
            # A SIGKILLed participant is dropped after its DDS lease (about 20 s).
            wait(lambda: PlannerChange.GONE in changes, 'the planner gone', 3 * TIMEOUT)
            assert not client.present
            assert isinstance(report.future.exception(timeout=5), PlannerGone)
            # A new run of the planner under the same name.
            second = PlannerProcess(tmp_path, env, namespace, {}, name='planner_node_2')
            wait(lambda: PlannerChange.REPLACED in changes, 'the new run')
            assert changes == [PlannerChange.APPEARED, PlannerChange.GONE,
                               PlannerChange.REPLACED]
            assert client.present and client.runs == 2
            wait(lambda: client.matched('node'), 'the new run matched')
            answers_reach(client)
            leaf = next(i for i in client.feasible['feasible'] if i['kind'] == 'node')
            answer = answer_of(client.report('node', {'name': leaf['name'],
                                                      'graph': leaf['graph']}), str)
            assert answer['accepted'], answer
        finally:
            first.close()
            if second is not None:
                second.close()


def test_with_deltas_the_client_keeps_feasible_up_to_date_from_the_deltas(ros, tmp_path):
    top = write_table(str(tmp_path / 'graph'), 6, hierarchical=True)
    ros.planner(graph_file=top)
    probe = ros.probe()
    follower = _client(ros, 'delta_client', deltas=True)
    probe.wait_for(lambda: follower.feasible is not None and follower.matched('node'),
                   'the delta client')
    for step in range(8):
        offered = probe.feasible['feasible']
        item = min(offered, key=lambda i: (i['cost'] is None, i['cost'] or 0,
                                           i['kind'] != 'node'))
        payload = {'name': item['name'], 'graph': item['graph']}
        if item['kind'] == 'hyperarc':
            payload['agent'] = item['agent']
        answer = answer_of(follower.report(item['kind'], payload), str)
        assert answer['accepted'], answer
        probe.wait_for(lambda: probe.feasible['revision'] >= answer['revision']
                       and follower.feasible['revision'] >= answer['revision'],
                       f'revision {answer["revision"]} at both')
        # Rebuilt from the deltas alone: the whole document is no longer read.
        assert follower._feasible_sub is None, f'step {step}'
        assert follower.feasible == probe.feasible, f'step {step}'

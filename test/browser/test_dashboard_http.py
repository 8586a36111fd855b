"""The dashboard's HTTP API against a real planner (no browser): what a script sees.

A planner and a dashboard run as processes the way a user starts them; a watcher node in
this process sees what the planner publishes. Every bad request gets a clear error and
changes nothing.
"""
from __future__ import annotations

import json
import os
import sys
from typing import Optional
import urllib.error

import pytest

from andor_planner.web.server import is_loopback, MAX_BODY_BYTES, server_token

from dashboard_harness import entry_point, get_json, post_json, TIMEOUT, wait_until

LEG1 = 'TableAssembly:h1:ConnectLegPlate'


def test_api_state_holds_the_planners_latest_documents(cell):
    cell.started()
    state = cell.state()
    assert state['planner'] == cell.planner_name and state['connected'] is True
    assert state['feasible'] == cell.watcher.feasible
    assert state['assignments'] == cell.watcher.assignments
    # The plan of the same revision, fetched from ~/get_plan.
    state = wait_until(lambda: (lambda s: s if s['plan'] else None)(cell.state()), 'a plan')
    assert state['plan']['schema'] == 'andor_planner/plan/1'
    assert state['plan']['revision'] == state['feasible']['revision']
    assert state['plan']['remaining_cost'] == 4 and len(state['plan']['steps']) == 13
    # The picture comes after the state: ~/graph_state once the dashboard subscribed, then
    # its layout (503 until then, saying so).
    picture = wait_until(lambda: picture_if_drawn(cell.url), 'the picture')
    assert picture['layout'] in ('graphviz', 'structured')
    assert picture['items'] == 29      # 15 nodes and 14 hyper-arcs in three instances


def picture_if_drawn(url: str) -> Optional[dict]:
    """GET /api/picture, or None while the dashboard has no picture yet (503)."""
    try:
        return get_json(url + 'api/picture')
    except urllib.error.HTTPError as err:
        if err.code != 503:
            raise
        assert 'no picture yet' in json.loads(err.read())['error']
        return None


def test_a_report_is_answered_with_the_planners_event(cell):
    cell.started()
    status, answer = post_json(cell.url + 'api/report',
                               {'kind': 'node', 'name': 'Plate_initialPose'})
    assert status == 200, answer
    event = answer['event']
    assert event['accepted'] is True and event['source'] == 'solved_nodes'
    assert event['name'] == 'Plate_initialPose' and event['graph'] == 'TableAssembly'
    cell.watcher.wait_for(lambda: cell.watcher.feasible['revision'] == event['revision'],
                          'the planner to move on')
    assert not any(i['name'] == 'Plate_initialPose' for i in cell.watcher.feasible['feasible'])
    state = cell.wait_dashboard_sees(event['revision'])
    assert state['feasible'] == cell.watcher.feasible
    assert state['events'][-1]['name'] == 'Plate_initialPose'

    # The planner's refusal comes back with its reason; HTTP 409 says "not accepted".
    status, answer = post_json(cell.url + 'api/report',
                               {'kind': 'hyperarc', 'name': 'h3', 'agent': 'robot'})
    assert status == 409, answer
    assert answer['event']['accepted'] is False
    assert 'not feasible yet' in answer['event']['reason']
    assert cell.watcher.feasible['revision'] == event['revision']


def test_undo_and_reset_go_through_the_planners_services(cell):
    cell.started()
    status, answer = post_json(cell.url + 'api/undo', {})
    assert status == 409 and answer['success'] is False, answer
    assert 'nothing to undo' in answer['event']['reason']
    first = cell.watcher.feasible
    for name in ('Plate_initialPose', 'Leg1_initialPose'):
        assert cell.watcher.report('node', name)['accepted']
    status, answer = post_json(cell.url + 'api/undo', b'', content_type='')
    assert status == 200 and answer['success'] is True, answer
    assert answer['event']['action'] == 'undo'
    cell.watcher.wait_for(lambda: cell.watcher.feasible['revision'] ==
                          answer['event']['revision'], 'the undo')
    offered = {i['name'] for i in cell.watcher.feasible['feasible']}
    assert 'Leg1_initialPose' in offered and 'Plate_initialPose' not in offered
    status, answer = post_json(cell.url + 'api/reset', {})
    assert status == 200 and answer['event']['action'] == 'reset', answer
    cell.watcher.wait_for(lambda: cell.watcher.feasible['revision'] ==
                          answer['event']['revision'], 'the reset')
    assert cell.watcher.feasible['feasible'] == first['feasible']


@pytest.mark.parametrize('body, content_type, status, error', [
    (b'{"kind": "node", "name": "Plate_initialPose"', 'application/json', 400, 'not JSON'),
    (b'["Plate_initialPose"]', 'application/json', 400, 'must be a JSON object'),
    (b'{"kind": "state", "name": "x"}', 'application/json', 400, '"kind" must be one of'),
    (b'{"kind": "node"}', 'application/json', 400, '"name" must be a non-empty string'),
    (b'{"kind": "node", "name": "  "}', 'application/json', 400, 'non-empty string'),
    (b'{"kind": "node", "name": 7}', 'application/json', 400, 'non-empty string'),
    (b'{"kind": "node", "name": "a", "colour": "red"}', 'application/json', 400,
     'unknown key(s): colour'),
    (b'{"kind": "node", "name": "a", "reason": "r"}', 'application/json', 400,
     'with kind "failed" only'),
    (('{"kind": "node", "name": "%s"}' % ('x' * 600)).encode(), 'application/json', 400,
     'longer than 512'),
    (b'{"kind": "node", "name": "Plate_initialPose"}', 'text/plain', 415, 'application/json'),
    (b'{"kind": "node", "name": "%s"}' % (b'x' * (MAX_BODY_BYTES + 10)), 'application/json',
     413, f'body size {MAX_BODY_BYTES} exceeded'),
])
def test_bad_requests_get_a_clear_error_and_change_nothing(cell, body, content_type, status,
                                                           error):
    cell.started()
    before = cell.watcher.feasible
    events = len(cell.watcher.events)
    code, answer = post_json(cell.url + 'api/report', body, content_type=content_type)
    assert code == status, answer
    assert error in answer['error'], answer
    # Nothing reached the planner: no event, the same state.
    assert cell.state()['feasible'] == before and len(cell.watcher.events) == events


def test_a_request_from_another_web_site_is_refused(cell):
    cell.started()
    status, answer = post_json(cell.url + 'api/reset', {},
                               headers={'Origin': 'http://elsewhere.example'})
    assert status == 403 and 'not accepted' in answer['error'], answer
    status, answer = post_json(cell.url + 'api/undo', {}, headers={
        'Origin': cell.url.rstrip('/')})
    assert status == 409, answer      # its own page's origin: served (nothing to undo)


def test_with_a_token_every_change_needs_it(cell, tmp_path):
    # The token comes from a file only its owner reads (a token parameter is refused:
    # test_dashboard_guard.py).
    token_file = tmp_path / 'token'
    token_file.write_text('s3cret\n')
    token_file.chmod(0o600)
    cell.started(f'token_file:={token_file}')
    report = {'kind': 'node', 'name': 'Plate_initialPose'}
    for headers in ({}, {'Authorization': 'Bearer wrong'}, {'Authorization': 's3cret'}):
        status, answer = post_json(cell.url + 'api/report', report, headers=headers)
        assert status == 401 and 'needs its token' in answer['error'], answer
    assert not cell.watcher.events
    status, answer = post_json(cell.url + 'api/report', report,
                               headers={'Authorization': 'Bearer s3cret'})
    assert status == 200 and answer['event']['accepted'], answer
    assert cell.state()['token_required'] is True     # reading needs no token
    log = cell.log(cell.dashboard)
    assert f'changes need the token of token_file {token_file}' in log, log
    assert 's3cret' not in log, log


def test_off_loopback_a_token_is_always_required():
    assert is_loopback('127.0.0.1') and is_loopback('::1') and is_loopback('localhost')
    assert not is_loopback('0.0.0.0') and not is_loopback('192.168.1.20')
    assert not is_loopback('cell-pc.example.org')
    assert server_token('127.0.0.1', '') == ''
    assert server_token('127.0.0.1', 'given') == 'given'
    made = server_token('0.0.0.0', '')
    assert len(made) >= 16 and made != server_token('0.0.0.0', '')
    assert server_token('192.168.1.20', 'given') == 'given'


def test_without_a_planner_the_dashboard_says_so(cell):
    cell.start_dashboard()
    state = cell.state()
    assert state['connected'] is False and state['feasible'] is None
    status, answer = post_json(cell.url + 'api/report', {'kind': 'node', 'name': 'a'})
    assert status == 503 and 'no planner listens' in answer['error'], answer
    status, answer = post_json(cell.url + 'api/undo', {})
    assert status == 503 and 'is not offered' in answer['error'], answer
    # The planner comes up later: the dashboard follows it.
    cell.start_planner()
    cell.watch()
    cell.wait_dashboard_sees(cell.watcher.feasible['revision'])


def test_failure_reports_are_refused_where_the_planner_takes_none(cell):
    cell.started()
    if cell.watcher.takes_failures():
        pytest.skip('this planner takes failure reports; test_dashboard_pages covers them')
    wait_until(lambda: cell.state()['failures_supported'] is False, 'the watch')
    status, answer = post_json(cell.url + 'api/report',
                               {'kind': 'failed', 'name': 'h0', 'reason': 'no gripper'})
    assert status == 503 and 'does not take failure reports' in answer['error'], answer


def test_ros2_run_starts_the_dashboard_through_its_installed_wrapper(cell):
    wrapper = os.path.join(sys.prefix, 'lib', 'andor_planner', 'dashboard')
    if not os.access(wrapper, os.X_OK):
        pytest.skip(f'andor_planner is not installed into {sys.prefix} (no {wrapper}); '
                    'scripts/setup_venv.sh installs it')
    cell.start_planner()
    cell.start_dashboard(command=[wrapper])
    cell.watch()
    assert cell.wait_dashboard_sees(cell.watcher.feasible['revision'])['connected']
    cell.dashboard.terminate()
    assert cell.dashboard.wait(timeout=TIMEOUT) == 0
    assert 'Traceback' not in cell.log(cell.dashboard)


def test_a_port_in_use_stops_the_dashboard_with_a_message(cell):
    cell.start_dashboard()
    port = cell.url.rstrip('/').rsplit(':', 1)[1]
    second = cell.start_process('second', entry_point('dashboard') + [
        '--ros-args', '-p', f'port:={port}'])
    assert second.wait(timeout=TIMEOUT * 2) == 1
    log = cell.log(second)
    assert f'cannot serve on 127.0.0.1:{port}' in log and '-p port:=N' in log, log
    assert 'Traceback' not in log


@pytest.mark.parametrize('parameter, message', [
    ('layout:=pretty', 'layout must be one of auto, graphviz, structured'),
    ('port:=http', "expecting type 'INTEGER'"),
    ('port:=70000', 'out of range'),
    ('planner:=/no planner', "planner '/no planner' is not a node name"),
])
def test_a_bad_parameter_stops_the_dashboard_with_a_message(cell, parameter, message):
    bad = cell.start_process('bad', entry_point('dashboard') + ['--ros-args', '-p', parameter])
    assert bad.wait(timeout=TIMEOUT * 2) == 1
    log = cell.log(bad)
    assert message in log and 'not started' in log, log
    assert 'Traceback' not in log

"""The dashboard on a network: what a hostile client tries, through real sockets.

A planner and a dashboard run as processes, as in test_dashboard_http.py; the attacks come
over real TCP connections (http.client, raw sockets, aiohttp's WebSocket client), and the
planner's state and the dashboard's process (its memory, its file descriptors, its log
files) are looked at from outside.
"""
from __future__ import annotations

import asyncio
import contextlib
import http.client
import http.server
import json
import os
import re
import socket
import stat
import subprocess
import sys
import threading
import time
from typing import Iterator, Optional
import urllib.parse

import aiohttp
import pytest
from rcl_interfaces.srv import GetParameters, ListParameters
from std_msgs.msg import String

from andor_planner.core.reports import parse_report
from andor_planner.core.problems import ReportFormatError
from andor_planner.ros.interface import EVENTS, EVENTS_QOS
from andor_planner.web.guard import (HEADER_TIMEOUT, HostCheck, max_connections,
                                     QuietExceptions, SECURITY_HEADERS)
from andor_planner.web.server import SEND_TIMEOUT
from andor_planner.web.sizes import (bounded_state, MAX_EVENT_BYTES, MAX_STATE_BYTES,
                                     summarise_event)

from dashboard_harness import (Cell, chromium, entry_point, get_json, post_json, TIMEOUT,
                               wait_page_revision, wait_until)


_WS_TIMEOUT = aiohttp.ClientWSTimeout(ws_receive=None, ws_close=TIMEOUT)


def port_of(cell: Cell) -> int:
    return urllib.parse.urlsplit(cell.url).port


def request(cell: Cell, method: str, path: str, *, host: Optional[str] = None,
            body: Optional[bytes] = None, headers: Optional[dict] = None
            ) -> tuple[int, http.client.HTTPMessage, bytes]:
    """One HTTP request to the cell's dashboard with the Host header given (the
    connection always goes to 127.0.0.1); (status, headers, body)."""
    connection = http.client.HTTPConnection('127.0.0.1', port_of(cell), timeout=TIMEOUT)
    try:
        sent = {'Host': f'127.0.0.1:{port_of(cell)}' if host is None else host,
                **(headers or {})}
        if body is not None:
            sent.setdefault('Content-Type', 'application/json')
        connection.request(method, path, body=body, headers=sent)
        response = connection.getresponse()
        return response.status, response.headers, response.read()
    finally:
        connection.close()


def rss_kib(pid: int) -> int:
    with open(f'/proc/{pid}/status', encoding='ascii') as status:
        return next(int(line.split()[1]) for line in status if line.startswith('VmRSS:'))


def open_files(pid: int) -> int:
    return len(os.listdir(f'/proc/{pid}/fd'))


# ----------------------------------------------------------------------------------------
# 1. DNS rebinding: the Host header
def test_a_foreign_host_is_refused_on_every_request_and_changes_nothing(cell):
    cell.started()
    port = port_of(cell)
    events = len(cell.watcher.events)
    for method, path, body in (('GET', '/', None), ('GET', '/api/state', None),
                               ('GET', '/ws', None), ('POST', '/api/reset', b'{}'),
                               ('POST', '/api/report',
                                b'{"kind": "node", "name": "Plate_initialPose"}')):
        # The rebinding attack: the attacker's own name, its Origin matching.
        status, headers, answer = request(cell, method, path, host=f'evil.example:{port}',
                                          body=body,
                                          headers={'Origin': f'http://evil.example:{port}'})
        assert status == 421, (path, status, answer)
        assert headers['Content-Type'].startswith('application/json')
        assert 'allowed_hosts' in json.loads(answer)['error']
    for host in ('evil.example', f'127.0.0.1:{port + 1}', f'localhost.evil.example:{port}',
                 f'user@127.0.0.1:{port}', ''):
        assert request(cell, 'GET', '/api/state', host=host)[0] == 421, host
    # The loopback names, with the port, are this dashboard.
    for host in (f'127.0.0.1:{port}', f'localhost:{port}', f'[::1]:{port}',
                 f'LOCALHOST:{port}'):
        assert request(cell, 'GET', '/api/state', host=host)[0] == 200, host
    status, _, answer = request(cell, 'POST', '/api/undo', host=f'localhost:{port}',
                                body=b'{}', headers={'Origin': f'http://localhost:{port}'})
    assert status == 409 and 'nothing to undo' in answer.decode(), answer
    assert cell.state()['feasible'] == cell.watcher.feasible
    assert not any(event['accepted'] for event in cell.watcher.events[events:])


def test_allowed_hosts_names_more_hosts(cell):
    cell.started('allowed_hosts:=["cell-pc.example", "proxy.example:443"]')
    port = port_of(cell)
    assert request(cell, 'GET', '/api/state', host=f'cell-pc.example:{port}')[0] == 200
    assert request(cell, 'GET', '/api/state', host='proxy.example:443')[0] == 200
    assert request(cell, 'GET', '/api/state', host=f'proxy.example:{port}')[0] == 421
    assert request(cell, 'GET', '/api/state', host=f'other.example:{port}')[0] == 421
    # The planner was reported to through the allowed name, its Origin matching.
    status, _, answer = request(cell, 'POST', '/api/report', host=f'cell-pc.example:{port}',
                                body=b'{"kind": "node", "name": "Plate_initialPose"}',
                                headers={'Origin': f'http://cell-pc.example:{port}'})
    assert status == 200, answer


def test_bound_to_another_address_the_machines_own_names_and_addresses_work():
    # The check a dashboard bound to 0.0.0.0 makes, with this machine's real names and
    # addresses (binding one for real would open a port to the network).
    check = HostCheck('0.0.0.0', loopback=False)
    hostname = socket.gethostname()
    assert check.allows(f'{hostname}:8080', 8080)
    assert check.allows(f'{socket.getfqdn()}:8080', 8080)
    assert check.allows('127.0.0.1:8080', 8080) and check.allows('localhost:8080', 8080)
    for address in {info[4][0] for info in socket.getaddrinfo(hostname, None)
                    if info[0] == socket.AF_INET}:
        assert check.allows(f'{address}:8080', 8080), address
    assert not check.allows('192.0.2.1:8080', 8080)        # TEST-NET: not this machine's
    assert not check.allows('evil.example:8080', 8080)
    assert not check.allows(f'{hostname}:8081', 8080)
    bound = HostCheck('192.0.2.7', loopback=False, allowed=('cell-pc',))
    assert bound.allows('192.0.2.7:80', 80) and bound.allows('192.0.2.7', 80)
    assert bound.allows('cell-pc:80', 80) and not bound.allows('192.0.2.8:80', 80)


def test_a_bad_allowed_hosts_entry_stops_the_dashboard(cell):
    bad = cell.start_process('bad', entry_point('dashboard') + [
        '--ros-args', '-p', 'allowed_hosts:=["http://x/"]'])
    assert bad.wait(timeout=TIMEOUT * 2) == 1
    log = cell.log(bad)
    assert 'allowed_hosts' in log and 'not started' in log and 'Traceback' not in log, log


# ----------------------------------------------------------------------------------------
# 2. The WebSocket checks the Origin
async def _first_message(url: str, origin: Optional[str]) -> dict:
    headers = {'Origin': origin} if origin else {}
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url, headers=headers, timeout=_WS_TIMEOUT) as ws:
            return json.loads((await ws.receive(timeout=TIMEOUT)).data)


def test_the_websocket_refuses_another_sites_origin(cell):
    cell.started()
    ws_url = cell.url.replace('http://', 'ws://') + 'ws'
    for origin in ('http://evil.example', 'null', cell.url.rstrip('/') + '.evil.example'):
        try:
            asyncio.run(_first_message(ws_url, origin))
        except aiohttp.WSServerHandshakeError as err:
            assert err.status == 403, origin
        else:
            raise AssertionError(f'a WebSocket from {origin} was accepted')
    # Its own pages' origin, and no origin (not a browser): the state.
    for origin in (cell.url.rstrip('/'), None):
        assert asyncio.run(_first_message(ws_url, origin))['type'] == 'state'


# ----------------------------------------------------------------------------------------
# 3. No framing, no sniffing, a Content-Security-Policy the pages live with
def test_every_response_carries_the_security_headers(cell):
    cell.started()
    for method, path, body, status in (
            ('GET', '/', None, 200), ('GET', '/agent/robot', None, 200),
            ('GET', '/static/dashboard.js', None, 200), ('GET', '/api/state', None, 200),
            ('GET', '/nothing', None, 404), ('POST', '/api/report', b'[', 400)):
        code, headers, _ = request(cell, method, path, body=body)
        assert code == status, path
        for name, value in SECURITY_HEADERS.items():
            assert headers[name] == value, (path, name, headers[name])
    policy = SECURITY_HEADERS['Content-Security-Policy']
    assert "frame-ancestors 'none'" in policy and "script-src 'self'" in policy
    assert 'unsafe-inline' not in policy


def test_the_pages_work_under_their_policy_in_chromium(cell):
    cell.started()
    with chromium() as driver:
        for path in ('', 'agent/robot'):
            driver.get(cell.url + path)
            wait_page_revision(driver, cell.watcher.feasible['revision'])
        wait_until(lambda: driver.execute_script(
            "return document.getElementById('live').textContent;") == 'live', 'live')
        driver.get(cell.url)
        wait_until(lambda: driver.execute_script(
            "return document.getElementById('picture').dataset.layout;"), 'the picture')
        violations = [entry for entry in driver.get_log('browser')
                      if 'Content Security Policy' in entry['message']]
        assert not violations, violations
        # A page of another site (served here, on another port) cannot frame it.
        with _site_framing(cell.url + 'agent/robot') as framing:
            driver.get(framing)
            logs: list[str] = []
            wait_until(lambda: logs.extend(e['message'] for e in driver.get_log('browser'))
                       or any('frame-ancestors' in m or 'X-Frame-Options' in m for m in logs),
                       'Chromium to refuse the frame', timeout=15, poll=0.2)


@contextlib.contextmanager
def _site_framing(url: str) -> Iterator[str]:
    """Another web site: one page that frames `url`."""
    page = f'<!doctype html><iframe src="{url}"></iframe>'.encode()

    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:      # noqa: N802 - http.server's name
            self.send_response(200)
            self.send_header('Content-Type', 'text/html')
            self.send_header('Content-Length', str(len(page)))
            self.end_headers()
            self.wfile.write(page)

        def log_message(self, *args) -> None:
            pass

    site = http.server.ThreadingHTTPServer(('127.0.0.1', 0), Page)
    thread = threading.Thread(target=site.serve_forever, daemon=True)
    thread.start()
    try:
        yield f'http://127.0.0.1:{site.server_address[1]}/'
    finally:
        site.shutdown()
        site.server_close()


# ----------------------------------------------------------------------------------------
# 4. A WebSocket client that never reads
def _upgrade_and_never_read(port: int) -> socket.socket:
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(('127.0.0.1', port))
    sock.sendall((f'GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                  'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
                  'Sec-WebSocket-Version: 13\r\n\r\n').encode())
    return sock


def _closed_by_server(sock: socket.socket, timeout: float) -> bool:
    """Read what is buffered; True once the server has closed (EOF or reset)."""
    sock.settimeout(timeout)
    try:
        while sock.recv(1 << 16):
            pass
        return True
    except ConnectionResetError:
        return True
    except socket.timeout:
        return False


class _Reader(threading.Thread):
    """A page that reads: the latest revision each state push carried."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url = url
        self.revision = -1
        self.messages = 0
        self.stop = False

    def run(self) -> None:
        asyncio.run(self._read())

    async def _read(self) -> None:
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(self.url, timeout=_WS_TIMEOUT) as ws:
                while not self.stop:
                    try:
                        message = await ws.receive(timeout=0.5)
                    except asyncio.TimeoutError:
                        continue
                    if message.type != aiohttp.WSMsgType.TEXT:
                        return
                    self.messages += 1
                    doc = json.loads(message.data)
                    if doc['type'] == 'state' and doc['state']['feasible']:
                        self.revision = doc['state']['feasible']['revision']


def test_a_websocket_client_that_never_reads_is_dropped_and_memory_stays_bounded(cell):
    cell.started()
    pid = cell.dashboard.pid
    port = port_of(cell)
    reader = _Reader(cell.url.replace('http://', 'ws://') + 'ws')
    reader.start()
    wait_until(lambda: reader.revision >= 0, 'the reading client')
    slow = [_upgrade_and_never_read(port) for _ in range(5)]
    before = rss_kib(pid)
    peak = before
    # Changes, each pushed to every client: reports and their undos through the dashboard.
    started_at = time.monotonic()
    rounds = 0
    while 'took no message' not in cell.log(cell.dashboard):
        assert time.monotonic() - started_at < SEND_TIMEOUT + 60, 'no client was dropped'
        for body in ({'kind': 'node', 'name': 'Plate_initialPose'}, None):
            status, answer = post_json(cell.url + ('api/report' if body else 'api/undo'),
                                       body or {})
            assert status == 200, answer
        rounds += 1
        peak = max(peak, rss_kib(pid))
    dropped_after = time.monotonic() - started_at
    # A few more changes: the reader still follows, memory does not grow.
    for _ in range(20):
        post_json(cell.url + 'api/report', {'kind': 'node', 'name': 'Plate_initialPose'})
        post_json(cell.url + 'api/undo', {})
        peak = max(peak, rss_kib(pid))
    revision = cell.watcher.feasible['revision']
    wait_until(lambda: reader.revision >= revision, f'the reader at revision {revision}')
    reader.stop = True
    reader.join(timeout=TIMEOUT)
    closed = [_closed_by_server(sock, 5.0) for sock in slow]
    for sock in slow:
        sock.close()
    growth = (peak - before) / 1024
    print(f'\nnon-reading WebSocket clients: 5, {rounds} report/undo rounds; dropped after '
          f'{dropped_after:.1f} s; RSS {before / 1024:.0f} MiB before, peak '
          f'{peak / 1024:.0f} MiB (+{growth:.1f} MiB); the reader got {reader.messages} '
          'messages')
    assert all(closed), closed
    assert growth < 40, f'RSS grew by {growth:.0f} MiB'


# ----------------------------------------------------------------------------------------
# 5. Slow sockets: header timeout, connection limit
def test_slow_sockets_do_not_starve_a_normal_request(cell):
    cell.started()
    pid = cell.dashboard.pid
    port = port_of(cell)
    files_before = open_files(pid)
    # A POST whose body never comes, then a few hundred connections that send half a
    # header and wait (more than the dashboard serves at once).
    body_never = socket.create_connection(('127.0.0.1', port))
    body_never.sendall(f'POST /api/undo HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: '
                       'application/json\r\nContent-Length: 100\r\n\r\n{'.encode())
    slow = []
    for _ in range(max_connections() + 150):
        sock = socket.create_connection(('127.0.0.1', port))
        sock.sendall(f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Slow: '.encode())
        slow.append(sock)
    begun = time.monotonic()
    state = get_json(cell.url + 'api/state')
    answered_in = time.monotonic() - begun
    # Counted once the dashboard has answered a request made after them all: the loop has
    # then taken every connection made before (one over the limit is held only until the
    # loop closes it; counted mid-way, a loaded machine shows some of those too).
    files_during = open_files(pid)
    assert state['feasible'] == cell.watcher.feasible
    # Every slow connection is closed by the header timeout (or made room for another).
    begun = time.monotonic()
    closed = sum(_closed_by_server(sock, max(0.1, HEADER_TIMEOUT + 10
                                             - (time.monotonic() - begun)))
                 for sock in slow)
    closed_in = time.monotonic() - begun
    for sock in slow:
        sock.close()
    status_line = body_never.recv(1024).split(b'\r\n', 1)[0]
    body_never.close()
    files_after = wait_until(lambda: (lambda n: n if n <= files_before + 2 else None)(
        open_files(pid)), 'the connections to close')
    print(f'\n{len(slow)} slow sockets (limit {max_connections()}): GET /api/state answered '
          f'in {answered_in:.2f} s; the dashboard held {files_during} file descriptors '
          f'({files_before} before, {files_after} after); all closed within '
          f'{closed_in:.1f} s; a missing body: {status_line.decode()}')
    assert answered_in < 3.0
    assert files_during <= files_before + max_connections() + 8
    assert closed == len(slow)
    assert b' 408 ' in status_line
    log = cell.log(cell.dashboard)
    assert 'Traceback' not in log and len(log) < 20_000, log[-2000:]


def test_loop_errors_are_logged_once_a_minute_and_exhaustion_without_a_traceback():
    lines = []
    now = [0.0]
    handler = QuietExceptions(lines.append, clock=lambda: now[0])
    emfile = OSError(24, 'Too many open files')
    context = {'message': 'socket.accept() out of system resource', 'exception': emfile}
    for second in range(120):
        now[0] = float(second)
        handler(None, context)
    assert len(lines) == 2, lines
    assert 'Too many open files' in lines[0] and 'Traceback' not in lines[0]
    assert '59 more like it' in lines[1]
    # Another error (a bug): its first report with the traceback, the next without.
    try:
        raise ValueError('a bug')
    except ValueError as err:
        bug = {'message': 'Exception in callback', 'exception': err}
    lines.clear()
    for second in (200, 230, 261):
        now[0] = float(second)
        handler(None, bug)
    assert len(lines) == 2 and 'Traceback' in lines[0] and 'Traceback' not in lines[1], lines
    assert '1 more like it' in lines[1]


# ----------------------------------------------------------------------------------------
# 6. The token: never a parameter, never in a log
def _parameters_seen(cell: Cell) -> dict:
    """Every parameter of the dashboard node, as another node reads them over DDS."""
    node = cell.watcher
    base = f'{cell.namespace}/dashboard'
    lister = node.create_client(ListParameters, f'{base}/list_parameters')
    getter = node.create_client(GetParameters, f'{base}/get_parameters')
    try:
        assert lister.wait_for_service(timeout_sec=TIMEOUT)
        listed = lister.call_async(ListParameters.Request())
        wait_until(listed.done, 'list_parameters')
        names = list(listed.result().result.names)
        values = getter.call_async(GetParameters.Request(names=names))
        wait_until(values.done, 'get_parameters')
        return dict(zip(names, (str(v) for v in values.result().values)))
    finally:
        node.destroy_client(lister)
        node.destroy_client(getter)


def _logs_hold(folder, token: str) -> list[str]:
    found = []
    for root, _, files in os.walk(folder):
        for name in files:
            with open(os.path.join(root, name), 'rb') as stream:
                if token.encode() in stream.read():
                    found.append(name)
    return found


def test_a_token_file_of_mode_0600_is_taken_and_never_shown(cell, tmp_path):
    token = 'cell-token-7f3a9c2e41'
    path = tmp_path / 'dashboard.token'
    path.write_text(token + '\n')
    path.chmod(0o600)
    cell.started(f'token_file:={path}')
    report = {'kind': 'node', 'name': 'Plate_initialPose'}
    assert post_json(cell.url + 'api/report', report)[0] == 401
    status, answer = post_json(cell.url + 'api/report', report,
                               headers={'Authorization': f'Bearer {token}'})
    assert status == 200, answer
    parameters = _parameters_seen(cell)
    assert 'token_file' in parameters and 'token' not in parameters, parameters
    assert not any(token in value for value in parameters.values()), parameters
    assert token not in cell.log(cell.dashboard)
    assert not _logs_hold(tmp_path / 'ros_log', token)


def test_a_token_in_the_environment_is_taken_and_never_shown(cell):
    token = 'env-token-5b8d01aa'
    cell.env['ANDOR_DASHBOARD_TOKEN'] = token
    cell.started()
    status, answer = post_json(cell.url + 'api/undo', {},
                               headers={'Authorization': f'Bearer {token}'})
    assert status == 409, answer     # through (nothing to undo)
    assert post_json(cell.url + 'api/undo', {})[0] == 401
    assert not any(token in value for value in _parameters_seen(cell).values())
    assert token not in cell.log(cell.dashboard)
    assert not _logs_hold(cell.tmp_path / 'ros_log', token)


#: Run in a network namespace of its own (unshare -rn): a veth pair whose two ends are both
#: inside it gives the dashboard a non-loopback address that nothing outside can reach; the
#: dashboard binds to 0.0.0.0 there and is asked through that address.
_IN_NAMESPACE = r"""
import http.client, json, re, socket, subprocess, sys, time
for command in ('ip link add v0 type veth peer name v1', 'ip addr add 10.99.0.1/24 dev v0',
                'ip link set v0 up', 'ip link set v1 up', 'ip link set lo up'):
    subprocess.run(command.split(), check=True)
log = open(sys.argv[1], 'w+')
dashboard = subprocess.Popen(sys.argv[2:] + ['--ros-args', '-p', 'host:=0.0.0.0',
                                              '-p', 'port:=0'], stdout=log, stderr=log)
deadline = time.monotonic() + 60
while not (found := re.search(r'dashboard of \S+ on http://[^:]+:(\d+)/',
                              open(sys.argv[1]).read())):
    assert dashboard.poll() is None and time.monotonic() < deadline, open(sys.argv[1]).read()
    time.sleep(0.1)
port = int(found.group(1))
token = re.search(r'dashboard token \(shown once; not logged\): (\S+)',
                  open(sys.argv[1]).read()).group(1)

def status(host, method='GET', path='/api/state', headers=None):
    connection = http.client.HTTPConnection('10.99.0.1', port, timeout=30)
    connection.request(method, path, body=b'{}' if method == 'POST' else None,
                       headers={'Host': host, 'Content-Type': 'application/json',
                                **(headers or {})})
    return connection.getresponse().status

own = f'10.99.0.1:{port}'
result = {'token': token, 'hosts': {host: status(host) for host in (
    own, f'{socket.gethostname()}:{port}', f'localhost:{port}', f'evil.example:{port}',
    f'10.99.0.2:{port}')},
    'no_token': status(own, 'POST', '/api/undo'),
    'token_given': status(own, 'POST', '/api/undo', {'Authorization': f'Bearer {token}'})}
dashboard.terminate()
dashboard.wait(30)
print(json.dumps(result))
"""


def test_off_loopback_a_made_up_token_is_shown_once_and_the_machines_names_work(cell):
    if subprocess.run(['unshare', '-rn', 'ip', 'link', 'add', 'v0', 'type', 'veth', 'peer',
                       'name', 'v1'], capture_output=True).returncode != 0:
        missing_namespaces = 'unprivileged network namespaces (unshare -rn) with veth'
        sys.stderr.write(f'\n*** SKIPPED: {missing_namespaces} not available ***\n')
        pytest.skip(missing_namespaces)
    output = cell.tmp_path / 'dashboard.log'
    run = subprocess.run(['unshare', '-rn', sys.executable, '-c', _IN_NAMESPACE, str(output),
                          *entry_point('dashboard')], env=cell.env, capture_output=True,
                         text=True, timeout=TIMEOUT * 4)
    assert run.returncode == 0, run.stderr + output.read_text()
    result = json.loads(run.stdout.strip().splitlines()[-1])
    token, log = result['token'], output.read_text()
    port = int(re.search(r':(\d+)/ \(agents', log).group(1))
    assert result['hosts'] == {f'10.99.0.1:{port}': 200, f'{socket.gethostname()}:{port}': 200,
                               f'localhost:{port}': 200, f'evil.example:{port}': 421,
                               f'10.99.0.2:{port}': 421}, result
    assert (result['no_token'], result['token_given']) == (401, 503), result  # no planner
    # Shown once, on stderr, and in none of the ROS logger's lines (which also go to
    # /rosout and to the log files).
    assert len(token) >= 16 and log.count(token) == 2, log    # the token, the URL to open
    assert 'changes need the token shown on the terminal' in log
    assert not _logs_hold(cell.tmp_path / 'ros_log', token)


def test_a_token_parameter_or_a_readable_token_file_stops_the_dashboard(cell, tmp_path):
    shared = tmp_path / 'shared.token'
    shared.write_text('a-token-others-can-read')
    shared.chmod(0o644)
    for parameters, message in (
            (['token:=s3cret'], 'token_file:=FILE'),
            ([f'token_file:={shared}'], f'chmod 600 {shared}'),
            ([f'token_file:={tmp_path / "none"}'], 'No such file'),
    ):
        args = ['--ros-args']
        for parameter in parameters:
            args += ['-p', parameter]
        bad = cell.start_process('bad', entry_point('dashboard') + args)
        assert bad.wait(timeout=TIMEOUT * 2) == 1
        log = cell.log(bad)
        assert message in log and 'not started' in log and 'Traceback' not in log, log
        assert 's3cret' not in log.replace('token:=s3cret', '')
    assert stat.S_IMODE(shared.stat().st_mode) == 0o644     # left as it was


# ----------------------------------------------------------------------------------------
# 7. Events and state bounded in size
def test_a_huge_event_is_summarised_and_the_state_stays_bounded(cell):
    cell.started()
    # A huge event on the planner's ~/events, as one report on a huge graph makes.
    publisher = cell.watcher.create_publisher(
        String, f'{cell.planner_name}/{EVENTS}', EVENTS_QOS)
    wait_until(lambda: publisher.get_subscription_count() >= 2, 'the subscribers')
    effects = [{'kind': 'node', 'name': f'N{i}', 'graph': 'G' * 200} for i in range(5_000)]
    huge = {'schema': 'andor_planner/event/2', 'source': 'solved_nodes', 'accepted': False,
            'code': 'not_feasible', 'action': 'node', 'name': 'Huge_node',
            'graph': 'TableAssembly', 'agent': None, 'reason': 'because ' * 10_000,
            'effects': effects, 'revision': 999_999}
    publisher.publish(String(data=json.dumps(huge)))
    state = wait_until(lambda: (lambda s: s if s['events'] and s['events'][-1]['name'] ==
                                'Huge_node' else None)(cell.state()), 'the huge event')
    event = state['events'][-1]
    assert event['truncated'] is True and event['effects_count'] == 5_000
    kept = (event['action'], event['code'], event['accepted'])
    assert kept == ('node', 'not_feasible', False), event
    assert len(json.dumps(event)) <= MAX_EVENT_BYTES and len(event['reason']) <= 500
    # Many big events: the state stays within its bound.
    big = {**huge, 'effects': effects[:25], 'reason': 'r' * 400}   # just below the bound
    for i in range(150):
        publisher.publish(String(data=json.dumps({**big, 'name': f'Big_{i}'})))
    wait_until(lambda: cell.state()['events'][-1]['name'] == 'Big_149', 'the big events')
    status, headers, body = request(cell, 'GET', '/api/state')
    assert status == 200 and len(body) <= MAX_STATE_BYTES, len(body)
    print(f'\n/api/state with 100 kept events of ~{len(json.dumps(big)) // 1024} KiB each: '
          f'{len(body) // 1024} KiB')


def test_bounded_state_cuts_the_lists_until_it_fits():
    items = [{'kind': 'node', 'name': f'N{i}', 'graph': 'S' * 1000} for i in range(10_000)]
    state = {'feasible': {'revision': 3, 'feasible': items, 'blocked': items[:10]},
             'plan': {'steps': items}, 'events': [{'name': 'e'}] * 100, 'connected': True}
    text = bounded_state(state)
    doc = json.loads(text)
    assert len(text.encode()) <= MAX_STATE_BYTES
    assert doc['truncated']['feasible'] == 10_000 and doc['feasible']['revision'] == 3
    assert doc['connected'] is True
    small = {'feasible': {'feasible': items[:3]}, 'events': []}
    assert json.loads(bounded_state(small)) == small
    event = {'action': 'node', 'name': 'x', 'accepted': True}
    assert summarise_event(event) is event


# ----------------------------------------------------------------------------------------
# 8, 9. Malformed reports and deep JSON: 400 at once
def test_a_report_the_planner_would_refuse_as_malformed_is_answered_400_at_once(cell):
    cell.started()
    events = len(cell.watcher.events)
    for body in ({'kind': 'node', 'name': 'a b'},
                 {'kind': 'hyperarc', 'name': 'h0\u200b', 'agent': 'robot'},
                 {'kind': 'node', 'name': 'Plate_initialPose', 'graph': 'Table Assembly'}):
        begun = time.monotonic()
        status, answer = post_json(cell.url + 'api/report', body)
        took = time.monotonic() - begun
        assert status == 400 and answer['code'] == 'malformed', answer
        assert took < 1.0, took
    # The planner's own answer to the same report carries the same code and reason.
    planner = cell.watcher.report('node', 'a b')
    assert planner['code'] == 'malformed'
    status, answer = post_json(cell.url + 'api/report', {'kind': 'node', 'name': 'a b'})
    assert answer['error'] == planner['reason']
    try:
        parse_report(json.dumps({'name': 'a b'}))
    except ReportFormatError as err:
        assert f'malformed report: {err}' == planner['reason']
    assert len(cell.watcher.events) == events + 1       # the watcher's own report only


def test_deeply_nested_json_is_a_400_json_error(cell):
    cell.started()
    for body in (b'{"a":' * 100_000, b'[' * 100_000 + b']' * 100_000,
                 b'{"kind": "node", "name": "x", "graph": ' + b'[' * 40 + b']' * 40 + b'}'):
        status, headers, answer = request(cell, 'POST', '/api/report', body=body[:60_000])
        assert status == 400, answer[:200]
        assert headers['Content-Type'].startswith('application/json')
        assert 'nested' in json.loads(answer)['error'] or 'not JSON' in json.loads(
            answer)['error']
    assert 'Traceback' not in cell.log(cell.dashboard)

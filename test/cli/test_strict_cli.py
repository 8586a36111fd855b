"""Programs that say no to what they do not understand, as a user meets them: the planner
node, the dashboard, the example executor and the `andor` verbs as processes, over real DDS
on this machine (discovery LOCALHOST, a domain of this test process)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Optional

import pytest

from test_live_cli import Cell, PROCESS_LIMIT, ROOT, WAIT

pytestmark = pytest.mark.ros


@pytest.fixture
def cell(tmp_path):
    running = Cell(tmp_path)
    yield running
    running.close()


def program(name: str, *args: str, env: dict) -> subprocess.CompletedProcess:
    module = 'andor_planner.cli' if name == 'andor' else f'andor_planner.ros.{name}'
    return subprocess.run([sys.executable, '-m', module, *args], capture_output=True,
                          text=True, timeout=PROCESS_LIMIT, env=env, cwd=ROOT)


def send_bare(cell: Cell, topic: str, text: str) -> dict:
    """Send `text` as it is on the planner's `topic` (through the package's client, in a
    process of its own) and return the planner's answer."""
    script = ('import json, sys\n'
              'from andor_planner.client import BlockingClient\n'
              f'with BlockingClient({cell.node!r}, {WAIT}) as client:\n'
              f'    print(json.dumps(client.report({topic!r}, sys.argv[1])))\n')
    out = subprocess.run([sys.executable, '-c', script, text], capture_output=True,
                         text=True, timeout=PROCESS_LIMIT, env=cell.env, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


# --- 1. every name the planner prints is accepted back ---------------------------------
def test_the_names_the_planner_prints_are_accepted_back(cell):
    status = cell.andor('status', '--timeout', str(WAIT))
    assert '  node TableAssembly:Plate_initialPose  cost 4' in status.stdout
    # As `andor status` prints them, on the topics: a bare string, and "name" alone.
    answer = send_bare(cell, 'node', 'TableAssembly:Plate_initialPose')
    assert answer['accepted'] and answer['name'] == 'Plate_initialPose', answer
    assert answer['graph'] == 'TableAssembly'
    answer = send_bare(cell, 'node', '{"name": "TableAssembly:Leg1_initialPose"}')
    assert answer['accepted'], answer
    for name in ('TableAssembly:Leg2_initialPose',):
        out = cell.report('node', name)
        assert out.returncode == 0, out.stderr
    # next_action says TableAssembly:h0; `andor report` takes it as it is.
    watch = cell.andor('watch', '--once', '--lines', '--timeout', str(WAIT))
    assert 'robot: TableAssembly:h0 (cost 4)' in watch.stdout, watch.stdout
    out = cell.report('hyperarc', 'TableAssembly:h0', None, '--agent', 'robot')
    assert out.returncode == 0 and 'accepted hyperarc h0 in TableAssembly' in out.stdout, \
        out.stderr
    assert cell.report('node', 'TableAssembly:Plate_assemblyPose').returncode == 0
    out = cell.report('hyperarc', 'TableAssembly:h1:ConnectLegPlate:h2', None, '--json')
    assert out.returncode == 0, out.stderr
    event = json.loads(out.stdout)
    assert event['accepted'] and event['name'] == 'h2'
    assert event['graph'] == 'TableAssembly:h1:ConnectLegPlate'


def test_a_scoped_name_still_unknown_is_refused_with_the_nearest_names(cell):
    out = cell.report('hyperarc', 'TableAssembly:h1:ConnectLegPlat:h2')
    assert out.returncode == 1
    assert "unknown graph scope 'TableAssembly:h1:ConnectLegPlat'; did you mean " \
        "'TableAssembly:h1:ConnectLegPlate'" in out.stderr, out.stderr
    out = cell.report('hyperarc', 'TableAssembly:h7')
    assert out.returncode == 1
    assert "unknown hyper-arc 'h7' in graph TableAssembly; its hyper-arcs are h0, h1, h2, " \
        "h3" in out.stderr, out.stderr


# --- 2. unknown command-line arguments ----------------------------------------------------
def test_the_nodes_refuse_arguments_of_their_own_with_the_parameter_meant(tmp_path):
    env = Cell(tmp_path, start=False).env
    help_ = program('planner_node', '--help', env=env)
    assert help_.returncode == 0 and 'graph_file' in help_.stdout, help_.stderr
    assert help_.stdout.startswith('usage: planner_node')
    cases = [('planner_node', ['graphs/X.txt'], '-p graph_file:=graphs/X.txt'),
             ('planner_node', ['--graph', 'foo'], '-p graph_file:=foo'),
             ('planner_node', ['--lower-leaves=report'], '-p lower_leaves:=report'),
             ('dashboard', ['--port', '18152'], 'dashboard --ros-args -p port:=18152'),
             ('dashboard', ['extra', '--ros-args', '-p', 'port:=0'], '-p NAME:=VALUE')]
    for name, args, hint in cases:
        out = program(name, *args, env=env)
        assert out.returncode == 2, (name, args, out.stderr)
        assert 'not started: unknown argument(s)' in out.stderr and hint in out.stderr, \
            (name, args, out.stderr)
        assert 'Traceback' not in out.stderr and len(out.stderr.splitlines()) == 1
    out = program('example_executor', '--port', '18152', env=env)
    assert out.returncode == 2 and 'unrecognized arguments: --port 18152' in out.stderr
    dashboard = program('dashboard', '--help', env=env)
    assert dashboard.returncode == 0 and 'port' in dashboard.stdout


# --- 3. a bad ROS_DOMAIN_ID -----------------------------------------------------------
@pytest.mark.parametrize('domain', ['abc', '300', '-1'])
def test_a_bad_domain_id_is_one_line_and_exit_2_in_every_program(tmp_path, domain):
    env = dict(Cell(tmp_path, start=False).env, ROS_DOMAIN_ID=domain)
    for name, args in (('planner_node', []), ('dashboard', []), ('example_executor', []),
                       ('andor', ['status', '--timeout', '1']),
                       ('andor', ['report', 'node', 'x', '--timeout', '1']),
                       ('andor', ['watch', '--once', '--timeout', '1'])):
        out = program(name, *args, env=env)
        assert out.returncode == 2, (name, domain, out.stdout, out.stderr)
        lines = out.stderr.splitlines()
        assert len(lines) == 1 and f'ROS_DOMAIN_ID={domain!r} is not a ROS domain' in \
            lines[0], (name, out.stderr)


# --- 4. --node '' -----------------------------------------------------------------------
def test_an_empty_node_name_is_refused(tmp_path):
    nobody = Cell(tmp_path, start=False)
    for verb in (['status'], ['report', 'node', 'x'], ['watch', '--once'], ['undo']):
        out = nobody.andor(*verb, '--node', '', node=False)
        assert out.returncode == 2, (verb, out.stderr)
        assert "argument --node: names no planner" in out.stderr


# --- 6. terminal and log safety ---------------------------------------------------------
#: Names rich would read as markup: a closing tag nothing opened (MarkupError) and a style.
ODD_GRAPH = '''Odd[bold] 3 [reverse]m
[/bogus]n 0
mid 0
[reverse]m 0
h[red]0 1 mid 1 -
[/bogus]n
h1 1 [reverse]m 1 -
mid
'''
#: What a terminal would act on: blink red, carriage return, backspace, a title change.
EVIL = '\x1b[31;5mEVIL\r\b\x1b]0;PWNED\x07'
#: A reason as the planner keeps it (white space made one space), printed escaped.
EVIL_SHOWN = '\\x1b[31;5mEVIL \\x08\\x1b]0;PWNED\\x07'


def start_planner(cell: Cell, *parameters: str) -> None:
    """Start `cell`'s planner with ROS parameters of the test's own."""
    with open(cell.log, 'w', encoding='utf-8') as log:
        cell.process = subprocess.Popen(
            [sys.executable, '-m', 'andor_planner.ros.planner_node', '--ros-args',
             '-r', f'__ns:={cell.namespace}', *parameters], env=cell.env, stdout=log,
            stderr=subprocess.STDOUT, start_new_session=True)
    out = cell.andor('status', '--json', '--timeout', str(WAIT))
    assert out.returncode == 0, (out.stderr, cell.log.read_text())


@pytest.fixture
def odd_cell(tmp_path):
    graph = tmp_path / 'odd.txt'
    graph.write_text(ODD_GRAPH)
    running = Cell(tmp_path, start=False)
    start_planner(running, '-p', f'graph_file:={graph}')
    yield running
    running.close()


def watch_in_a_terminal(cell: Cell, *args: str, then=None,
                        until: bytes = b'') -> tuple[int, bytes]:
    """Run `andor watch ARGS` on a pseudo-terminal 200 columns wide; `then()` runs (on a
    thread: the terminal is read meanwhile) once the first picture is drawn; once it has
    returned and `until` is in the output, the watch gets Ctrl-C. Returns the exit code
    and every byte it wrote."""
    import fcntl
    import pty
    import select
    import signal
    import struct
    import termios
    import threading
    import time
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 60, 200, 0, 0))
    env = dict(cell.env, TERM='xterm-256color', COLUMNS='200', LINES='60')
    env.pop('NO_COLOR', None)
    process = subprocess.Popen(cell.command('watch', *args, '--node', cell.node, '--timeout',
                                            str(WAIT)), stdin=slave, stdout=slave,
                               stderr=slave, env=env, cwd=ROOT, start_new_session=True)
    os.close(slave)
    output, deadline = b'', time.monotonic() + PROCESS_LIMIT
    helper: Optional[threading.Thread] = None
    failures: list[BaseException] = []

    def run_then() -> None:
        try:
            then()
        except BaseException as err:  # noqa: B902 - reported by the caller's thread
            failures.append(err)
    interrupted = False
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:       # the child closed the terminal: it has ended
                    break
                if not chunk:
                    break
                output += chunk
            elif process.poll() is not None:
                break
            if then is not None and helper is None and b'revision' in output:
                helper = threading.Thread(target=run_then, daemon=True)
                helper.start()
            if helper is not None and not helper.is_alive() and not interrupted and (
                    failures or until in output):
                interrupted = True
                os.killpg(process.pid, signal.SIGINT)
        assert not failures, failures
        return process.wait(timeout=PROCESS_LIMIT), output
    finally:
        if process.poll() is None:
            process.kill()
        os.close(master)


def test_watch_draws_markup_in_names_as_text_on_a_terminal(odd_cell):
    code, output = watch_in_a_terminal(odd_cell, '--once')
    text = output.decode('utf-8', 'replace')
    assert code == 0, text
    assert 'MarkupError' not in text and 'Traceback' not in text, text
    assert 'Odd[bold]:[/bogus]n' in text and 'Odd[bold] at' in text, text


def test_control_characters_from_the_wire_never_reach_a_terminal_or_the_log(odd_cell):
    def send_evil() -> None:
        away = odd_cell.andor('availability', 'human', '--unavailable', '--reason', EVIL,
                              '--timeout', str(WAIT))
        assert away.returncode == 0, away.stderr
        assert EVIL_SHOWN in away.stdout and '\x1b' not in away.stdout, away.stdout
        send_bare(odd_cell, 'node', EVIL)    # refused whole: the event names its start

    # The rich panel on a terminal: the names, the events with EVIL in them, escaped.
    code, output = watch_in_a_terminal(odd_cell, then=send_evil,
                                       until=b'\\x1b[31;5mEVIL \\x08')
    assert code == 0, output
    assert EVIL.encode() not in output and b'\x1b]0;PWNED' not in output, output
    assert b'\\x1b[31;5mEVIL' in output, output
    # Line by line, and `andor status`: the reason is in the state (a dead end or not).
    lines = odd_cell.andor('watch', '--once', '--lines', '--timeout', str(WAIT))
    status = odd_cell.andor('status', '--timeout', str(WAIT))
    for out in (lines, status):
        assert out.returncode == 0, out.stderr
        assert '\x1b' not in out.stdout and '\r' not in out.stdout, out.stdout
    # The planner's own log lines quote names and reasons escaped.
    assert '\x1b[31;5m' not in odd_cell.log.read_text()


def test_status_and_watch_refuse_a_document_they_cannot_show_in_one_line(tmp_path):
    """A stand-in publishes a ~/feasible of another shape on the planner's topics."""
    cell = Cell(tmp_path, start=False)
    script = ('import json, sys, time\n'
              'import rclpy\n'
              'from std_msgs.msg import String\n'
              'from andor_planner.ros.interface import LATCHED_QOS\n'
              'rclpy.init()\n'
              f'node = rclpy.create_node("andor_planner", namespace={cell.namespace!r})\n'
              'doc = {"revision": 1, "graph": "X", "progress": [1, 2], "feasible": 3}\n'
              'for topic in ("~/feasible", "~/assignments"):\n'
              '    node.create_publisher(String, topic, LATCHED_QOS).publish(\n'
              '        String(data=json.dumps(dict(doc, assignments=[1]))))\n'
              'print("up", flush=True)\n'
              'rclpy.spin(node)\n')
    stand_in = subprocess.Popen([sys.executable, '-c', script], env=cell.env, cwd=ROOT,
                                stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert stand_in.stdout.readline() == 'up\n'
        for verb in (['status'], ['watch', '--once', '--lines']):
            out = cell.andor(*verb, '--timeout', str(WAIT))
            assert out.returncode == 1, (verb, out.stdout, out.stderr)
            assert out.stderr.startswith("andor: the planner's state is not a document "
                                         'this andor can show'), out.stderr
            assert len(out.stderr.splitlines()) == 1 and 'Traceback' not in out.stderr
    finally:
        stand_in.terminate()
        stand_in.wait(timeout=20)


# --- 5. one planner of a name on a domain ---------------------------------------------------
def test_a_second_planner_of_the_same_name_refuses_to_start(cell):
    second = subprocess.run(
        [sys.executable, '-m', 'andor_planner.ros.planner_node', '--ros-args', '-r',
         f'__ns:={cell.namespace}'], capture_output=True, text=True, timeout=PROCESS_LIMIT,
        env=cell.env, cwd=ROOT)
    assert second.returncode == 1, second.stderr
    lines = second.stderr.splitlines()
    assert len(lines) == 1 and f'not started: another {cell.node} is running' in lines[0], \
        second.stderr
    # The first goes on, alone.
    status = cell.andor('status', '--timeout', str(WAIT))
    assert status.returncode == 0 and 'warning' not in status.stderr, status.stderr


def test_the_live_verbs_warn_when_two_planners_publish_under_one_name(cell):
    script = ('import rclpy\n'
              'from std_msgs.msg import String\n'
              'from andor_planner.ros.interface import LATCHED_QOS\n'
              'rclpy.init()\n'
              f'node = rclpy.create_node("stand_in", namespace={cell.namespace!r})\n'
              f'node.create_publisher(String, {cell.node + "/feasible"!r}, LATCHED_QOS)\n'
              'print("up", flush=True)\n'
              'rclpy.spin(node)\n')
    stand_in = subprocess.Popen([sys.executable, '-c', script], env=cell.env, cwd=ROOT,
                                stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert stand_in.stdout.readline() == 'up\n'
        for _ in range(3):      # the stand-in's publisher may be discovered a little late
            status = cell.andor('status', '--timeout', str(WAIT))
            if 'warning' in status.stderr:
                break
        assert status.returncode == 0, status.stderr
        assert f'andor: warning: 2 planners publish {cell.node}/feasible' in status.stderr
    finally:
        stand_in.terminate()
        stand_in.wait(timeout=20)


# --- 7. andor replay agrees with the node -------------------------------------------------
def test_replay_prints_what_a_node_resuming_the_journal_publishes(tmp_path):
    journal = tmp_path / 'run.journal'
    cell = Cell(tmp_path, start=False)
    try:
        start_planner(cell, '-p', f'journal_file:={journal}')
        steps = [('report', 'node', 'Plate_initialPose'),
                 ('availability', 'human', '--unavailable', '--reason', 'on a call'),
                 ('reset',),       # a new segment, counting on from its revision
                 ('report', 'node', 'Plate_initialPose'),
                 ('report', 'node', 'Leg1_initialPose')]
        for step in steps:
            out = cell.andor(*step, '--timeout', str(WAIT))
            assert out.returncode == 0, (step, out.stderr)
        cell.close()
        replayed = program('andor', 'replay', str(journal), '--json', env=cell.env)
        assert replayed.returncode == 0, replayed.stderr
        offline = json.loads(replayed.stdout)
        text = program('andor', 'replay', str(journal), env=cell.env).stdout
        start_planner(cell, '-p', f'journal_file:={journal}')
        live = json.loads(cell.andor('status', '--json', '--timeout', str(WAIT)).stdout)
    finally:
        cell.close()
    assert live['revision'] == offline['revision'] > len(steps) - 2, (live, offline)
    assert live['agents'] == offline['agents']
    assert offline['agents']['human'] == {'available': False, 'reason': 'on a call'}
    assert live['feasible'] == offline['feasible']
    assert f'revision {live["revision"]}' in text and 'unavailable: human (on a call)' in text

"""Programs that say no to what they do not understand, as a user meets them: the planner
node, the dashboard, the example executor and the `andor` verbs as processes, over real DDS
on this machine (discovery LOCALHOST, a domain of this test process)."""
from __future__ import annotations

import json
import subprocess
import sys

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

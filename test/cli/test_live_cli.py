"""The live `andor` verbs as a user runs them: a planner node in a process of its own, each
`andor` command a process of its own, over real DDS on this machine.

Each test starts its planner in a namespace nobody else uses, on a ROS domain of this test
process (discovery LOCALHOST), and waits for it with `andor status` itself. Nothing here is
timed: every wait is on readiness, with generous limits.
"""
from __future__ import annotations

import itertools
import json
import os
import queue
import subprocess
import sys
import threading
from typing import Iterator, Optional

import pytest

from andor_planner.core.documents import (assignments_document, dumps, feasible_document,
                                          plan_document)
from andor_planner.core.graph import load_graph
from andor_planner.core.session import Session
from andor_planner.cli.state_view import status_lines, watch_panel

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHIPPED = os.path.join(ROOT, 'graphs', 'TableAssembly.txt')
#: Generous: discovery has been seen to take 2.5 s between processes on a loaded machine.
WAIT = 30.0
PROCESS_LIMIT = 120
_counter = itertools.count()

#: The walk-through of docs/ros_interface.md: (kind, name, graph) of every report that plays
#: the shipped example to the end.
GOLDEN = [
    ('node', 'Plate_initialPose', None),
    ('node', 'Leg1_initialPose', None),
    ('node', 'Leg2_initialPose', None),
    ('hyperarc', 'h0', None),
    ('node', 'Plate_assemblyPose', None),
    ('hyperarc', 'h2', 'TableAssembly:h1:ConnectLegPlate'),
    ('node', 'Leg_Plate_Connected', None),
    ('node', 'Leg1_Plate_connected', None),
    ('hyperarc', 'h2', None),
    ('node', 'Leg_Plate_Connected', None),
    ('node', 'Leg2_Plate_connected', None),
    ('hyperarc', 'h3', None),
    ('node', 'Table_FinalPose', None),
]


def as_json(doc: dict) -> dict:
    return json.loads(dumps(doc))


class Cell:
    """One planner node in a subprocess, and `andor` commands against it."""

    def __init__(self, tmp_path, start: bool = True):
        n = next(_counter)
        # Domains 1-100: the other subprocess tests use 101-200; the in-process tests of
        # this range run with discovery OFF and cannot be heard. The namespace keeps even a
        # clash harmless.
        domain = 1 + (os.getpid() + n) % 100
        self.namespace = f'/live{os.getpid()}_{n}'
        self.node = f'{self.namespace}/andor_planner'
        self.env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                        ROS_DOMAIN_ID=str(domain), ROS_LOG_DIR=str(tmp_path / 'ros_log'),
                        PYTHONPATH=os.pathsep.join(filter(None, [
                            ROOT, os.environ.get('PYTHONPATH')])))
        self.process: Optional[subprocess.Popen] = None
        self.log = tmp_path / f'planner{n}.log'
        if start:
            self.start()

    def start(self) -> None:
        with open(self.log, 'w', encoding='utf-8') as log:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'andor_planner.ros.planner_node', '--ros-args',
                 '-r', f'__ns:={self.namespace}'], env=self.env, stdout=log,
                stderr=subprocess.STDOUT, start_new_session=True)
        out = self.andor('status', '--json', '--timeout', str(WAIT))
        assert out.returncode == 0, (out.stderr, self.log.read_text())

    def command(self, *args: str) -> list[str]:
        return [sys.executable, '-m', 'andor_planner.cli', *args]

    def andor(self, *args: str, node: bool = True) -> subprocess.CompletedProcess:
        """Run `andor ARGS --node <ours>` and return what it printed and its exit code."""
        extra = ['--node', self.node] if node else []
        return subprocess.run(self.command(*args, *extra), capture_output=True, text=True,
                              timeout=PROCESS_LIMIT, env=self.env, cwd=ROOT)

    def report(self, kind: str, name: str, graph: Optional[str] = None,
               *more: str) -> subprocess.CompletedProcess:
        args = ['report', kind, name] + (['--graph', graph] if graph else []) + list(more)
        return self.andor(*args, '--timeout', str(WAIT))

    def feasible_at(self, revision: int) -> dict:
        """`andor status --json` once the planner publishes `revision` (its ~/feasible
        follows the event within publish_period, so a status may briefly lag)."""
        for _ in range(20):
            out = self.andor('status', '--json', '--timeout', str(WAIT))
            assert out.returncode == 0, out.stderr
            doc = json.loads(out.stdout)
            if doc['revision'] >= revision:
                return doc
        raise AssertionError(f'the planner never published revision {revision}: {doc}')

    def close(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=20)


@pytest.fixture
def cell(tmp_path) -> Iterator[Cell]:
    running = Cell(tmp_path)
    yield running
    running.close()


def expected_session() -> Session:
    return Session(load_graph(SHIPPED))


def event_of(out: subprocess.CompletedProcess) -> dict:
    return json.loads(out.stdout)


# ---------------------------------------------------------------------------------------
def test_status_report_and_undo_drive_the_shipped_example_to_the_end(cell):
    expected = expected_session()
    status = cell.andor('status', '--timeout', str(WAIT))
    assert status.returncode == 0, status.stderr
    assert status.stdout.splitlines()[:2] == [
        'TableAssembly (revision 1): in progress',
        'progress: [..............................] 0/13 steps (0%), remaining cost 4']
    assert '  node TableAssembly:Plate_initialPose  cost 4' in status.stdout
    assert cell.feasible_at(1) == as_json(feasible_document(expected.planner))

    for step, (kind, name, graph) in enumerate(GOLDEN):
        out = cell.report(kind, name, graph, '--agent', 'robot') if kind == 'hyperarc' \
            else cell.report(kind, name, graph)
        assert out.returncode == 0, (step, out.stderr)
        assert out.stdout.startswith(f'rev {expected.planner.revision + 1} accepted {kind} '
                                     f'{name}'), out.stdout
        assert expected.planner.report(kind, name, graph,
                                       'robot' if kind == 'hyperarc' else None).accepted
        if step == 4:
            # Take the plate's pose back and give it again: the planner offers it anew.
            undo = cell.andor('undo', '--timeout', str(WAIT))
            assert undo.returncode == 0, undo.stderr
            assert 'accepted undo Plate_assemblyPose' in undo.stdout
            assert expected.planner.undo().accepted
            offered = cell.feasible_at(expected.planner.revision)
            assert offered == as_json(feasible_document(expected.planner))
            assert ('node', 'Plate_assemblyPose') in {(item['kind'], item['name'])
                                                      for item in offered['feasible']}
            again = cell.report(kind, name, graph)
            assert again.returncode == 0, again.stderr
            assert expected.planner.report(kind, name, graph).accepted

    final = cell.feasible_at(expected.planner.revision)
    assert final == as_json(feasible_document(expected.planner))
    assert final['solved'] and final['progress'] == {'done': 13, 'remaining': 0,
                                                     'fraction': 1.0}
    status = cell.andor('status', '--timeout', str(WAIT))
    assert status.stdout.splitlines()[0] == (f'TableAssembly (revision '
                                             f'{expected.planner.revision}): solved')
    assert 'feasible now: nothing' in status.stdout


def test_a_rejected_report_exits_1_with_the_reason_and_changes_nothing(cell):
    out = cell.report('hyperarc', 'h3', None, '--json')
    assert out.returncode == 1
    event = event_of(out)
    assert not event['accepted'] and event['source'] == 'solved_hyperarcs'
    assert event['reason'] == ('hyper-arc h3 is not feasible yet: child(ren) '
                               'Leg2_Plate_connected not solved')
    text = cell.report('hyperarc', 'h5_human')
    assert text.returncode == 1
    assert text.stdout == ''
    assert "rejected (ambiguous) hyperarc h5_human: ambiguous hyper-arc name 'h5_human'" in \
        text.stderr
    assert 'TableAssembly:h1:ConnectLegPlate, TableAssembly:h2:ConnectLegPlate' in text.stderr
    unknown = cell.report('node', 'Plate_initPose', 'TableAssembly')
    assert unknown.returncode == 1 and "unknown node 'Plate_initPose'" in unknown.stderr
    assert cell.feasible_at(1) == as_json(feasible_document(expected_session().planner))
    nothing = cell.andor('undo', '--timeout', str(WAIT))
    assert nothing.returncode == 1 and 'nothing to undo' in nothing.stderr


def test_reset_starts_over_and_plan_live_is_the_planners_plan(cell):
    for kind, name, graph in GOLDEN[:4]:
        assert cell.report(kind, name, graph).returncode == 0
    expected = expected_session()
    for kind, name, graph in GOLDEN[:4]:
        expected.planner.report(kind, name, graph)
    live = cell.andor('plan', '--live', '--json', '--timeout', str(WAIT))
    assert live.returncode == 0, live.stderr
    assert json.loads(live.stdout) == as_json(plan_document(expected.planner))

    reset = cell.andor('reset', '--timeout', str(WAIT))
    assert reset.returncode == 0 and 'accepted reset' in reset.stdout
    # Back at the start, the live plan reads exactly like the offline plan of the file.
    live = cell.andor('plan', '--live', '--timeout', str(WAIT))
    offline = cell.andor('plan', SHIPPED, node=False)
    assert live.returncode == 0 and offline.returncode == 0
    assert live.stdout == offline.stdout
    assert live.stdout.startswith('TableAssembly: 13 steps, remaining cost 4\n')


def test_watch_count_shows_the_progress_of_the_task(cell):
    watch = subprocess.Popen(cell.command('watch', '--count', '2', '--node', cell.node,
                                          '--timeout', str(WAIT)),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=cell.env, cwd=ROOT)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in watch.stdout] + [
        lines.put(None)], daemon=True).start()
    try:
        first = lines.get(timeout=PROCESS_LIMIT)
        assert first is not None, watch.stderr.read()
        assert first.startswith('rev 1 [..............................] 0/13 in progress, '
                                'remaining cost 4; robot: -, human: -'), first
        assert cell.report('node', 'Plate_initialPose').returncode == 0
        rest = []
        while (line := lines.get(timeout=PROCESS_LIMIT)) is not None:
            rest.append(line)
        assert watch.wait(timeout=PROCESS_LIMIT) == 0
    finally:
        if watch.poll() is None:
            watch.kill()
            watch.wait()
    states = [line for line in rest if line.startswith('rev ')]
    assert states and ' 1/13 in progress' in states[-1], rest
    assert 'robot: TableAssembly:h0 (cost 4)' in states[-1]


def test_without_a_planner_every_verb_exits_3_within_its_timeout(tmp_path):
    nobody = Cell(tmp_path, start=False)
    for verb in (['status'], ['report', 'node', 'Plate_initialPose'], ['undo'], ['reset'],
                 ['plan', '--live'], ['watch', '--once'], ['fail', 'h0']):
        out = nobody.andor(*verb, '--timeout', '1')
        assert out.returncode == 3, (verb, out.stdout, out.stderr)
        assert f'no planner answered at {nobody.node} within 1 s' in out.stderr, verb
        assert 'ROS_DOMAIN_ID=' in out.stderr


def test_bad_usage_exits_2_before_anything_is_sent(tmp_path):
    nobody = Cell(tmp_path, start=False)
    cases = [(['report', 'hyperarc', 'h 2'], 'contains whitespace'),
             (['report', 'node', 'x', '--graph', ''], '"graph" is empty'),
             (['plan', '--live', SHIPPED], 'FILE belong to a plan from a file'),
             (['status', '--timeout', '0'], 'must be a positive number'),
             (['report', 'part', 'x'], "invalid choice: 'part'")]
    for args, message in cases:
        out = nobody.andor(*args)
        assert out.returncode == 2, (args, out.stderr)
        assert message in out.stderr, (args, out.stderr)
    out = nobody.andor('status', '--node', 'not a name', node=False)
    assert out.returncode == 2 and 'is not a valid node name' in out.stderr
    plan = nobody.andor('plan', node=False)
    assert plan.returncode == 2 and 'plan needs a graph FILE' in plan.stderr


def test_fail_reports_a_failed_hyperarc_where_the_planner_takes_them(cell):
    probe = cell.andor('fail', 'h0', '--timeout', str(WAIT), '--json')
    # h0 is not offered before the plate is where it starts: nothing to fail yet.
    assert probe.returncode == 1, probe.stderr
    assert event_of(probe)['source'] == 'failed_hyperarcs'
    assert cell.report('node', 'Plate_initialPose').returncode == 0
    out = cell.andor('fail', 'h0', '--agent', 'robot', '--reason', 'gripper slipped',
                     '--json', '--timeout', str(WAIT))
    assert out.returncode == 0, out.stderr
    event = event_of(out)
    assert event['accepted'] and event['action'] == 'failed' and event['name'] == 'h0'
    status = json.loads(cell.andor('status', '--json', '--timeout', str(WAIT)).stdout)
    assert status['dead_end'] and 'h0 failed (robot: gripper slipped)' in \
        status['dead_end_reason']


def test_availability_marks_an_agent_away_and_back(cell):
    out = cell.andor('availability', 'human', '--unavailable', '--reason', 'on a call',
                     '--json', '--timeout', str(WAIT))
    assert out.returncode == 0, out.stderr
    event = event_of(out)
    assert event['accepted'] and event['action'] == 'availability'
    status = json.loads(cell.andor('status', '--json', '--timeout', str(WAIT)).stdout)
    assert status['agents']['human'] == {'available': False, 'reason': 'on a call'}
    unknown = cell.andor('availability', 'nobody', '--unavailable', '--json',
                         '--timeout', str(WAIT))
    assert unknown.returncode == 1 and event_of(unknown)['code'] == 'unknown_agent'
    back = cell.andor('availability', 'human', '--available', '--timeout', str(WAIT))
    assert back.returncode == 0, back.stderr
    assert cell.andor('availability', 'human', '--timeout', str(WAIT)).returncode == 2


# ---------------------------------------------------------------------------------------
# The views, on documents of the core (no ROS).
def _state_after(count: int) -> tuple[dict, dict]:
    planner = expected_session().planner
    for kind, name, graph in GOLDEN[:count]:
        assert planner.report(kind, name, graph).accepted
    return as_json(feasible_document(planner)), as_json(assignments_document(planner))


def test_status_text_names_each_agents_next_action():
    feasible, assignments = _state_after(5)
    lines = status_lines(feasible, assignments)
    assert lines[0] == 'TableAssembly (revision 6): in progress'
    assert lines[1].endswith(' 5/13 steps (38%), remaining cost 3')
    assert lines[2:5] == ['next action:',
                          '  robot  TableAssembly:h1:ConnectLegPlate:h2 (cost 3)',
                          '  human  -']


def test_watch_panel_shows_progress_agents_and_events():
    from rich.console import Console
    feasible, assignments = _state_after(5)
    event = {'schema': 'andor_planner/event/1', 'source': 'solved_hyperarcs',
             'accepted': False, 'action': 'hyperarc', 'name': 'h3', 'graph': 'TableAssembly',
             'agent': None, 'reason': 'hyper-arc h3 is not feasible yet', 'effects': [],
             'revision': 6}
    console = Console(record=True, width=120, force_terminal=True)
    console.print(watch_panel('/andor_planner', feasible, assignments, [event]))
    text = console.export_text()
    assert 'TableAssembly at /andor_planner, revision 6' in text
    assert '5/13 steps' in text and 'remaining cost 3' in text
    assert 'TableAssembly:h1:ConnectLegPlate:h2' in text
    assert 'rev 6 rejected hyperarc h3 in TableAssembly: hyper-arc h3 is not feasible' in text


def test_the_default_node_is_the_planners_own_name():
    # The cli package cannot import interface.py (it loads rclpy), so it keeps a copy of the name.
    from andor_planner.cli import DEFAULT_NODE
    from andor_planner.ros.interface import DEFAULT_PLANNER
    assert DEFAULT_NODE == DEFAULT_PLANNER


def test_a_report_is_matched_to_its_own_event_only():
    from andor_planner.client import make_report
    payload = {'name': 'h2', 'graph': 'TableAssembly:h1:ConnectLegPlate', 'agent': 'robot'}
    text = json.dumps(payload)
    report = make_report('hyperarc', text)
    ours = {'source': 'solved_hyperarcs', 'accepted': True, 'name': 'h2',
            'graph': 'TableAssembly:h1:ConnectLegPlate', 'agent': 'robot'}
    assert report.answered_by(ours)
    for other in ({'source': 'solved_nodes'}, {'name': 'h3'},
                  {'graph': 'TableAssembly:h2:ConnectLegPlate'}, {'agent': 'human'}):
        assert not report.answered_by({**ours, **other}), other
    # Without a graph, the event names the scope the name resolved to: any matches.
    assert make_report('hyperarc', {'name': 'h2'}).answered_by(ours)
    # A message refused whole is named by the start of its text.
    refused = {'source': 'solved_hyperarcs', 'accepted': False, 'name': text[:57] + '...',
               'graph': None, 'agent': None}
    assert len(text) > 60 and report.answered_by(refused)

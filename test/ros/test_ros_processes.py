"""The node as a user runs it: separate processes, discovery over localhost, signals.

Each test gives its processes a ROS domain of their own (ROS_AUTOMATIC_DISCOVERY_RANGE stays
LOCALHOST) and a namespace of their own (so even another test run that happened to pick the
same domain could not be mistaken for ours), and watches them from a probe node in a context
on that domain.
"""
from __future__ import annotations

import contextlib
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import sysconfig
from typing import Iterator, Optional

import pytest

from andor_planner.core.graph import load_graph
from andor_planner.core.session import Session
from andor_planner.ros.share import default_graph_path

from ros_harness import (entry_point, ExpectedState, localhost_ros, Probe, ros_environment,
                         subprocess_domain, TIMEOUT, unique_namespace)

SIGNAL_TIMEOUT = 20.0


class Processes:
    """Subprocesses of one test; whatever is still running at the end is killed."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        self.started: list[tuple[subprocess.Popen, str]] = []

    def start(self, name: str, command: list[str], env: dict[str, str]) -> subprocess.Popen:
        # Append mode, read by name: a file object shared with the child shares its offset.
        stderr = open(self.tmp_path / f'{name}.stderr', 'a', encoding='utf-8')
        process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                   stderr=stderr, start_new_session=True)
        process.stderr_file = stderr
        self.started.append((process, name))
        return process

    @staticmethod
    def stderr(process: subprocess.Popen) -> str:
        with open(process.stderr_file.name, encoding='utf-8', errors='replace') as stream:
            return stream.read()

    def close(self) -> None:
        for process, _ in self.started:
            if process.poll() is None:
                process.kill()
                process.wait(timeout=SIGNAL_TIMEOUT)
            process.stderr_file.close()


@pytest.fixture
def processes(tmp_path) -> Iterator[Processes]:
    started = Processes(tmp_path)
    yield started
    started.close()


@contextlib.contextmanager
def localhost_probe(domain: int, namespace: str) -> Iterator[Probe]:
    """A probe in a context of its own that discovers processes on this machine only."""
    with localhost_ros(domain) as ros:
        yield ros.probe(f'{namespace}/andor_planner', connect=False)


def stop(process: subprocess.Popen, signum: int) -> int:
    process.send_signal(signum)
    return process.wait(timeout=SIGNAL_TIMEOUT)


def replay_events(events: list[dict]) -> ExpectedState:
    """The core's state after the reports the node accepted, in the order it took them."""
    expected = ExpectedState(Session(load_graph(default_graph_path())))
    for event in events:
        if event['accepted']:
            outcome = expected.planner.report(event['action'], event['name'], event['graph'],
                                              event['agent'])
            assert outcome.accepted, (event, outcome.reason)
    return expected


def test_example_executor_plays_the_shipped_example_across_processes(processes, tmp_path):
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain, run_source=True)
    namespace = unique_namespace()
    planner = processes.start('planner_node', entry_point('planner_node') + [
        '--ros-args', '-r', f'__ns:={namespace}'], env)
    with localhost_probe(domain, namespace) as probe:
        probe.wait_connected()
        initial = ExpectedState(Session(load_graph(default_graph_path())))
        assert probe.feasible == initial.feasible()
        executor = processes.start('example_executor', entry_point('example_executor') + [
            '--agent', 'robot', '--agent', 'human', '--delay', '0.05', '--exit-when-solved',
            '--planner', f'{namespace}/andor_planner'], env)
        probe.wait_for(lambda: probe.feasible['solved'], 'the executor solving the graph',
                       timeout=60)
        assert executor.wait(timeout=SIGNAL_TIMEOUT) == 0, processes.stderr(executor)
        probe.wait_for(lambda: len(probe.events) >= 13, 'the events of the run')
        assert all(e['accepted'] for e in probe.events), probe.events
        assert {e['agent'] for e in probe.events if e['action'] == 'hyperarc'} == {'robot'}
        assert probe.feasible == replay_events(probe.events).feasible()

    assert stop(planner, signal.SIGTERM) == 0
    log = processes.stderr(planner)
    assert 'Traceback' not in log and 'offered first: node' in log, log


def test_a_broken_graph_file_stops_the_node_with_every_problem(processes, tmp_path):
    broken = tmp_path / 'broken.txt'
    broken.write_text('Broken 2 Root\nRoot 0\nLeaf -1\nh1 1 Root 1 -\nNope\n')
    env = ros_environment(tmp_path, subprocess_domain(), run_source=True)
    node = processes.start('planner_node', entry_point('planner_node') + [
        '--ros-args', '-p', f'graph_file:={broken}'], env)
    assert node.wait(timeout=60) != 0
    log = processes.stderr(node)
    assert f'{broken}:3:6: error:' in log and f'{broken}:5:1: error:' in log, log
    assert 'Traceback' not in log


def _installed_distribution() -> Optional[importlib.metadata.Distribution]:
    """The andor_planner installed (not editable) into sys.prefix, if it is. Only
    site-packages is searched: a source tree on sys.path may hold build metadata too."""
    found = [d for d in importlib.metadata.distributions(path=[sysconfig.get_path('purelib')])
             if d.metadata['Name'] == 'andor_planner']
    if not found:
        return None
    direct_url = json.loads(found[0].read_text('direct_url.json') or '{}')
    if direct_url.get('dir_info', {}).get('editable'):
        return None
    return found[0]


def _install_prefix() -> Optional[str]:
    """Where `ros2 run` finds andor_planner: the ament index of this environment (colcon's
    install/ once setup.bash is sourced), else sys.prefix after `pip install .`."""
    from ament_index_python.packages import get_package_prefix
    with contextlib.suppress(LookupError, OSError):   # not indexed, AMENT_PREFIX_PATH unset
        return get_package_prefix('andor_planner')
    return sys.prefix if _installed_distribution() is not None else None


def test_what_ros2_run_needs(processes, tmp_path, monkeypatch):
    prefix = _install_prefix()
    if prefix is None:
        pytest.skip('andor_planner is neither in the ament index nor installed non-editable '
                    f'into sys.prefix ({sys.prefix}); run `pip install .` (scripts/'
                    'setup_venv.sh does) or `colcon build` and source install/setup.bash')
    from ament_index_python.packages import get_package_prefix
    ament_prefix_path = os.environ.get('AMENT_PREFIX_PATH') or prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', ament_prefix_path)
    assert get_package_prefix('andor_planner') == prefix
    for name in ('planner_node', 'example_executor'):
        wrapper = os.path.join(prefix, 'lib', 'andor_planner', name)
        assert os.path.isfile(wrapper) and os.access(wrapper, os.X_OK), wrapper

    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain, run_source=False)
    env['AMENT_PREFIX_PATH'] = ament_prefix_path
    namespace = unique_namespace()
    # What `ros2 run andor_planner planner_node --ros-args ...` executes.
    node = processes.start('planner_node', [
        os.path.join(prefix, 'lib', 'andor_planner', 'planner_node'),
        '--ros-args', '-r', f'__ns:={namespace}'], env)
    with localhost_probe(domain, namespace) as probe:
        probe.wait_for(lambda: probe.feasible is not None, 'the installed node',
                       timeout=TIMEOUT * 2)
        assert probe.feasible['schema'] == 'andor_planner/feasible/1'
        assert probe.feasible['solved'] is False
    assert stop(node, signal.SIGINT) == 0
    log = processes.stderr(node)
    assert 'found via the ament index' in log and 'Traceback' not in log, log


@pytest.mark.parametrize('case, contents, exit_code, message', [
    ('missing', None, 2, 'params file {path}: cannot read it: No such file or directory'),
    ('not YAML', 'andor_planner:\n  ros__parameters:\n    graph_file: [1, 2\n', 2,
     'params file {path}:4:1: not valid YAML: '),
    ('not a params file', '- a\n- list\n', 2, "Couldn't parse params file: '--params-file "
     "{path}'"),
    ('a value of the wrong type', 'andor_planner:\n  ros__parameters:\n'
     '    publish_period: "fast"\n', 1, "parameter publish_period: Trying to set parameter "
     "'publish_period' to 'fast' of type 'STRING', expecting type 'DOUBLE'"),
])
def test_a_params_file_that_cannot_be_used_is_one_clear_error(processes, tmp_path, case,
                                                              contents, exit_code, message):
    path = tmp_path / 'planner.yaml'
    if contents is not None:
        path.write_text(contents)
    env = ros_environment(tmp_path, subprocess_domain(), run_source=True)
    node = processes.start('planner_node', entry_point('planner_node') + [
        '--ros-args', '--params-file', str(path)], env)
    assert node.wait(timeout=60) == exit_code, case
    log = processes.stderr(node)
    assert message.format(path=path) in log, log
    assert 'not started' in log and 'Traceback' not in log and '.c:' not in log, log

"""launch/planner.launch.py, run by the real `launch` (skipped where it is not importable:
launch and launch_ros are not on the package index; a ROS 2 installation, or launch built
from its public sources, has them).

The launch file is taken from the installed share/andor_planner/launch, as `ros2 launch`
finds it, and run through launch's own LaunchService in a process of its own with a ROS
domain of its own; the planner and the dashboard it starts are checked over HTTP.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

# launch.launch_service, not launch: the checkout's launch/ folder passes for a namespace
# package called launch.
pytest.importorskip('launch.launch_service', reason='launch is not importable (it is not '
                    'on the package index; a ROS 2 installation has it)')
pytest.importorskip('launch_ros', reason='launch_ros is not importable')
import launch  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'ros'))
from ros_harness import ros_environment, subprocess_domain  # noqa: E402

TIMEOUT = 60.0
#: Runs a launch file with arguments, as `ros2 launch` does; SIGINT stops it (and, through
#: launch, the processes it started), whatever the disposition this process inherited.
RUN_LAUNCH_FILE = '''
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
arguments = [tuple(a.split(':=', 1)) for a in sys.argv[2:]]
# noninteractive: a SIGINT comes from the test, not from a terminal that also sent it to
# every process of the group, so launch passes it on to the processes itself.
service = LaunchService(argv=sys.argv[2:], noninteractive=True)
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]), launch_arguments=arguments)]))
sys.exit(service.run())
'''
_URL = re.compile(r'dashboard of /andor_planner on (http://\S+?/)')


def installed_launch_file() -> str:
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        share = get_package_share_directory('andor_planner')
    except (PackageNotFoundError, ValueError):
        pytest.skip('andor_planner is not installed in the ament index (AMENT_PREFIX_PATH)')
    path = os.path.join(share, 'launch', 'planner.launch.py')
    assert os.path.isfile(path), f'{path} is not installed (setup.py data_files)'
    return path


def test_the_launch_file_declares_its_arguments():
    from launch.launch_description_sources import get_launch_description_from_python_launch_file
    description = get_launch_description_from_python_launch_file(installed_launch_file())
    declared = {a.name: a.default_value for a in description.get_launch_arguments()}
    assert list(declared) == ['graph_file', 'agents_file', 'journal_file', 'lower_leaves',
                              'dashboard', 'dashboard_host', 'dashboard_port']
    context = launch.LaunchContext()
    defaults = {name: launch.utilities.perform_substitutions(context, value)
                for name, value in declared.items()}
    assert defaults == {'graph_file': '', 'agents_file': '', 'journal_file': '',
                        'lower_leaves': 'auto', 'dashboard': 'true',
                        'dashboard_host': '127.0.0.1', 'dashboard_port': '8080'}


def _wait_output(process: subprocess.Popen, log, pattern: re.Pattern) -> re.Match:
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        log.seek(0)
        found = pattern.search(log.read())
        if found:
            return found
        assert process.poll() is None, f'launch exited with {process.returncode}'
        time.sleep(0.1)
    log.seek(0)
    raise AssertionError(f'timed out waiting for {pattern.pattern}:\n{log.read()}')


def _post(url: str, body: dict) -> dict:
    request = urllib.request.Request(url, data=json.dumps(body).encode(), method='POST',
                                     headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(request, timeout=TIMEOUT) as response:
        return json.loads(response.read())


def _run(tmp_path, *arguments: str):
    env = ros_environment(tmp_path, subprocess_domain())
    log = open(tmp_path / 'launch.log', 'w+', encoding='utf-8')
    process = subprocess.Popen([sys.executable, '-c', RUN_LAUNCH_FILE, installed_launch_file(),
                                *arguments], env=env, stdout=log, stderr=subprocess.STDOUT,
                               start_new_session=True)
    return process, log


def _stop(process: subprocess.Popen, log) -> str:
    process.send_signal(signal.SIGINT)
    try:
        code = process.wait(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    log.seek(0)
    text = log.read()
    log.close()
    assert code == 0, text
    return text


def test_launch_starts_the_planner_and_the_dashboard(tmp_path):
    journal = tmp_path / 'journal' / 'journal.jsonl'
    process, log = _run(tmp_path, 'dashboard_port:=0', f'journal_file:={journal}')
    try:
        url = _wait_output(process, log, _URL).group(1)
        deadline = time.monotonic() + TIMEOUT
        while True:
            with urllib.request.urlopen(url + 'api/state', timeout=TIMEOUT) as response:
                state = json.loads(response.read())
            if state['connected'] and state['feasible']:
                break
            assert time.monotonic() < deadline, state
            time.sleep(0.1)
        assert state['feasible']['graph'] == 'TableAssembly'
        answer = _post(url + 'api/report', {'kind': 'node', 'name': 'Plate_initialPose'})
        assert answer['event']['accepted'], answer
        # The journal argument reached the planner: the report is on disk.
        entries = [json.loads(line) for line in journal.read_text().splitlines()]
        assert entries[-1]['name'] == 'Plate_initialPose'
    finally:
        text = _stop(process, log)
    assert text.count('process has finished cleanly') == 2, text
    assert 'Traceback' not in text and 'pending' not in text, text


def test_dashboard_false_starts_the_planner_alone(tmp_path):
    process, log = _run(tmp_path, 'dashboard:=false')
    try:
        _wait_output(process, log, re.compile(r'offered first: node'))
    finally:
        text = _stop(process, log)
    assert 'planner_node-1' in text and '[dashboard' not in text, text

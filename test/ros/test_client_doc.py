"""The robot executor of docs/client.md, run as the reader would run it: the fenced python
block, extracted from the doc, as a process of its own beside a real planner_node on the
shipped example (TableAssembly, the default graph)."""
from __future__ import annotations

import os
import re
import subprocess
import sys

from reliability_harness import localhost_ros, PlannerProcess, ros_environment, \
    unique_namespace
from ros_harness import subprocess_domain, TIMEOUT

DOC = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__)))), 'docs', 'client.md')


def doc_executor() -> str:
    """The one fenced python block of docs/client.md."""
    with open(DOC, encoding='utf-8') as stream:
        blocks = re.findall(r'^```python\n(.*?)^```$', stream.read(), re.MULTILINE | re.DOTALL)
    assert len(blocks) == 1, f'{DOC} should hold one python block, not {len(blocks)}'
    return blocks[0]


def test_the_documented_executor_plays_the_robots_part_to_the_end(tmp_path):
    source = doc_executor()
    assert 25 <= len(source.splitlines()) <= 40, 'about 30 lines, as the doc says'
    script = tmp_path / 'robot.py'
    script.write_text(source, encoding='utf-8')
    env = ros_environment(tmp_path, subprocess_domain())
    planner = PlannerProcess(tmp_path, env, unique_namespace('clientdoc'), {})
    with localhost_ros(int(env['ROS_DOMAIN_ID'])) as ros:
        try:
            probe = ros.probe(planner.planner)
            run = subprocess.run([sys.executable, str(script), planner.planner], env=env,
                                 capture_output=True, text=True, timeout=6 * TIMEOUT)
            assert run.returncode == 0, run.stdout + run.stderr + planner.log()
            probe.wait_for(lambda: probe.feasible['solved'], 'the task solved')
            lines = run.stdout.splitlines()
            assert lines[-1] == 'solved', run.stdout
            done = [line for line in lines if line.startswith('robot: ')]
            assert done and all(line.endswith(' done') for line in done), run.stdout
            # What it said it did is what the planner took from it: the robot's arcs.
            arcs = [e for e in probe.events if e['action'] == 'hyperarc' and e['accepted']]
            assert [f'robot: {e["graph"]}:{e["name"]} done' for e in arcs] == done
            assert all(e['agent'] == 'robot' for e in arcs)
        finally:
            planner.close()

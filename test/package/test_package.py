"""Package hygiene: the core stays free of rclpy, the code passes flake8, package.xml is valid."""
import ast
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PACKAGE = os.path.join(ROOT, 'andor_planner')
#: The planning core: nothing in it may talk to ROS (andor_planner/ros/ is the ROS face).
CORE = os.path.join(PACKAGE, 'core')


def _imports(path: str) -> set[str]:
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read(), path)
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split('.')[0])
    return names


def test_core_modules_never_import_ros():
    core = [f for f in os.listdir(CORE) if f.endswith('.py')]
    assert 'planner.py' in core and 'graph.py' in core
    for name in core:
        ros = _imports(os.path.join(CORE, name)) & {
            'rclpy', 'std_msgs', 'std_srvs', 'diagnostic_msgs', 'ament_index_python'}
        assert not ros, f'{name} imports {ros}: the planning core must not depend on ROS'


def test_importing_the_core_loads_no_rclpy():
    code = ('import sys, andor_planner.cli, andor_planner.core.session, andor_planner.core.dot; '
            'print("rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert out.stdout.strip() == 'False', out.stderr


def test_flake8():
    pytest.importorskip('flake8')
    out = subprocess.run([sys.executable, '-m', 'flake8', '--max-line-length', '99',
                          'andor_planner', 'test', 'benchmarks'],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_package_xml_is_format_3_with_a_valid_maintainer():
    root = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'andor_planner'
    email = root.find('maintainer').get('email')
    # colcon silently treats a package with a bad e-mail as plain Python.
    assert re.fullmatch(r'[^@\s]+@[^@\s]+\.[A-Za-z]{2,}', email)
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'std_srvs', 'diagnostic_msgs'} <= deps
    assert root.find('export').findtext('build_type') == 'ament_python'


def test_shipped_graphs_are_the_seed_example():
    from andor_planner.core.graph import check_graph
    graph, problems = check_graph(os.path.join(ROOT, 'graphs', 'TableAssembly.txt'))
    assert graph is not None and not problems
    assert [i.scope for i in graph.instances] == [
        'TableAssembly', 'TableAssembly:h1:ConnectLegPlate', 'TableAssembly:h2:ConnectLegPlate']

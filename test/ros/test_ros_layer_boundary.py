"""The ROS layer is a face on the core, never part of it: the core runs without rclpy."""
from __future__ import annotations

import os
import subprocess
import sys

import andor_planner

CORE_AND_SHARE = ['agents', 'documents', 'dot', 'generate', 'graph', 'graph_file', 'journal',
                  'planner', 'problems', 'reports', 'session', 'share']


def test_core_modules_do_not_import_rclpy():
    present = [m for m in CORE_AND_SHARE if os.path.isfile(
        os.path.join(os.path.dirname(andor_planner.__file__), f'{m}.py'))]
    assert 'session' in present and 'share' in present
    imports = '; '.join(f'import andor_planner.{m}' for m in present)
    code = (f'import sys; {imports}; '
            "leaked = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'rcl_interfaces')); print(leaked); sys.exit(bool(leaked))")
    source = os.path.dirname(os.path.dirname(os.path.abspath(andor_planner.__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [
        source, os.environ.get('PYTHONPATH')])))
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr

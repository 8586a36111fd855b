"""Modules the node's process imports but never uses are loaded only when used
(`deferred_imports.defer_unused_imports`): numpy, which every ROS service's type support
imports, is 15 MiB of the node's memory and 100 ms of its start-up; rosidl_generator_py's
code generator, which every message type's support imports, 8 MiB and 45 ms."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap
import types

import pytest

from andor_planner.ros.deferred_imports import defer_unused_imports, DeferredModule

#: A pure-Python module of the standard library that nothing in the tests imports.
SPARE = 'colorsys'


def test_a_deferred_module_loads_when_first_used_and_then_is_the_real_one(monkeypatch):
    monkeypatch.delitem(sys.modules, SPARE, raising=False)
    defer_unused_imports([SPARE])
    stand_in = sys.modules[SPARE]
    assert isinstance(stand_in, DeferredModule)
    assert importlib.import_module(SPARE) is stand_in     # an import loads nothing
    assert stand_in.__file__.endswith(f'{SPARE}.py')
    assert stand_in.rgb_to_hsv(1.0, 0.0, 0.0) == (0.0, 1.0, 1.0)
    real = sys.modules[SPARE]
    assert type(real) is types.ModuleType and real is not stand_in
    assert stand_in.hls_to_rgb is real.hls_to_rgb          # reads go on to the real one
    assert importlib.import_module(SPARE) is real


def test_a_package_used_for_one_attribute_gets_it_without_its_own_code(monkeypatch):
    for name in ('xmlrpc', 'xmlrpc.client'):
        monkeypatch.delitem(sys.modules, name, raising=False)
    defer_unused_imports([], {'xmlrpc': ('client', 'ServerProxy')})
    stand_in = sys.modules['xmlrpc']
    assert isinstance(stand_in, DeferredModule)
    from xmlrpc import ServerProxy
    assert ServerProxy is sys.modules['xmlrpc.client'].ServerProxy
    assert stand_in._deferred_real is None, 'the package itself is not loaded yet'
    assert getattr(stand_in, 'no_such_thing', 'absent') == 'absent'     # now it is
    assert type(sys.modules['xmlrpc']) is types.ModuleType


def test_loaded_or_missing_modules_are_left_alone():
    loaded = sys.modules['os']
    defer_unused_imports(['os', 'andor_no_such_module'], {'json': ('decoder', 'JSONDecoder')})
    assert sys.modules['os'] is loaded
    assert type(sys.modules['json']) is types.ModuleType
    assert 'andor_no_such_module' not in sys.modules


@pytest.mark.ros    # a child process that initialises ROS
def test_the_planner_node_process_never_loads_numpy_nor_the_message_generator(tmp_path):
    """The node as `main` makes it (services, parameters, the first publication): numpy
    and rosidl_generator_py's code generator (with its IDL parser, lark) are imported by
    ROS's generated code and never used."""
    script = textwrap.dedent('''
        import sys
        import rclpy
        from andor_planner.ros.planner_node import PlannerNode
        from andor_planner.ros.deferred_imports import defer_unused_imports, DeferredModule
        defer_unused_imports()
        rclpy.init()
        node = PlannerNode(freeze_long_lived=True)
        node.get_logger().info('up')
        numpy = sys.modules.get('numpy')
        print('deferred' if isinstance(numpy, DeferredModule) else type(numpy).__name__)
        print(numpy._deferred_real is None if isinstance(numpy, DeferredModule) else '-')
        generator = sys.modules['rosidl_generator_py']
        print(isinstance(generator, DeferredModule) and generator._deferred_real is None)
        print('lark' in sys.modules)
        node.destroy_node()
        rclpy.try_shutdown()
    ''')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF',
               ROS_LOG_DIR=str(tmp_path / 'log'))
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['deferred', 'True', 'True', 'False'], \
        done.stdout + done.stderr

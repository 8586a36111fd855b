"""Test tiers: every test is marked by what it needs, so a run can pick the tiers it has time
for (docs/testing.md). Nothing here imports rclpy.

* ``browser``: a test under test/browser/ (the dashboard: Chromium, or a dashboard process).
* ``ros``: a test of a module that needs ROS: it imports rclpy, a ROS message package or
  launch, or a module that does so when imported (a harness beside it, a module of
  andor_planner), found by reading the sources, never by importing them; or a module
  that says so itself with ``pytestmark = pytest.mark.ros`` (its nodes are started as
  other processes).
* ``slow``: by hand, from a measurement: listed in SLOW below, or ``@pytest.mark.slow`` (or
  ``pytestmark`` for a whole module) in the test's own file.

A run whose ``-m`` expression no test of a module can satisfy does not import that module
(nor a folder's conftest.py when none of its modules is left), so ``-m "not ros"`` loads no
rclpy. Such a run also refuses rclpy: an import of it is an error naming the module, and a
child process that tries to start ROS exits (RMW_IMPLEMENTATION names no middleware), so a
module classified wrongly fails loudly instead of running in the wrong tier.
"""
from __future__ import annotations

import ast
import functools
import importlib.abc
import itertools
import os
import re
import sys
from typing import Optional

import pytest

TEST_ROOT = os.path.dirname(os.path.abspath(__file__))
SOURCE_ROOT = os.path.dirname(TEST_ROOT)
#: The tiers: the markers this file applies (setup.cfg registers them).
TIERS = ('ros', 'browser', 'slow')
#: Folders of test/ whose every test has a tier.
FOLDER_TIERS = {'browser': 'browser'}
#: Top-level packages that are ROS itself: importing one loads rclpy or ROS's C libraries.
ROS_PACKAGES = {'rclpy', 'launch', 'launch_ros', 'launch_testing', 'rosidl_runtime_py'}
ROS_PACKAGE_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
#: What a child process of a run without the ros tier gets: not a middleware, so that
#: rclpy.init() exits at once (code 102) instead of starting DDS.
NO_MIDDLEWARE = 'rmw_none_in_a_run_without_the_ros_tier'
#: Tests of the other tiers that take seconds where the rest take milliseconds (measured
#: with --durations on a loaded machine: over 2 s), by path under test/ and name.
SLOW = {
    'core/test_journal_crash.py::test_sigkill_at_random_points_and_in_segment_rotation',
    'core/test_edges_inputs.py::test_an_include_chain_20000_deep_is_refused_in_bounded_memory',
    'package/test_package.py::test_flake8',
}


def _is_ros_package(name: str) -> bool:
    top = name.split('.')[0]
    return top in ROS_PACKAGES or top.endswith(ROS_PACKAGE_SUFFIXES)


@functools.lru_cache(maxsize=None)
def _parse(path: str) -> Optional[ast.Module]:
    try:
        with open(path, encoding='utf-8') as source:
            return ast.parse(source.read(), path)
    except (OSError, SyntaxError, ValueError):
        return None


def _import_time_statements(body: list[ast.stmt]) -> list[ast.stmt]:
    """The statements that run when a module is imported: its top level with the blocks in
    it (if, try, with) and class bodies, but not function bodies (a deferred import runs
    only when the function is called)."""
    found: list[ast.stmt] = []
    for statement in body:
        if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        found.append(statement)
        for field in ('body', 'orelse', 'finalbody', 'handlers'):
            inner = getattr(statement, field, None)
            if isinstance(inner, list):
                found += _import_time_statements(
                    [s for s in inner if isinstance(s, ast.stmt)]
                    + [s for h in inner if isinstance(h, ast.ExceptHandler) for s in h.body])
    return found


def _imported_names(statements: list[ast.AST], package: str) -> list[str]:
    """Absolute names of the modules that `statements` import (`package`: the dotted
    package of the module, for relative imports)."""
    names: list[str] = []
    for node in statements:
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split('.') if package else []
                base = parts[:len(parts) - node.level + 1]
                prefix = '.'.join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ''
            names.append(prefix)
            names += [f'{prefix}.{alias.name}' for alias in node.names]
    return names


@functools.lru_cache(maxsize=None)
def _product_imports(module: str) -> frozenset[str]:
    """What importing `module` of andor_planner imports (read from the source tree, which
    the installed package is built from): the import-time imports of it and of the
    packages above it, which run first."""
    parts = module.split('.')
    found: set[str] = set()
    for depth in range(1, len(parts) + 1):
        base = os.path.join(SOURCE_ROOT, *parts[:depth])
        is_package = os.path.isfile(os.path.join(base, '__init__.py'))
        path = os.path.join(base, '__init__.py') if is_package else f'{base}.py'
        tree = _parse(path) if os.path.isfile(path) else None
        if tree is not None:
            package = '.'.join(parts[:depth] if is_package else parts[:depth - 1])
            found.update(_imported_names(_import_time_statements(tree.body), package))
    return frozenset(found)


@functools.lru_cache(maxsize=None)
def _test_imports(path: str) -> frozenset[str]:
    """What the test module (or helper) at `path` imports, anywhere in it: a test's own
    import runs with the test. A helper beside it is named by its path."""
    tree = _parse(path)
    found: set[str] = set()
    for imported in _imported_names(list(ast.walk(tree)) if tree else [], ''):
        helper = os.path.join(os.path.dirname(path), f'{imported.split(".")[0]}.py')
        found.add(helper if os.path.isfile(helper) else imported)
    return frozenset(found)


@functools.lru_cache(maxsize=None)
def _needs_ros(path: str) -> bool:
    """Whether the test module at `path` imports ROS: itself, or through the helpers and
    the modules of andor_planner it imports (followed to the end, cycles and all)."""
    seen: set[str] = set()
    todo = [path]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        if os.path.isabs(current):
            todo += _test_imports(current)
        elif _is_ros_package(current):
            return True
        elif current.split('.')[0] == 'andor_planner':
            todo += _product_imports(current)
    return False


def _declared_marks(tree: ast.Module) -> set[str]:
    """The tiers a module's own ``pytestmark = ...`` names."""
    marks: set[str] = set()
    for statement in tree.body:
        if isinstance(statement, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'pytestmark' for t in statement.targets):
            for node in ast.walk(statement.value):
                if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute) \
                        and node.value.attr == 'mark' and node.attr in TIERS:
                    marks.add(node.attr)
    return marks


@functools.lru_cache(maxsize=None)
def module_tiers(path: str) -> frozenset[str]:
    """The tiers every test of the test module at `path` has."""
    tiers: set[str] = set()
    relative = os.path.relpath(path, TEST_ROOT).split(os.sep)
    if len(relative) > 1 and relative[0] in FOLDER_TIERS:
        tiers.add(FOLDER_TIERS[relative[0]])
    if _needs_ros(path):
        tiers.add('ros')
    tree = _parse(path)
    if tree is not None:
        tiers |= _declared_marks(tree)
    return frozenset(tiers)


def _names_in(expression: str) -> set[str]:
    return set(re.findall(r'[\w:+\-.\[\]\\/]+', expression)) - {'and', 'or', 'not'}


@functools.lru_cache(maxsize=None)
def _can_match(expression: str, tiers: frozenset[str]) -> bool:
    """Whether some test having (at least) `tiers` can match the ``-m`` expression: tests
    may carry more marks than their module's, never fewer, so every other name may be
    either. When in doubt: True (the module is collected and pytest decides)."""
    try:
        from _pytest.mark.expression import Expression
        compiled = Expression.compile(expression)
    except Exception:       # a pytest without this module, or an expression pytest rejects
        return True
    free = sorted(_names_in(expression) - tiers)
    if len(free) > 12:
        return True
    for values in itertools.product((False, True), repeat=len(free)):
        chosen = dict(zip(free, values))
        if compiled.evaluate(lambda name, **kwargs: name in tiers or chosen.get(name, False)):
            return True
    return False


def _is_test_module(path: str) -> bool:
    name = os.path.basename(path)
    return name.endswith('.py') and (name.startswith('test_') or name.endswith('_test.py'))


def _folder_can_match(folder: str, expression: str) -> bool:
    for parent, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(parent, name)
            if _is_test_module(path) and _can_match(expression, module_tiers(path)):
                return True
    return False


def pytest_ignore_collect(collection_path, config) -> Optional[bool]:
    """Leave out, unimported, the modules (and folders) no test of which the ``-m``
    expression can select."""
    expression = config.getoption('markexpr', '')
    path = str(collection_path)
    if not expression or not path.startswith(TEST_ROOT + os.sep):
        return None
    if os.path.isdir(path):
        return None if _folder_can_match(path, expression) else True
    if _is_test_module(path) and not _can_match(expression, module_tiers(path)):
        return True
    return None


class RosRefused(RuntimeError):
    """rclpy was imported in a run without the ros tier."""


class _RefuseRos(importlib.abc.MetaPathFinder):
    """Fails every import of a ROS package (a RuntimeError, so that no ``except
    ImportError`` fallback hides it)."""

    def find_spec(self, name, path=None, target=None):
        if _is_ros_package(name):
            raise RosRefused(
                f'{name} was imported in a run without the ros tier: the module importing '
                'it needs ROS; mark it `pytestmark = pytest.mark.ros` (docs/testing.md)')
        return None


def pytest_configure(config) -> None:
    """Refuse ROS in a run whose expression leaves out every test that needs it."""
    expression = config.getoption('markexpr', '')
    if expression and not _can_match(expression, frozenset({'ros'})):
        if any(_is_ros_package(name) for name in sys.modules):
            return      # loaded before us (a plugin): nothing to guard any more
        sys.meta_path.insert(0, _RefuseRos())
        os.environ['RMW_IMPLEMENTATION'] = NO_MIDDLEWARE


def pytest_collection_modifyitems(items) -> None:
    """Give every test the tiers of its module, and `slow` to those listed in SLOW."""
    for item in items:
        path = str(item.path)
        if not _is_test_module(path):
            continue
        tiers = set(module_tiers(path))
        name = getattr(item, 'originalname', item.name)
        if f'{os.path.relpath(path, TEST_ROOT)}::{name}'.replace(os.sep, '/') in SLOW:
            tiers.add('slow')
        for tier in sorted(tiers):
            item.add_marker(getattr(pytest.mark, tier))

"""The package's shape: one concept per room, so no room may grow past what one reader holds.

Limits (the same figures `radon` reports): a module under andor_planner/ at most 600 lines, a
class at most 400 lines, a function or method at most cyclomatic complexity 20. A few rooms
have a tighter limit of their own (`CLASS_LIMITS`). Fast: it parses the sources, runs nothing.
"""
import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PACKAGE = os.path.join(ROOT, 'andor_planner')

MODULE_LINES = 600
CLASS_LINES = 400
COMPLEXITY = 20
#: Tighter limits for single classes, keyed by (path under the checkout, class name). The node
#: only wires parameters and endpoints to a Session; its rooms (state out, switches, answers)
#: live in modules of their own.
CLASS_LIMITS = {
    ('andor_planner/ros/planner_node.py', 'PlannerNode'): 300,
}


def _sources() -> list[tuple[str, str]]:
    found = []
    for folder, dirs, files in os.walk(PACKAGE):
        dirs[:] = sorted(d for d in dirs if d != '__pycache__')
        for name in sorted(files):
            if name.endswith('.py'):
                path = os.path.join(folder, name)
                with open(path, encoding='utf-8') as stream:
                    found.append((os.path.relpath(path, ROOT), stream.read()))
    return found


def _functions(blocks):
    """Every function, method and closure radon found, each once (its top-level list already
    holds the methods of every class beside the class itself)."""
    for block in blocks:
        if not hasattr(block, 'methods'):
            yield block
            yield from _functions(block.closures)


def _size_offenders() -> list[str]:
    out = []
    for path, text in _sources():
        lines = len(text.splitlines())
        if lines > MODULE_LINES:
            out.append(f'{path}: module of {lines} lines (limit {MODULE_LINES})')
        for node in ast.walk(ast.parse(text, path)):
            if isinstance(node, ast.ClassDef):
                span = node.end_lineno - node.lineno + 1
                limit = CLASS_LIMITS.get((path, node.name), CLASS_LINES)
                if span > limit:
                    out.append(f'{path}:{node.lineno}: class {node.name} of {span} lines '
                               f'(limit {limit})')
    return out


def _complexity_offenders(cc_visit) -> list[str]:
    out = []
    for path, text in _sources():
        for block in _functions(cc_visit(text)):
            if block.complexity > COMPLEXITY:
                out.append(f'{path}:{block.lineno}: {block.fullname} has cyclomatic '
                           f'complexity {block.complexity} (limit {COMPLEXITY})')
    return out


def _fail_listing(offenders: list[str]) -> str:
    return ('rooms too big (split them by concept, see docs/architecture.md):\n  '
            + '\n  '.join(offenders))


def test_the_limits_see_every_module():
    paths = [path for path, _ in _sources()]
    assert 'andor_planner/core/planner.py' in paths
    assert 'andor_planner/ros/planner_node.py' in paths
    for path, _ in CLASS_LIMITS:
        assert path in paths, f'{path} is named in CLASS_LIMITS but does not exist'


def test_no_module_or_class_exceeds_its_lines():
    offenders = _size_offenders()
    assert not offenders, _fail_listing(offenders)


def test_no_function_exceeds_the_complexity_limit():
    # Only this check needs radon (scripts/setup_venv.sh installs it).
    cc_visit = pytest.importorskip('radon.complexity').cc_visit
    offenders = _complexity_offenders(cc_visit)
    assert not offenders, _fail_listing(offenders)

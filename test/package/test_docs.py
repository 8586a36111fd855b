"""The docs against the code: modules, endpoints, events, codes, diagnostics keys, limits.

Fast and ROS-free: the code is read with ast (nothing of the package is imported, so no
rclpy), the docs as text. A module, an endpoint, an event action, a rejection code or a
diagnostics key that the code has and the docs lack fails here, and so does a limit a doc
shows with a value other than its constant's.
"""
from __future__ import annotations

import ast
import operator
import os
import re
import xml.etree.ElementTree as ET
from typing import Any

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PACKAGE = os.path.join(ROOT, 'andor_planner')
DOCS = os.path.join(ROOT, 'docs')


def read(*parts: str) -> str:
    with open(os.path.join(ROOT, *parts), encoding='utf-8') as stream:
        return stream.read()


def module_files() -> list[str]:
    """Every module file of the package, relative to andor_planner/ (packages' __init__
    files aside: they only make the folders packages)."""
    found = []
    for folder, dirs, files in os.walk(PACKAGE):
        dirs[:] = sorted(d for d in dirs if not d.startswith(('.', '__')))
        for name in sorted(files):
            if name.endswith('.py') and name != '__init__.py':
                found.append(os.path.relpath(os.path.join(folder, name), PACKAGE))
    return found


def all_docs() -> dict[str, str]:
    texts = {'README.md': read('README.md')}
    for name in sorted(os.listdir(DOCS)):
        if name.endswith('.md'):
            texts[f'docs/{name}'] = read('docs', name)
    return texts


# ---- constants, evaluated from the source ----------------------------------------------

_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
              ast.FloorDiv: operator.floordiv, ast.Div: operator.truediv}


def _evaluate(node: ast.AST, known: dict[str, Any]) -> Any:
    """The value of a constant expression: literals, names defined before, + - * / //."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name) and node.id in known:
        return known[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_evaluate(node.left, known),
                                         _evaluate(node.right, known))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_evaluate(node.operand, known)
    if isinstance(node, (ast.Tuple, ast.List)):
        return tuple(_evaluate(e, known) for e in node.elts)
    if isinstance(node, ast.Dict):
        return {_evaluate(k, known): _evaluate(v, known) for k, v in zip(node.keys, node.values)}
    raise ValueError(ast.dump(node))


def module_constants(relative: str) -> dict[str, Any]:
    """A module's top-level constants (names assigned once, at module level, to a constant
    expression), evaluated without importing the module."""
    tree = ast.parse(read('andor_planner', relative))
    known: dict[str, Any] = {}
    for statement in tree.body:
        if isinstance(statement, ast.AnnAssign) and statement.value is not None:
            targets, value = [statement.target], statement.value
        elif isinstance(statement, ast.Assign):
            targets, value = statement.targets, statement.value
        else:
            continue
        for target in targets:
            if isinstance(target, ast.Name):
                try:
                    known[target.id] = _evaluate(value, known)
                except (ValueError, TypeError, KeyError):
                    pass
    return known


def package_constants() -> dict[str, list[tuple[str, Any]]]:
    """Every upper-case module constant of the package: name -> [(module, value)]."""
    out: dict[str, list[tuple[str, Any]]] = {}
    for relative in module_files():
        for name, value in module_constants(relative).items():
            if name.isupper() and isinstance(value, (int, float)) \
                    and not isinstance(value, bool):
                out.setdefault(name, []).append((relative, value))
    return out


INTERFACE = module_constants(os.path.join('ros', 'interface.py'))


# ---- 1. every module in docs/architecture.md --------------------------------------------

def test_every_module_is_named_in_the_architecture_doc():
    text = read('docs', 'architecture.md')
    missing = [m for m in module_files() if f'`{m}`' not in text]
    assert not missing, (f'docs/architecture.md does not name {missing}: add a row with the '
                         'module (as `folder/module.py`) and its one concept')


def test_the_architecture_doc_names_no_module_that_is_gone():
    text = read('docs', 'architecture.md')
    named = set(re.findall(r'`((?:core|ros|web)/[a-z_]+\.py|[a-z_]+\.py)`', text))
    gone = sorted(n for n in named if '/' in n and n not in module_files())
    assert not gone, f'docs/architecture.md names modules that do not exist: {gone}'


# ---- 2. ros_interface.md against the code's tables ---------------------------------------

def doc_rows(text: str) -> dict[str, list[str]]:
    """Markdown table rows keyed by their first cell's backticked text."""
    rows: dict[str, list[str]] = {}
    for line in text.splitlines():
        match = re.match(r'\|\s*`([^`]+)`\s*\|(.*)\|\s*$', line)
        if match:
            rows.setdefault(match.group(1), []).append(match.group(2))
    return rows


def section(text: str, heading: str, subsections: bool = True) -> str:
    """The text of one section, from its heading to the next heading of its level or
    above (with `subsections` False: to the next heading of any level). Lines in fenced
    code blocks are never headings."""
    start = text.index(heading) + len(heading)
    level = len(heading) - len(heading.lstrip('#')) if subsections else 6
    fence = False
    position = start
    for line in text[start:].splitlines(keepends=True):
        if line.startswith('```'):
            fence = not fence
        elif not fence and re.match(r'#{1,%d} ' % level, line):
            return text[start:position]
        position += len(line)
    return text[start:]


def endpoints() -> list[tuple[str, str, str, str, str]]:
    tree = ast.parse(read('andor_planner', 'ros', 'interface.py'))
    for statement in tree.body:
        if isinstance(statement, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'ENDPOINTS' for t in statement.targets):
            return list(_evaluate(statement.value, INTERFACE))
    raise AssertionError('ros/interface.py has no ENDPOINTS table')


def test_the_endpoint_table_covers_every_endpoint_constant():
    names = {row[0] for row in endpoints()}
    # Every name constant of the module (a str that is not the node's own name) is an
    # endpoint: a topic added to interface.py without a row here fails.
    topic_constants = {c for c, value in INTERFACE.items()
                       if isinstance(value, str) and c.isupper()
                       and c not in ('NODE_NAME', 'DEFAULT_PLANNER', 'NEXT_ACTION')}
    assert len(topic_constants) >= 15, sorted(topic_constants)
    missing = {c for c in topic_constants if INTERFACE[c] not in names}
    assert not missing, f'interface.py: no ENDPOINTS row for {sorted(missing)}'
    assert '<agent>/' + INTERFACE['NEXT_ACTION'] in names
    assert set(INTERFACE['REPORT_TOPICS']) <= names
    for name, direction, kind, qos, meaning in endpoints():
        assert direction in ('in', 'out', 'service'), name
        assert qos == 'services_default' or qos in INTERFACE or qos.endswith('_QOS'), name
        assert meaning, name


def test_ros_interface_doc_lists_every_endpoint_as_the_code_does():
    rows = doc_rows(section(read('docs', 'ros_interface.md'), '## Topics and services',
                            subsections=False))
    for name, direction, kind, qos, _meaning in endpoints():
        shown = name if name.startswith('/') else f'~/{name}'
        assert shown in rows, f'docs/ros_interface.md: no row for {shown}'
        cells = rows[shown][0]
        assert f'| {direction} |' in f'|{cells}|', (shown, direction)
        assert f'`{kind}`' in cells, (shown, kind)
        assert f'`{qos}`' in cells, (shown, qos)
    unknown = set(rows) - {n if n.startswith('/') else f'~/{n}' for n, *_ in endpoints()}
    assert not unknown, f'docs/ros_interface.md lists endpoints the node does not have: {unknown}'


def test_the_readme_names_every_topic():
    readme = read('README.md')
    for name, direction, *_ in endpoints():
        shown = name if name.startswith('/') else f'~/{name}'
        assert f'`{shown}`' in readme, f'README.md does not name {shown}'


def test_every_event_action_is_documented_with_an_example():
    tree = ast.parse(read('andor_planner', 'ros', 'interface.py'))
    actions = None
    for statement in tree.body:
        if isinstance(statement, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'EVENT_ACTIONS' for t in statement.targets):
            actions = _evaluate(statement.value, INTERFACE)
    assert actions, 'ros/interface.py has no EVENT_ACTIONS'
    assert set(INTERFACE['REPORT_TOPICS'].values()) <= set(actions)
    # Each action is a string the code itself uses (not only this table's).
    literals: set[str] = set()
    for relative in module_files():
        if relative == os.path.join('ros', 'interface.py'):
            continue
        for node in ast.walk(ast.parse(read('andor_planner', relative))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                literals.add(node.value)
    assert not set(actions) - literals, set(actions) - literals
    events = section(read('docs', 'ros_interface.md'), '### Events')
    rows = doc_rows(events)
    for action in actions:
        assert action in rows, f'docs/ros_interface.md: no row for event action {action}'
        assert f'"action": "{action}"' in events, f'no example event of {action}'


def rejection_codes() -> list[str]:
    tree = ast.parse(read('andor_planner', 'core', 'outcomes.py'))
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name == 'RejectionCode':
            return [s.value.value for s in node.body
                    if isinstance(s, ast.Assign) and isinstance(s.value, ast.Constant)]
    raise AssertionError('core/outcomes.py has no RejectionCode')


def test_every_rejection_code_is_documented_with_an_example_reason():
    events = section(read('docs', 'ros_interface.md'), '### Events')
    table = events[events.index('Rejection codes'):]
    rows = doc_rows(table)
    codes = rejection_codes()
    assert len(codes) > 10
    for code in codes:
        assert code in rows, f'docs/ros_interface.md: no row for rejection code {code}'
        meaning, example = rows[code][0].rsplit('|', 1)
        assert meaning.strip() and example.strip(), code
    stale = set(rows) - set(codes)
    assert not stale, f'codes in the doc that RejectionCode does not have: {stale}'


def diagnostics_keys() -> list[str]:
    tree = ast.parse(read('andor_planner', 'ros', 'diagnostics.py'))
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'values' for t in node.targets) \
                and isinstance(node.value, ast.Dict):
            return [k.value for k in node.value.keys if isinstance(k, ast.Constant)]
    raise AssertionError('ros/diagnostics.py builds no `values` dict')


def test_every_diagnostics_key_is_documented_with_an_example():
    rows = doc_rows(section(read('docs', 'ros_interface.md'), '### Diagnostics',
                            subsections=False))
    keys = diagnostics_keys()
    assert len(keys) > 15
    for key in keys:
        assert key in rows, f'docs/ros_interface.md: no row for diagnostics key {key}'
        assert rows[key][0].count('|') == 1, f'{key}: want | meaning | example |'
    assert not set(rows) - set(keys), set(rows) - set(keys)


# ---- 3. limits: one home, the docs and the XML checked against it ------------------------

_SCALE = {'KiB': 1024, 'MiB': 1024 ** 2, 'ms': 0.001, 's': 1}
#: A value a doc shows, tagged with its constant: ``10 000 (`REPORT_QUEUE_DEPTH`)``,
#: ``64 KiB (`MAX_REPORT_BYTES`)``, ``500 characters (`MAX_REASON_LENGTH`)``.
_TAGGED = re.compile(r'(?<![\w.])(\d[\d ,]*(?:\.\d+)?)\s*([A-Za-z]+)?\s*\(`([A-Z][A-Z0-9_]+)`')


def test_every_limit_a_doc_shows_is_its_constants_value():
    constants = package_constants()
    checked = 0
    for doc, text in all_docs().items():
        for match in _TAGGED.finditer(text):
            number, unit, name = match.groups()
            if name not in constants:
                # A tag of something else (`RejectionCode`, a profile name): not a value.
                assert not name.startswith(('MAX_', 'ANSWER_')) and \
                    not name.endswith('_DEPTH'), f'{doc}: {name} is no constant of the package'
                continue
            value = float(number.replace(' ', '').replace(',', '').replace('\u202f', ''))
            value *= _SCALE.get(unit or '', 1)
            homes = constants[name]
            assert any(abs(value - v) < 1e-9 for _, v in homes), \
                f'{doc}: {match.group(0)!r} but {name} is {homes}'
            checked += 1
    assert checked >= 10


#: Renderings of the queue limits that a doc must tag with their constant's name (a graph
#: of "10 000 legs" is not a limit).
_QUEUE_LIMITS = ('REPORT_QUEUE_DEPTH', 'EVENTS_QUEUE_DEPTH', 'ANSWER_WINDOW')
_NOT_A_LIMIT = re.compile(r'[ -]?(legs?|arcs?|entries|nodes|items|offers|instances|-leg)\b')


def test_queue_limits_appear_in_docs_only_with_their_constant():
    renderings = set()
    for name in _QUEUE_LIMITS:
        value = INTERFACE[name]
        renderings |= {str(value), f'{value:,}', f'{value:,}'.replace(',', ' ')}
    pattern = re.compile(r'(?<![\d.,])(' + '|'.join(sorted(map(re.escape, renderings),
                                                           key=len, reverse=True))
                         + r')(?![\d])')
    untagged = []
    for doc, text in all_docs().items():
        if doc == 'docs/performance.md':
            continue        # generated figures: a run's sizes, not the limits
        for match in pattern.finditer(text):
            after = text[match.end():match.end() + 40]
            if re.match(r'\s*([A-Za-z]+\s*)?\(`[A-Z_]+`', after) or _NOT_A_LIMIT.match(after):
                continue
            line = text.count('\n', 0, match.start()) + 1
            untagged.append(f'{doc}:{line}: {text[match.start():match.end() + 30]!r}')
    assert not untagged, ('queue limits shown without their constant (write e.g. '
                          '"10 000 (`REPORT_QUEUE_DEPTH`)"):\n' + '\n'.join(untagged))


def test_the_node_profiles_hold_as_many_reports_as_the_report_queue():
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(os.path.join(ROOT, 'config', 'fastdds_node.xml')).getroot()
    limits = root.find('p:data_reader/p:topic/p:resourceLimitsQos', ns)
    depth = str(INTERFACE['REPORT_QUEUE_DEPTH'])
    assert limits.find('p:max_samples', ns).text == depth
    assert limits.find('p:max_samples_per_instance', ns).text == depth


@pytest.mark.parametrize('doc', sorted(all_docs()))
def test_docs_carry_no_issue_numbers_or_times_of_day(doc):
    text = all_docs()[doc]
    found = re.findall(r'\bissues? \d+\b|\b(?:this|the) (?:morning|afternoon|evening)\b'
                       r"|\bthe morning's\b|\b\d{1,2}:\d{2} UTC\b", text, re.IGNORECASE)
    assert not found, f'{doc}: {found}'

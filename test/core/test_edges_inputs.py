"""Files and payloads at the edges, in the core: reading never blocks and is bounded, a
file that is not a graph file is described and never quoted, lower graphs stay inside the
top graph's folder, error messages never build the repr of an unbounded value, and every
name that loads can be reported (names and scopes are checked at load with the report
path's rule)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc

import pytest

from andor_planner.core.agents import AgentsFileError, load_agents_file, MAX_AGENTS_FILE_BYTES
from andor_planner.core.graph import check_graph, load_graph
from andor_planner.core.planner import HYPERARC, NODE
from andor_planner.core.problems import GraphLoadError
from andor_planner.core.reports import (MAX_JSON_NESTING, MAX_NAME_LENGTH, MAX_SCOPE_LENGTH,
                                        parse_report)
from andor_planner.core.session import Session

from planner_snapshots import finishes, write_file

GOOD = 'G 3 r\nr 0\na 1\nb 2\nh0 2 r 1 {lower}\na\nb\n'


def errors(path: str, **options) -> list:
    graph, problems = check_graph(path, **options)
    assert graph is None
    return [p for p in problems if p.is_error]


def release(pipe) -> callable:
    return lambda: os.close(os.open(pipe, os.O_WRONLY | os.O_NONBLOCK))


# ----------------------------------------------------------------------------------------
# 2. reading never blocks, and is bounded
def test_a_pipe_as_graph_file_is_refused_unopened(tmp_path):
    pipe = tmp_path / 'Top.txt'
    os.mkfifo(pipe)
    [error] = finishes(lambda: errors(str(pipe)), unblock=release(pipe))
    assert 'named pipe (FIFO), not a regular file' in error.message


def test_a_pipe_as_lower_graph_is_refused_not_reported_missing(tmp_path):
    top = write_file(tmp_path, 'Top.txt', GOOD.format(lower='Pipe'))
    os.mkfifo(tmp_path / 'Pipe.txt')
    [error] = finishes(lambda: errors(top), unblock=release(tmp_path / 'Pipe.txt'))
    assert error.file.endswith('Pipe.txt') and 'named pipe' in error.message


@pytest.mark.parametrize('kind', ['pipe', 'device', 'directory', 'too large'])
def test_an_agents_file_that_cannot_be_read_is_refused_unread(tmp_path, kind):
    path = tmp_path / 'agents.yaml'
    if kind == 'pipe':
        os.mkfifo(path)
    elif kind == 'device':
        path = '/dev/zero'
    elif kind == 'directory':
        path.mkdir()
    else:
        path.write_bytes(b'#' * (MAX_AGENTS_FILE_BYTES + 1))
    says = {'pipe': 'named pipe', 'device': 'character device', 'directory': 'a directory',
            'too large': f'above the limit of {MAX_AGENTS_FILE_BYTES} bytes'}[kind]

    def load():
        with pytest.raises(AgentsFileError, match='cannot read|above the limit') as raised:
            load_agents_file(str(path))
        return str(raised.value)
    assert says in finishes(load, unblock=release(path) if kind == 'pipe' else None)


# ----------------------------------------------------------------------------------------
# 3. nothing of a file that is not a graph file is quoted
SECRETS = {
    '.env': 'AWS_SECRET_ACCESS_KEY=wJalrXUtnFEMIK7MDENGbPxRfiCYsecret\nDB_PASSWORD=hunter2x\n'
            'API_TOKEN=ghp_abcdefghijklmnop\n',
    'PEM key': '-----BEGIN OPENSSH PRIVATE KEY-----\nb3BlbnNzaC1rZXktdjEAAAAABG5vbmUAAA\n'
               'AAAAABAAAAMwAAAAtzc2gtZWQyNTUxOQ\n-----END OPENSSH PRIVATE KEY-----\n',
    'netrc': 'machine example.com login alice password s3cr3tpass\n',
    'JSON': '{"password": "correcthorsebattery", "user": "bob"}\n',
    'hosts': '127.0.0.1 localhost\n10.0.0.7 vault.internal\n',
    'shell': '#!/bin/sh\nexport SECRET=topsecretvalue\ncurl -u admin:pw https://x\n',
}


@pytest.mark.parametrize('kind', sorted(SECRETS))
def test_a_file_that_is_not_a_graph_file_is_one_error_quoting_nothing(tmp_path, kind):
    path = write_file(tmp_path, 'graph_file', SECRETS[kind])
    [error] = errors(path)
    assert error.message.startswith('not an AND/OR graph file')
    words = set(SECRETS[kind].replace('=', ' ').replace(':', ' ').split())
    assert not [w for w in words if len(w) >= 4 and w in str(error)], str(error)


def test_errors_of_a_graph_file_quote_only_the_offending_token_cut_short(tmp_path):
    secret = 'Zq' + 'x' * 200
    path = write_file(tmp_path, 'G.txt', f'G 3 r\nr 0\na 1\nb 2\nh0 2 r 1 -\na\nb\n'
                      f'h1 two r 1 - {secret} neighbour_word\n')
    problems = errors(path)
    text = '\n'.join(str(p) for p in problems)
    assert "'h1'" in text and 'neighbour_word' not in text and secret[:50] not in text
    long_name = 'n:' + 'y' * 300
    path = write_file(tmp_path, 'H.txt', f'G 2 r\nr 0\n{long_name} 1\nh0 1 r 1 -\n{long_name}\n')
    text = '\n'.join(str(p) for p in errors(path))
    assert long_name[:40] not in text and long_name[:37] + '...' in text


def test_a_lower_graph_outside_the_top_folder_is_never_read(tmp_path):
    (tmp_path / 'cell').mkdir()
    # Pipes: had either been opened, the load would block.
    os.mkfifo(tmp_path / 'Outside.txt')
    os.mkfifo(tmp_path / 'Absolute.txt')
    top = write_file(tmp_path / 'cell', 'Top.txt',
                     'G 4 r\nr 0\na 1\nb 2\nc 0\nh0 2 r 1 ../Outside\na\nb\n'
                     f'h1 1 r 1 {tmp_path / "Absolute"}\nc\n')
    problems = finishes(lambda: errors(top), unblock=lambda: [
        release(tmp_path / name)() for name in ('Outside.txt', 'Absolute.txt')])
    assert len(problems) == 2
    for problem in problems:
        assert "outside the top graph's folder" in problem.message
        assert 'it was not read' in problem.message and '--allow-lower-outside' in \
            problem.message


def test_a_link_out_of_the_top_folder_is_outside_and_allowing_it_reads_it(tmp_path):
    write_file(tmp_path / 'shared', 'Low.txt', GOOD.format(lower='-'))
    top = write_file(tmp_path / 'cell', 'Top.txt', GOOD.format(lower='Low'))
    (tmp_path / 'cell' / 'Low.txt').symlink_to(tmp_path / 'shared' / 'Low.txt')
    [error] = errors(top)
    assert 'outside' in error.message
    graph, _ = check_graph(top, allow_outside=True)
    assert [i.scope for i in graph.instances] == ['G', 'G:h0:G']
    # Inside the folder tree, ../ is fine.
    write_file(tmp_path / 'cell', 'parts/Low2.txt', GOOD.format(lower='../Sub/Low3'))
    write_file(tmp_path / 'cell', 'Sub/Low3.txt', GOOD.format(lower='-'))
    top2 = write_file(tmp_path / 'cell', 'Top2.txt', GOOD.format(lower='parts/Low2'))
    assert len(load_graph(top2).instances) == 3


# ----------------------------------------------------------------------------------------
# 4. no message builds an unbounded value; memory and depth bounded
ALIAS_BOMB = 'human:\n  - &a0 [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
    f'  - &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']\n' for i in range(1, 9))


def test_a_yaml_alias_bomb_in_the_agents_file_is_refused_at_once(tmp_path):
    path = tmp_path / 'agents.yaml'
    path.write_text(ALIAS_BOMB)
    tracemalloc.start()
    try:
        with pytest.raises(AgentsFileError, match='alias') as raised:
            load_agents_file(str(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20, f'{peak} bytes'      # expanded, it would be gigabytes
    assert str(raised.value).startswith(f'{path}:3:')


@pytest.mark.parametrize('text, says', [
    (b'agents: [robot, \xff]\n', ':1:17: the agents file is not UTF-8 text (byte 0xff)'),
    (b'secret_token_value: [unclosed\n', 'not valid YAML'),
    (b'[' * 100_000, 'not valid YAML|nested too deeply'),
    (b'\n'.join(b'key%d: 1' % i for i in range(10_000)), 'and 9995 more'),
    (b'agents: [' + b', '.join([b'[1, 2, 3]'] * 1000) + b']\n', 'agent name (a list)'),
])
def test_agents_file_errors_are_clean_and_short(tmp_path, text, says):
    path = tmp_path / 'agents.yaml'
    path.write_bytes(text)
    with pytest.raises(AgentsFileError) as raised:
        load_agents_file(str(path))
    message = str(raised.value)
    assert any(part in message for part in says.split('|')), message
    assert len(message) < 400 and 'secret_token_value' not in message


CHAIN_CHECK = """
import json, resource, sys
from andor_planner.core.graph import check_graph
graph, problems = check_graph(sys.argv[1])
print(json.dumps({'loaded': graph is not None,
                  'errors': [p.message for p in problems if p.is_error],
                  'max_rss_kib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def test_an_include_chain_20000_deep_is_refused_in_bounded_memory(tmp_path):
    """Scopes grow with the depth: building them all took 1.6 GB at this depth. The scope
    limit is checked on lengths, before anything is built (the peak memory of a process
    of its own, as the operating system counts it)."""
    depth = 20_000
    for i in range(depth):
        lower = f'L{i + 1}' if i + 1 < depth else '-'
        (tmp_path / f'L{i}.txt').write_text(f'G{i} 2 r\nr 0\nx 0\nh 1 r 1 {lower}\nx\n')
    out = subprocess.run([sys.executable, '-c', CHAIN_CHECK, str(tmp_path / 'L0.txt')],
                         capture_output=True, text=True, timeout=600, check=True)
    result = json.loads(out.stdout)
    assert not result['loaded']
    [error] = result['errors']
    assert f'a report names a scope in at most {MAX_SCOPE_LENGTH}' in error
    assert 'Use shorter graph and arc names, or fewer levels' in error
    assert result['max_rss_kib'] < 300 * 1024, f'{result["max_rss_kib"] / 1024:.0f} MiB'


@pytest.mark.parametrize('payload', ['[' * 30_000 + ']' * 30_000,
                                     '{"name":' * (MAX_JSON_NESTING + 1) + '"x"'
                                     + '}' * (MAX_JSON_NESTING + 1)])
def test_report_nesting_is_refused_before_parsing(payload):
    with pytest.raises(Exception, match=f'nested too deeply \\(more than {MAX_JSON_NESTING}'):
        parse_report(payload)
    # Brackets inside strings are text, not nesting.
    assert parse_report(json.dumps({'name': '[' * 100})) and parse_report(
        json.dumps([{'name': 'x', 'graph': '{' * 200}]))


# ----------------------------------------------------------------------------------------
# 5. every name that loads can be reported
@pytest.mark.parametrize('name, column, says', [
    ('Leg\u200b1', 4, 'U+200B (ZERO WIDTH SPACE)'),
    ('Leg\x011', 4, 'U+0001 (a control character)'),
    ('Leg\u2066x', 4, 'U+2066 (LEFT-TO-RIGHT ISOLATE)'),
])
def test_a_name_no_report_could_carry_is_a_load_error_at_its_character(tmp_path, name,
                                                                       column, says):
    path = write_file(tmp_path, 'G.txt', f'G 3 r\nr 0\n{name} 1\nb 2\nh0 2 r 1 -\n{name}\nb\n')
    found = [e for e in errors(path) if says in e.message]
    assert found and (found[0].line, found[0].column) == (3, column)
    assert 'delete the character or rename the node' in found[0].message


def test_a_name_longer_than_a_report_can_carry_is_a_load_error(tmp_path):
    name = 'n' * (MAX_NAME_LENGTH + 1)
    path = write_file(tmp_path, 'G.txt', f'G 2 r\nr 0\n{name} 1\nh0 1 r 1 -\n{name}\n')
    found = [e for e in errors(path) if 'characters long' in e.message]
    assert found and f'at most {MAX_NAME_LENGTH}' in found[0].message


def test_names_in_any_script_load_and_can_be_reported(tmp_path):
    path = write_file(tmp_path, 'Tâche.txt', 'Tâche 3 根\n根 0\nпласт 1\nβ 2\n'
                                             'h_é 2 根 1 -\nпласт\nβ\n')
    session = Session(load_graph(path))
    for kind, name in ((NODE, 'пласт'), (NODE, 'β'), (HYPERARC, 'h_é'), (NODE, '根')):
        [outcome] = session.submit(kind, json.dumps({'name': name, 'graph': 'Tâche'}))
        assert outcome.accepted, outcome.reason
    assert session.planner.solved


def write_chain(folder, depth: int, arc: str) -> str:
    for i in range(depth):
        lower = f'L{i + 1}' if i + 1 < depth else '-'
        (folder / f'L{i}.txt').write_text(f'G{i} 2 r\nr 0\nx 0\n{arc} 1 r 1 {lower}\nx\n')
    return str(folder / 'L0.txt')


def test_the_deepest_scope_that_loads_can_be_named_in_a_report(tmp_path):
    """Every level adds ':<arc>:<graph>'; at 60 characters a level, about 270 levels fit
    in a scope a report can carry, and one level more is a load error at that arc."""
    arc = 'a' * 50
    depth = 1
    while len(':'.join(['G0'] + [f'{arc}:G{i}' for i in range(1, depth + 1)])) \
            <= MAX_SCOPE_LENGTH:
        depth += 1
    (tmp_path / 'fits').mkdir()
    graph = load_graph(write_chain(tmp_path / 'fits', depth, arc))
    deepest = graph.instances[-1]
    assert MAX_SCOPE_LENGTH - 60 < len(deepest.scope) <= MAX_SCOPE_LENGTH
    session = Session(graph)
    assert session.submit(NODE, 'x')[0].accepted      # every level below becomes active
    [outcome] = session.submit(HYPERARC, json.dumps({'name': arc, 'graph': deepest.scope}))
    assert outcome.accepted, outcome.reason[:200]
    (tmp_path / 'deeper').mkdir()
    with pytest.raises(GraphLoadError) as raised:
        load_graph(write_chain(tmp_path / 'deeper', depth + 1, arc))
    [error] = raised.value.problems
    assert error.file.endswith(f'L{depth - 1}.txt') and (error.line, error.column) == (4, 58)
    assert f'{depth} level(s) below the top' in error.message

"""The `andor` command line at the edges, as a user runs it (a real process): it never
hangs on a pipe, never damages a file given as a journal, never prints a traceback or the
content of a file that is not a graph file, and replays what a journal says."""
from __future__ import annotations

import glob
import json
import os
import subprocess
import sys

import pytest

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import encode_header, read_journal
from andor_planner.core.session import Session

ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF')
#: Far more than any command here takes; a command blocked on a pipe would never end.
TIMEOUT = 60


def andor(*args: str) -> subprocess.CompletedProcess:
    out = subprocess.run([sys.executable, '-m', 'andor_planner.cli', *args],
                         capture_output=True, text=True, timeout=TIMEOUT, env=ENV)
    assert 'Traceback' not in out.stderr, out.stderr
    return out


@pytest.fixture
def flat1(tmp_path) -> str:
    return write_table(str(tmp_path / 'flat1'), 1)


# ----------------------------------------------------------------------------------------
# a pipe never blocks the command line
@pytest.mark.parametrize('where', ['graph', 'agents file', 'journal', 'replay'])
def test_a_named_pipe_anywhere_is_refused_without_hanging(tmp_path, flat1, where):
    pipe = str(tmp_path / 'pipe')
    os.mkfifo(pipe)
    args = {'graph': ['validate', pipe],
            'agents file': ['show', flat1, '--agents-file', pipe],
            'journal': ['simulate', flat1, '--journal', pipe],
            'replay': ['replay', pipe]}[where]
    out = andor(*args)
    assert out.returncode == 1
    assert 'named pipe' in out.stdout + out.stderr


# ----------------------------------------------------------------------------------------
# the journal never damages a file
def test_simulate_moves_a_file_that_is_not_a_journal_aside_byte_for_byte(tmp_path, flat1):
    notes = tmp_path / 'notes.txt'
    notes.write_bytes(b'shopping: milk, eggs')            # one line, no newline
    out = andor('simulate', flat1, '--journal', str(notes))
    assert out.returncode == 0, out.stderr
    [aside] = glob.glob(f'{notes}.not-a-journal-*')
    assert open(aside, 'rb').read() == b'shopping: milk, eggs'
    assert 'not an andor_planner journal' in out.stderr and aside in out.stderr
    assert len(read_journal(str(notes)).entries) == 8


def test_simulate_refuses_a_journal_that_is_a_symbolic_link(tmp_path, flat1):
    target = tmp_path / 'precious.txt'
    target.write_bytes(b'keep me\n')
    link = tmp_path / 'run.jsonl'
    link.symlink_to(target)
    out = andor('simulate', flat1, '--journal', str(link))
    assert out.returncode == 1
    assert 'symbolic link' in out.stderr and 'leave out --journal' in out.stderr
    assert target.read_bytes() == b'keep me\n' and link.is_symlink()


def test_simulate_refuses_a_journal_another_planner_holds(tmp_path, flat1):
    journal = tmp_path / 'run.jsonl'
    holder = Session(load_graph(flat1), journal_file=str(journal))
    try:
        assert holder.submit('node', 'Plate_initPose')[0].accepted
        before = journal.read_bytes()
        out = andor('simulate', flat1, '--journal', str(journal))
        assert out.returncode == 1
        assert 'held by another planner' in out.stderr
        assert journal.read_bytes() == before
    finally:
        holder.close()


# ----------------------------------------------------------------------------------------
# replay: clean words for whatever the journal holds
def journal_of(flat1: str, path, reports: int = 2) -> None:
    session = Session(load_graph(flat1), journal_file=str(path))
    for name in ('Plate_initPose', 'Leg1_T')[:reports]:
        assert session.submit('node', name)[0].accepted
    session.close()


def test_replay_of_a_header_with_a_bad_lower_leaves_is_a_clean_error(tmp_path, flat1):
    journal = tmp_path / 'run.jsonl'
    journal_of(flat1, journal)
    lines = journal.read_text().splitlines()
    header = json.loads(lines[0])
    header['options']['lower_leaves'] = 'whenever'
    journal.write_text('\n'.join([json.dumps(header)] + lines[1:]) + '\n')
    out = andor('replay', str(journal))
    assert out.returncode == 1
    assert "lower_leaves 'whenever' is not one of auto, report" in out.stderr


def test_replay_of_a_line_nested_100000_deep_is_a_clean_error(tmp_path, flat1):
    journal = tmp_path / 'run.jsonl'
    journal_of(flat1, journal)
    with open(journal, 'ab') as stream:
        stream.write(b'[' * 100_000 + b']' * 100_000 + b'\n')
    out = andor('replay', str(journal))
    assert out.returncode == 1 and 'nested more than 32 levels' in out.stderr


def test_replay_of_another_format_version_says_so(tmp_path):
    journal = tmp_path / 'run.jsonl'
    journal.write_text('{"schema": "andor_planner/journal/7", "graph": "G"}\n')
    out = andor('replay', str(journal))
    assert out.returncode == 1
    assert "another format version ('andor_planner/journal/7')" in out.stderr
    assert 'andor_planner/journal/1, andor_planner/journal/2' in out.stderr


def test_replay_of_another_graph_uses_the_one_check(tmp_path, flat1):
    journal = tmp_path / 'run.jsonl'
    journal_of(flat1, journal)
    two = write_table(str(tmp_path / 'two'), 2)
    out = andor('replay', str(journal), '--graph', two)
    assert out.returncode == 1 and 'was written for another graph or other options' in \
        out.stderr


def test_replay_follows_a_run_time_graph_switch(tmp_path, flat1):
    two = write_table(str(tmp_path / 'two'), 2)
    journal = tmp_path / 'run.jsonl'
    session = Session(load_graph(flat1), journal_file=str(journal))
    session.submit('node', 'Plate_initPose')
    assert session.switch_graph(load_graph(two)).accepted
    session.submit('node', '["Plate_initPose", "Leg1_T", "Leg2_T"]')
    session.close()
    state = json.loads(andor('replay', str(journal), '--json').stdout)
    assert state['graph'] == 'TableAssembly' and state['journal_entries'] == 3
    assert state['progress']['done'] == 3
    # The kept segment ends with the switch: it leads to the second graph's start.
    kept = json.loads(andor('replay', f'{journal}.1', '--json').stdout)
    assert kept['journal_entries'] == 0 and 'Leg2_T' in [i['name'] for i in kept['feasible']]


def test_replay_uses_the_agents_the_journal_recorded(tmp_path, flat1):
    agents = tmp_path / 'agents.yaml'
    agents.write_text('agents: [left, right]\ndefault: left\nassign:\n  h2: right\n')
    journal = tmp_path / 'run.jsonl'
    assert andor('simulate', flat1, '--agents-file', str(agents), '--journal',
                 str(journal)).returncode == 0
    half = tmp_path / 'half.jsonl'
    half.write_text('\n'.join(journal.read_text().splitlines()[:5]) + '\n')
    state = json.loads(andor('replay', str(half), '--json').stdout)
    agents_of = {item['name']: item['agent'] for item in state['feasible']}
    assert agents_of['h2'] == 'right' and agents_of['h1'] == 'left'
    plain = json.loads(andor('replay', str(half), '--json', '--human-suffix',
                             '_human').stdout)
    assert {item['name']: item['agent'] for item in plain['feasible']}['h2'] == 'robot'


# ----------------------------------------------------------------------------------------
# nothing of a file that is not a graph file is printed
def test_validate_of_an_env_file_prints_nothing_of_it(tmp_path):
    env = tmp_path / '.env'
    env.write_text('DATABASE_URL=postgres://admin:Sup3rS3cret@db/prod\nSECRET_KEY=abc123xyz\n')
    out = andor('validate', str(env))
    assert out.returncode == 1
    assert 'not an AND/OR graph file' in out.stdout
    for word in ('Sup3rS3cret', 'SECRET_KEY', 'abc123xyz', 'DATABASE_URL', 'postgres'):
        assert word not in out.stdout + out.stderr


def test_a_lower_graph_outside_needs_allow_lower_outside(tmp_path):
    (tmp_path / 'shared').mkdir()
    write_table(str(tmp_path / 'shared'), 1)
    top = tmp_path / 'cell' / 'Top.txt'
    top.parent.mkdir()
    top.write_text('Top 3 r\nr 0\na 0\nb 0\nh0 2 r 1 ../shared/TableAssembly\na\nb\n')
    out = andor('validate', str(top))
    assert out.returncode == 1
    assert "outside the top graph's folder" in out.stdout and 'Plate_initPose' not in \
        out.stdout
    allowed = andor('validate', str(top), '--allow-lower-outside')
    assert allowed.returncode == 0, allowed.stdout
    assert andor('plan', str(top), '--allow-lower-outside').returncode == 0


def test_an_agents_file_that_is_not_utf8_is_a_clean_error(tmp_path, flat1):
    agents = tmp_path / 'agents.yaml'
    agents.write_bytes(b'agents: [left, r\xe9ght]\n')
    out = andor('show', flat1, '--agents-file', str(agents))
    assert out.returncode == 1 and 'not UTF-8 text' in out.stderr and ':1:17:' in out.stderr


def test_an_agents_file_alias_bomb_is_refused_at_once(tmp_path, flat1):
    agents = tmp_path / 'agents.yaml'
    agents.write_text('human:\n  - &a0 [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
        f'  - &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']\n' for i in range(1, 9)))
    out = andor('plan', flat1, '--agents-file', str(agents))
    assert out.returncode == 1 and 'alias' in out.stderr and len(out.stderr) < 300


def test_the_header_encoder_is_what_simulate_writes(tmp_path, flat1):
    """The journal the command line writes is the format journal.py defines."""
    journal = tmp_path / 'run.jsonl'
    assert andor('simulate', flat1, '--journal', str(journal)).returncode == 0
    header = read_journal(str(journal)).header
    assert journal.read_bytes().split(b'\n')[0] + b'\n' == encode_header(header)

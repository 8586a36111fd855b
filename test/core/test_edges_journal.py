"""The journal at the edges, through `Session` (what the node and `andor simulate` use):
it never damages a file that is not its own, one planner holds it at a time, it never
blocks, it follows a run-time graph switch, and a reset starts a new segment so a start-up
replays only the current run."""
from __future__ import annotations

import glob
import json
import os
import subprocess
import sys

import pytest

from andor_planner.core.agents import AgentConfig
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import (GraphEntry, JournalLocked, read_journal, ResetEntry,
                                        SCHEMA_JOURNAL)
from andor_planner.core.planner import HYPERARC, NODE
from andor_planner.core.session import Session

from planner_snapshots import finishes, snapshot

N, H = NODE, HYPERARC
START = [(N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose')]


@pytest.fixture
def one_leg(tmp_path):
    return load_graph(write_table(tmp_path / 'one', 1))


def report_all(session: Session, reports) -> None:
    for kind, name in reports:
        assert session.submit(kind, name)[0].accepted, name


# ----------------------------------------------------------------------------------------
# 1. never damages a file
NOT_JOURNALS = {
    'one line of text': b'remember to water the plants\n',
    'one line, no newline': b'remember to water the plants',
    'a JSON object': b'{"hello": "world"}\n{"op": "undo"}\n',
    'whitespace': b'\n   \n\t\n',
    'binary': bytes(range(256)) * 40,
    'a long text': b''.join(b'line %d of some notes\n' % i for i in range(5000)),
    'a torn header of ours': b'{"schema":"andor_planner/journal/2","gra',
}


@pytest.mark.parametrize('what', sorted(NOT_JOURNALS))
def test_a_file_that_is_not_a_journal_is_moved_aside_byte_for_byte(tmp_path, one_leg, what):
    journal = tmp_path / 'notes.txt'
    journal.write_bytes(NOT_JOURNALS[what])
    logs: list[str] = []
    session = Session(one_leg, journal_file=str(journal), log=logs.append)
    assert session.journal_error is None and session.replayed == 0
    [aside] = glob.glob(f'{journal}.not-a-journal-*')
    assert open(aside, 'rb').read() == NOT_JOURNALS[what], 'the file was changed'
    assert len(logs) == 1 and 'not an andor_planner journal' in logs[0] and aside in logs[0]
    report_all(session, START[:1])
    session.close()
    assert json.loads(journal.read_text().splitlines()[0])['schema'] == SCHEMA_JOURNAL


def test_an_empty_file_is_taken_as_a_journal_just_begun(tmp_path, one_leg):
    """A planner killed between creating the journal and writing its header leaves an
    empty file: there is nothing in it to keep."""
    journal = tmp_path / 'run.journal'
    journal.write_bytes(b'')
    session = Session(one_leg, journal_file=str(journal))
    report_all(session, START[:2])
    session.close()
    assert not glob.glob(f'{journal}.*') and len(read_journal(str(journal)).entries) == 2


@pytest.mark.parametrize('dangling', [False, True])
def test_a_symbolic_link_as_journal_is_refused_and_its_target_untouched(tmp_path, one_leg,
                                                                        dangling):
    target = tmp_path / 'precious.txt'
    if not dangling:
        target.write_bytes(b'someone else\'s file\n')
    link = tmp_path / 'run.journal'
    link.symlink_to(target)
    session = Session(one_leg, journal_file=str(link))
    assert 'symbolic link' in session.journal_error and 'name the file itself' in \
        session.journal_error
    assert not session.submit(N, 'Leg1_T')[0].accepted
    session.close()
    assert link.is_symlink()
    if dangling:
        assert not target.exists(), 'the link was followed to create its target'
    else:
        assert target.read_bytes() == b'someone else\'s file\n'


def test_a_named_pipe_as_journal_is_refused_without_blocking(tmp_path, one_leg):
    pipe = tmp_path / 'run.journal'
    os.mkfifo(pipe)

    def unblock():
        os.close(os.open(pipe, os.O_WRONLY | os.O_NONBLOCK))
    session = finishes(lambda: Session(one_leg, journal_file=str(pipe)), unblock=unblock)
    assert 'not a regular file' in session.journal_error and 'named pipe' in \
        session.journal_error
    session.close()
    assert not glob.glob(f'{pipe}.*'), 'a pipe was renamed'


# ----------------------------------------------------------------------------------------
# 2. one planner per journal
def test_a_second_session_on_a_held_journal_is_refused(tmp_path, one_leg):
    journal = tmp_path / 'run.journal'
    first = Session(one_leg, journal_file=str(journal))
    report_all(first, START[:2])
    on_disk = journal.read_bytes()
    with pytest.raises(JournalLocked, match='held by another planner'):
        Session(one_leg, journal_file=str(journal))
    assert journal.read_bytes() == on_disk
    report_all(first, START[2:3])                  # the holder goes on
    first.close()
    second = Session(one_leg, journal_file=str(journal))   # free once let go
    assert second.replayed == 3
    second.close()


HOLDER = '''
import sys
from andor_planner.core.graph import load_graph
from andor_planner.core.session import Session
session = Session(load_graph(sys.argv[1]), journal_file=sys.argv[2])
assert session.submit('node', 'Plate_initPose')[0].accepted
print('holding', flush=True)
sys.stdin.readline()
session.close()
'''


def test_a_journal_held_by_another_process_is_refused(tmp_path):
    top = write_table(tmp_path / 'one', 1)
    journal = tmp_path / 'run.journal'
    holder = subprocess.Popen([sys.executable, '-c', HOLDER, top, str(journal)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'holding'
        on_disk = journal.read_bytes()
        with pytest.raises(JournalLocked, match='held by another planner'):
            Session(load_graph(top), journal_file=str(journal))
        assert journal.read_bytes() == on_disk and not glob.glob(f'{journal}.*')
    finally:
        holder.communicate('\n', timeout=60)
    again = Session(load_graph(top), journal_file=str(journal))
    assert again.replayed == 1
    again.close()


# ----------------------------------------------------------------------------------------
# 6. segments at each reset, graph switches, agents
def test_a_reset_starts_a_new_segment_and_a_restart_replays_only_it(tmp_path, one_leg):
    journal = tmp_path / 'run.journal'
    session = Session(one_leg, journal_file=str(journal))
    report_all(session, START)
    assert session.reset().accepted
    report_all(session, START[:1])
    assert session.reset().accepted
    report_all(session, START[:3])
    expected = snapshot(session.planner)
    session.close()

    first, second = read_journal(f'{journal}.1'), read_journal(f'{journal}.2')
    assert len(first.entries) == 5 and isinstance(first.entries[-1], ResetEntry)
    assert len(second.entries) == 2 and isinstance(second.entries[-1], ResetEntry)
    current = read_journal(str(journal))
    assert (first.header.segment, second.header.segment, current.header.segment) == (1, 2, 3)
    assert len(current.entries) == 3
    again = Session(one_leg, journal_file=str(journal))
    assert again.replayed == 3 and snapshot(again.planner) == expected
    again.close()


def test_a_reset_whose_segment_cannot_start_keeps_one_file(tmp_path, one_leg, monkeypatch):
    """No hard links here (some file systems): the journal goes on in one file, which
    replays the same."""
    journal = tmp_path / 'run.journal'
    logs: list[str] = []
    session = Session(one_leg, journal_file=str(journal), log=logs.append)
    report_all(session, START[:2])

    def no_link(source, target):
        raise OSError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'link', no_link)
    assert session.reset().accepted
    monkeypatch.undo()
    report_all(session, START[:1])
    expected = snapshot(session.planner)
    session.close()
    assert any('goes on in one file' in line for line in logs)
    assert sorted(os.listdir(tmp_path)) == ['one', 'run.journal'], 'a staged file was left'
    again = Session(one_leg, journal_file=str(journal))
    assert snapshot(again.planner) == expected and again.replayed == 4
    again.close()


def test_a_graph_switch_is_in_the_journal_and_a_restart_resumes_on_it(tmp_path):
    top_one, top_two = write_table(tmp_path / 'one', 1), write_table(tmp_path / 'two', 2)
    one, two = load_graph(top_one), load_graph(top_two)
    journal = tmp_path / 'run.journal'
    session = Session(one, journal_file=str(journal))
    report_all(session, START[:2])
    planner = session.planner_for(two)        # the node builds it off its executor
    switched = session.switch_graph(two, planner)
    assert switched.accepted and session.planner is planner and session.graph is two
    assert session.planner.accepted_count == 0
    report_all(session, START[:3])
    expected = snapshot(session.planner)
    session.close()
    kept = read_journal(f'{journal}.1')
    assert isinstance(kept.entries[-1], GraphEntry) and kept.entries[-1].graph.hash == \
        two.content_hash

    # Started again with the first graph on its command line: resumes on the second.
    logs: list[str] = []
    again = Session(load_graph(top_one), journal_file=str(journal), log=logs.append)
    assert again.graph.content_hash == two.content_hash
    assert again.replayed == 3 and snapshot(again.planner) == expected
    assert len(logs) == 1 and 'resuming on graph' in logs[0] and 'switched to' in logs[0]
    again.close()
    # With the second graph on the command line: the same, and nothing to say.
    logs.clear()
    same = Session(two, journal_file=str(journal), log=logs.append)
    assert snapshot(same.planner) == expected and logs == []
    same.close()
    # A graph the run never used: another run's journal, moved aside.
    three = load_graph(write_table(tmp_path / 'three', 3))
    other = Session(three, journal_file=str(journal), log=logs.append)
    assert other.replayed == 0 and 'another graph' in logs[-1]
    other.close()


def test_a_planner_built_ahead_of_a_switch_catches_up_with_the_session(tmp_path):
    """The node builds the switched-to planner on a thread of its own while the session
    goes on answering: reports and an agent leaving in the meantime must not make the
    revision go back, nor bring the agent back."""
    one, two = (load_graph(write_table(tmp_path / name, legs))
                for name, legs in (('one', 1), ('two', 2)))
    journal = tmp_path / 'run.journal'
    session = Session(one, journal_file=str(journal))
    planner = session.planner_for(two)
    report_all(session, START[:2])
    assert session.set_availability('human', False, 'on a break').accepted
    revision = session.planner.revision
    assert session.switch_graph(two, planner).accepted
    assert session.planner.revision == revision + 1
    assert session.planner.unavailable_agents == {'human': 'on a break'}
    report_all(session, START[:1])
    expected = snapshot(session.planner), session.planner.revision
    session.close()
    again = Session(load_graph(write_table(tmp_path / 'one', 1)), journal_file=str(journal))
    assert (snapshot(again.planner), again.planner.revision) == expected
    assert again.planner.unavailable_agents == {'human': 'on a break'}
    again.close()


def test_a_switch_whose_segment_did_not_start_is_still_followed(tmp_path, monkeypatch):
    """The switch entry is on disk; the new segment is not (no links here): a restart
    replays the reports after the switch on the graph switched to."""
    one, two = (load_graph(write_table(tmp_path / name, legs))
                for name, legs in (('one', 1), ('two', 2)))
    journal = tmp_path / 'run.journal'
    session = Session(one, journal_file=str(journal))
    report_all(session, START[:1])
    monkeypatch.setattr(os, 'link', lambda source, target: (_ for _ in ()).throw(
        OSError(1, 'Operation not permitted')))
    assert session.switch_graph(two).accepted
    monkeypatch.undo()
    report_all(session, START[:2])
    expected = snapshot(session.planner)
    session.close()
    assert not os.path.exists(f'{journal}.1')
    again = Session(one, journal_file=str(journal))
    assert again.graph.content_hash == two.content_hash and snapshot(again.planner) == \
        expected and again.replayed == 2
    again.close()


def test_a_switched_to_graph_that_changed_since_is_not_resumed(tmp_path):
    top_two = write_table(tmp_path / 'two', 2)
    one = load_graph(write_table(tmp_path / 'one', 1))
    journal = tmp_path / 'run.journal'
    session = Session(one, journal_file=str(journal))
    session.switch_graph(load_graph(top_two))
    report_all(session, START[:1])
    session.close()
    with open(top_two, 'a', encoding='utf-8') as stream:
        stream.write('# edited\n')
    logs: list[str] = []
    again = Session(one, journal_file=str(journal), log=logs.append)
    assert again.graph is one and again.replayed == 0
    assert 'has changed since' in logs[0] and 'another graph' in logs[1]
    assert glob.glob(f'{journal}.foreign-*')
    again.close()


def test_a_refused_switch_changes_nothing(tmp_path, one_leg):
    journal = tmp_path / 'run.journal'
    session = Session(one_leg, journal_file=str(journal))
    report_all(session, START[:1])
    before, on_disk = snapshot(session.planner), journal.read_bytes()
    session.close()
    refused = session.switch_graph(load_graph(write_table(tmp_path / 'two', 2)))
    assert not refused.accepted and refused.code == 'session_closed'
    assert session.graph is one_leg and snapshot(session.planner) == before
    assert journal.read_bytes() == on_disk


def test_the_header_records_the_agents_a_restart_says_they_changed(tmp_path, one_leg):
    journal = tmp_path / 'run.journal'
    arms = AgentConfig(default='left', human='human', extra_agents=('left', 'right', 'human'),
                       assign={'h1': 'right'})
    session = Session(one_leg, arms, journal_file=str(journal))
    report_all(session, START[:1])
    session.close()
    assert read_journal(str(journal)).header.agents == arms
    logs: list[str] = []
    same = Session(one_leg, arms, journal_file=str(journal), log=logs.append)
    assert logs == [] and same.replayed == 1
    same.close()
    changed = Session(one_leg, AgentConfig(), journal_file=str(journal), log=logs.append)
    assert changed.replayed == 1
    assert len(logs) == 1 and 'the agents have changed' in logs[0] and 'left' in logs[0]
    changed.close()


# ----------------------------------------------------------------------------------------
# 7. words, and a session that still starts
def journal_with(tmp_path, graph, tail: bytes = b'', header=None) -> tuple:
    journal = tmp_path / 'run.journal'
    session = Session(graph, journal_file=str(journal))
    report_all(session, START[:1])
    session.close()
    lines = journal.read_bytes().split(b'\n', 1)
    head = lines[0] if header is None else json.dumps(header(json.loads(lines[0]))).encode()
    journal.write_bytes(head + b'\n' + lines[1] + tail)
    return journal, journal.read_bytes()


@pytest.mark.parametrize('case, aside_as, says', [
    ('a line nested 100 000 deep', 'damaged', 'nested more than 32 levels'),
    ('another format version', 'foreign', "this planner reads andor_planner/journal/1, "
                                          "andor_planner/journal/2"),
    ('a bad lower_leaves', 'damaged', "lower_leaves 'often' is not one of auto, report"),
])
def test_a_journal_that_cannot_be_replayed_is_named_and_the_session_starts(tmp_path, one_leg,
                                                                           case, aside_as,
                                                                           says):
    tail, header = b'', None
    if case == 'a line nested 100 000 deep':
        tail = b'{"op":' * 100_000 + b'"undo"' + b'}' * 100_000 + b'\n'
    elif case == 'another format version':
        header = lambda line: dict(line, schema='andor_planner/journal/3')  # noqa: E731
    else:
        header = lambda line: dict(line, options={  # noqa: E731
            'auto_solve_parents': False, 'lower_leaves': 'often'})
    journal, original = journal_with(tmp_path, one_leg, tail, header)
    logs: list[str] = []
    session = Session(one_leg, journal_file=str(journal), log=logs.append)
    assert session.journal_error is None and session.replayed == 0
    [aside] = glob.glob(f'{journal}.{aside_as}-*')
    assert open(aside, 'rb').read() == original
    assert len(logs) == 1 and says in logs[0] and len(logs[0]) < 600
    report_all(session, START[:1])
    session.close()

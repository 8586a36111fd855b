"""The journal when the disk says no: a report it cannot keep is refused and leaves no trace,
in the state, the revision or the file; a journal path that cannot be used is an error the
session reports, never an exception or a renamed folder.

Failures of the disk are made by replacing `os.pwrite` / `os.fsync` / `os.replace` for the
length of a test: the only way to make them fail on demand in one process.
"""
from __future__ import annotations

import errno
import os

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import read_journal
from andor_planner.core.planner import HYPERARC, NODE
from andor_planner.core.session import Session

from planner_snapshots import snapshot

N, H = NODE, HYPERARC
#: The cheapest start of the one-leg table, one report per message.
START = [(N, 'Plate_initPose'), (N, 'Leg1_T'), (H, 'h0'), (N, 'Plate_assemblyPose')]


def failing(after: int, real):
    """`real`, except that calls after the first `after` raise ENOSPC (disk full)."""
    calls = [0]

    def call(*args):
        calls[0] += 1
        if calls[0] > after:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(*args)
    return call


def started(tmp_path, reports: int) -> tuple[Session, str]:
    journal = str(tmp_path / 'run.journal')
    session = Session(load_graph(write_table(tmp_path, 1)), journal_file=journal)
    for kind, name in START[:reports]:
        assert session.submit(kind, name)[0].accepted
    return session, journal


def test_a_batch_the_disk_cannot_take_is_refused_whole(tmp_path, monkeypatch):
    session, journal = started(tmp_path, 1)
    before, revision, on_disk = snapshot(session.planner), session.planner.revision, \
        open(journal, 'rb').read()
    monkeypatch.setattr(os, 'pwrite', failing(1, os.pwrite))   # the second entry fails
    results = session.submit_all([(kind, name) for kind, name in START[1:]])
    monkeypatch.undo()

    outcomes = [outcome for batch in results for outcome in batch]
    assert [o.accepted for o in outcomes] == [False, False, False]
    assert all('journal cannot be written' in o.reason and 'No space left' in o.reason
               for o in outcomes)
    assert snapshot(session.planner) == before
    assert session.planner.revision == revision, 'a refusal moved the revision'
    assert open(journal, 'rb').read() == on_disk, 'the batch left part of itself behind'
    assert session.submit(N, 'Leg1_T')[0].accepted is False    # refused until restarted
    session.close()
    again = Session(load_graph(write_table(tmp_path, 1)), journal_file=journal)
    assert again.journal_error is None and snapshot(again.planner) == before
    again.close()


def test_a_batch_whose_fsync_fails_is_taken_back(tmp_path, monkeypatch):
    session, journal = started(tmp_path, 1)
    before, on_disk = snapshot(session.planner), open(journal, 'rb').read()
    monkeypatch.setattr(os, 'fsync', failing(0, os.fsync))
    results = session.submit_all([(N, 'Leg1_T'), (H, 'no_such_arc')])
    monkeypatch.undo()

    [[leg], [unknown]] = results
    assert not leg.accepted and 'journal cannot be written' in leg.reason
    assert not unknown.accepted and 'unknown hyper-arc' in unknown.reason   # its own reason
    assert snapshot(session.planner) == before
    assert open(journal, 'rb').read() == on_disk
    session.close()


def test_a_batch_is_one_fsync(tmp_path, monkeypatch):
    session, journal = started(tmp_path, 0)
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, 'fsync', lambda fd: (calls.append(fd), real(fd)))
    results = session.submit_all(START)
    monkeypatch.undo()
    assert all(o.accepted for batch in results for o in batch)
    assert len(calls) == 1
    assert len(read_journal(journal).entries) == len(START)
    session.close()


def test_a_single_report_the_disk_refuses_leaves_no_trace(tmp_path, monkeypatch):
    session, journal = started(tmp_path, 2)
    before, revision = snapshot(session.planner), session.planner.revision
    monkeypatch.setattr(os, 'pwrite', failing(0, os.pwrite))
    [outcome] = session.submit(H, 'h0')
    undo, reset = session.undo(), session.reset()
    monkeypatch.undo()
    assert not outcome.accepted and 'progress would be lost' in outcome.reason
    assert not undo.accepted and not reset.accepted
    assert snapshot(session.planner) == before and session.planner.revision == revision
    assert len(read_journal(journal).entries) == 2
    session.close()


def test_a_folder_named_as_the_journal_is_an_error_and_stays(tmp_path):
    folder = tmp_path / 'journal'
    (folder / 'inside').mkdir(parents=True)
    logs = []
    session = Session(load_graph(write_table(tmp_path, 1)), journal_file=str(folder),
                      log=logs.append)
    assert session.journal_error and 'not a regular file' in session.journal_error
    assert (folder / 'inside').is_dir() and os.listdir(tmp_path).count('journal') == 1
    assert not session.submit(N, 'Leg1_T')[0].accepted
    assert logs and 'not a regular file' in logs[0]
    session.close()


def test_a_device_as_journal_is_an_error_not_an_endless_read(tmp_path):
    session = Session(load_graph(write_table(tmp_path, 1)), journal_file='/dev/zero')
    assert 'not a regular file' in session.journal_error
    session.close()


def test_a_journal_under_a_file_is_an_error_not_an_exception(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    session = Session(load_graph(write_table(tmp_path, 1)),
                      journal_file=str(blocker / 'sub' / 'run.journal'))
    assert 'Not a directory' in session.journal_error
    session.close()


def test_a_foreign_journal_that_cannot_be_moved_aside_is_kept_and_refuses(
        tmp_path, monkeypatch):
    journal = str(tmp_path / 'run.journal')
    other = Session(load_graph(write_table(tmp_path / 'two', 2)), journal_file=journal)
    other.submit(N, 'Leg1_T')
    other.close()
    original = open(journal, 'rb').read()

    def no_rename(source, target):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))
    monkeypatch.setattr(os, 'replace', no_rename)
    session = Session(load_graph(write_table(tmp_path, 1)), journal_file=journal)
    monkeypatch.undo()
    assert 'cannot move journal' in session.journal_error
    assert open(journal, 'rb').read() == original, 'another run\'s journal was overwritten'
    assert not session.submit(N, 'Leg1_T')[0].accepted
    session.close()

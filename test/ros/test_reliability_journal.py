"""The journal at the edges: a torn last line, a journal of another run, a journal that
cannot be written (at start-up, or when the disk fills up mid-run).

In-process where the node's own process does not matter (its log lines are read from
/rosout), as a subprocess where it does: permissions and file size limits belong to a
process.
"""
from __future__ import annotations

import glob
import json
import os
import shutil
import stat
import sys

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rcl_interfaces.msg import Log

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import read_journal, SCHEMA_JOURNAL
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.session import Session

from reliability_harness import (add_to, localhost_ros, LogRecorder, PlannerProcess,
                                 ros_environment, unique_namespace)
from ros_harness import (assert_code, assert_probe_matches, diagnostic_values, ExpectedState,
                         Probe, subprocess_domain)


@pytest.fixture
def logs(ros) -> LogRecorder:
    return add_to(ros, LogRecorder(context=ros.context))


def table(tmp_path, legs: int = 2) -> str:
    return write_table(str(tmp_path / f'graph{legs}'), legs, hierarchical=True)


def cheapest_payloads(session: Session, count: int) -> list[tuple[str, str]]:
    """Report the `count` cheapest items to `session`; return them as (kind, payload)."""
    done = []
    for _ in range(count):
        item = min(session.planner.feasible(), key=lambda pair: pair[1])[0]
        payload = json.dumps({'name': item.name, 'graph': item.scope})
        [outcome] = session.submit(item.kind, payload)
        assert outcome.accepted, outcome.reason
        done.append((item.kind, payload))
    return done


def written_journal(top: str, path: str, reports: int, **options) -> list[tuple[str, str]]:
    """A journal as a node that made `reports` reports would leave it."""
    session = Session(load_graph(top), journal_file=path, **options)
    done = cheapest_payloads(session, reports)
    session.close()
    return done


def expected_after(top: str, reports: list[tuple[str, str]], resets: int = 0,
                   **options) -> ExpectedState:
    """The core's state (and revision) after `resets` resets, then `reports`."""
    expected = ExpectedState(Session(load_graph(top), **options))
    for _ in range(resets):
        expected.session.reset()
    for kind, payload in reports:
        assert all(o.accepted for o in expected.session.submit(kind, payload))
    return expected


def assert_refuses_changes(probe: Probe, expected: ExpectedState, why: str) -> None:
    """Reports, undo and reset are refused as journal_error, the reason saying `why`;
    nothing moves."""
    item = min(expected.planner.feasible(), key=lambda pair: pair[1])[0]
    published = probe.feasible_count
    report = json.dumps({'name': item.name, 'graph': item.scope})
    event = probe.send_and_wait_event(item.kind, report)
    assert event['accepted'] is False and why in event['reason'], event
    assert_code(event, RejectionCode.JOURNAL_ERROR)
    for service in ('undo', 'reset'):
        response = probe.call(service)
        assert response.success is False
        assert_code(json.loads(response.message), RejectionCode.JOURNAL_ERROR)
    assert_probe_matches(probe, expected, 'after the refused changes')
    assert probe.feasible_count == published, 'a refusal republished the state'
    assert json.loads(probe.call('get_plan').message) == expected.plan()
    probe.wait_for(lambda: probe.diagnostics is not None
                   and probe.diagnostics.status[0].level == DiagnosticStatus.ERROR,
                   '/diagnostics at ERROR')
    status = probe.diagnostics.status[0]
    assert 'journal cannot be written' in status.message
    assert why in diagnostic_values(probe)['journal_error']


# ----------------------------------------------------------------------------------------
def test_a_torn_last_line_is_dropped_with_a_warning(ros, logs, tmp_path):
    top = table(tmp_path)
    journal = tmp_path / 'journal.jsonl'
    done = written_journal(top, str(journal), 3)
    whole = journal.read_bytes()
    # The node was stopped while it wrote a fourth entry.
    journal.write_bytes(whole + b'{"op":"report","kind":"node","gra')

    ros.planner(graph_file=top, journal_file=str(journal))
    probe = ros.probe()

    expected = expected_after(top, done)
    assert_probe_matches(probe, expected, 'the state of the whole lines')
    logs.wait_for(f'{journal}:5: dropped a torn last line', Log.WARN)
    assert journal.read_bytes() == whole, 'the torn line is cut off before anything is added'
    # The run goes on, and the journal reads clean.
    [(kind, payload)] = cheapest_payloads(expected.session, 1)
    assert probe.send_and_wait_event(kind, payload)['accepted']
    assert_probe_matches(probe, expected, 'after one more report')
    contents = read_journal(str(journal))
    assert contents.warnings == () and len(contents.entries) == 4


@pytest.mark.parametrize('case', ['another graph', 'other options'])
def test_a_journal_of_another_run_is_moved_aside_and_the_node_starts_fresh(ros, logs, tmp_path,
                                                                           case):
    top = table(tmp_path)
    journal = tmp_path / 'journal.jsonl'
    if case == 'another graph':
        written_journal(table(tmp_path, legs=3), str(journal), 4)
    else:
        written_journal(top, str(journal), 4, auto_solve_parents=True)
    original = journal.read_bytes()

    ros.planner(graph_file=top, journal_file=str(journal))
    probe = ros.probe()

    assert_probe_matches(probe, expected_after(top, []), 'the initial state')
    line = logs.wait_for('was written for another graph or other options', Log.WARN)
    [aside] = glob.glob(f'{journal}.foreign-*')
    assert f'moved it to {aside} and started fresh' in line.msg
    assert open(aside, 'rb').read() == original, 'moved aside as it was'
    header = json.loads(journal.read_text().splitlines()[0])
    assert header['schema'] == SCHEMA_JOURNAL
    assert header['graph_hash'] == load_graph(top).content_hash
    assert header['options'] == {'auto_solve_parents': False, 'lower_leaves': 'auto',
                                 'failures_to_block': 1}


def test_a_journal_whose_folder_cannot_be_made_refuses_every_change(ros, logs, tmp_path):
    top = table(tmp_path)
    blocker = tmp_path / 'not_a_folder'
    blocker.write_text('a file where the journal folder would be\n')
    journal = blocker / 'journal.jsonl'

    ros.planner(graph_file=top, journal_file=str(journal), diagnostics_period=0.1)
    probe = ros.probe()

    expected = expected_after(top, [])
    assert_probe_matches(probe, expected, 'the initial state')
    logs.wait_for('the journal cannot be written', Log.ERROR)
    assert_refuses_changes(probe, expected, 'Not a directory')
    # A run-time switch could not be kept either: refused, graph_file put back.
    changes = len(probe.parameter_changes)
    assert probe.set_planner_parameter('graph_file', table(tmp_path, 3)).successful
    probe.wait_for(lambda: any(e['action'] == 'graph_refused' for e in probe.events),
                   'graph_refused')
    [refused] = [e for e in probe.events if e['action'] == 'graph_refused']
    assert_code(refused, RejectionCode.JOURNAL_ERROR)
    assert 'Not a directory' in refused['reason'], refused
    probe.wait_parameter('graph_file', top, after=changes)
    assert_probe_matches(probe, expected, 'the old graph, after the refused switch')
    assert blocker.read_text() == 'a file where the journal folder would be\n'


def _drop_root_privileges() -> list[str]:
    """A command prefix that makes a read-only folder read-only for the node too: root
    ignores permission bits unless it lacks CAP_DAC_OVERRIDE."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which('setpriv')
    if setpriv is None:
        pytest.skip('running as root without setpriv: cannot make a folder read-only')
    return [setpriv, '--bounding-set', '-dac_override,-dac_read_search']


def test_a_read_only_journal_is_replayed_but_refuses_every_change(tmp_path):
    top = table(tmp_path)
    folder = tmp_path / 'read_only'
    folder.mkdir()
    journal = folder / 'journal.jsonl'
    done = written_journal(top, str(journal), 3)
    before = journal.read_bytes()
    journal.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP)
    domain = subprocess_domain()
    node = PlannerProcess(tmp_path, ros_environment(tmp_path, domain), unique_namespace(),
                          {'graph_file': top, 'journal_file': str(journal),
                           'diagnostics_period': 0.1}, prefix=_drop_root_privileges())
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            expected = expected_after(top, done)
            assert_probe_matches(probe, expected, 'the journal replayed')
            assert_refuses_changes(probe, expected, 'Permission denied')
        assert node.stop() == 0
        log = node.log()
        assert 'resumed from the journal: 3 entries replayed' in log, log
        assert 'the journal cannot be written' in log and 'Traceback' not in log, log
    finally:
        node.close()
        folder.chmod(stat.S_IRWXU)
    assert journal.read_bytes() == before


#: Runs a command with a file size limit: writes past it fail with EFBIG ("File too
#: large"), as they would on a full disk (Python ignores SIGXFSZ, so nothing is killed).
_SIZE_LIMITED = ('import os, resource, sys\n'
                 'limit = int(sys.argv[1])\n'
                 'resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))\n'
                 'os.execv(sys.argv[2], sys.argv[2:])\n')


def test_a_journal_that_fills_up_mid_run_refuses_and_keeps_no_half_report(tmp_path):
    top = table(tmp_path)
    journal = tmp_path / 'journal.jsonl'
    written_journal(top, str(journal), 0)
    # Many small entries, so the node's other files (its log) stay far below the limit.
    resets = 1500
    with open(journal, 'a', encoding='utf-8') as stream:
        stream.write('{"op":"reset"}\n' * resets)
    room = 2 * 100 + 50       # two report entries fit, a third does not
    limit = journal.stat().st_size + room
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain)
    # Shared-memory segments are files too, bigger than the limit: UDP on the loopback only.
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    parameters = {'graph_file': top, 'journal_file': str(journal), 'diagnostics_period': 0.1}
    node = PlannerProcess(tmp_path, env, unique_namespace(), parameters,
                          prefix=[sys.executable, '-c', _SIZE_LIMITED, str(limit)])
    accepted: list[tuple[str, str]] = []
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            while True:
                [(kind, payload)] = _next_report(top, accepted)
                event = probe.send_and_wait_event(kind, payload)
                if not event['accepted']:
                    break
                accepted.append((kind, payload))
                assert len(accepted) <= room // 60, 'the limit never bit'
            assert 'File too large' in event['reason'], event
            assert_code(event, RejectionCode.JOURNAL_ERROR)
            # Said once on ~/events too, as the node's own event.
            probe.wait_for(lambda: any(e['source'] == 'journal' for e in probe.events),
                           'the journal event')
            [told] = [e for e in probe.events if e['source'] == 'journal']
            assert told['accepted'] is False and told['action'] == 'journal', told
            assert told['code'] == RejectionCode.JOURNAL_ERROR, told
            assert 'File too large' in told['reason'] and told['name'] == str(journal)
            expected = expected_after(top, accepted, resets)
            assert_refuses_changes(probe, expected, 'File too large')
        node.kill()
    finally:
        node.close()
    assert accepted, 'not one report fitted'
    contents = read_journal(str(journal))
    assert contents.warnings == (), 'the refused report left a torn line'
    assert journal.stat().st_size <= limit
    # Restarted without the limit, the node shows the accepted reports and takes new ones.
    node = PlannerProcess(tmp_path, ros_environment(tmp_path, domain), unique_namespace(),
                          parameters, name='restarted')
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            expected = expected_after(top, accepted, resets)
            assert_probe_matches(probe, expected, 'restarted on the journal')
            [(kind, payload)] = cheapest_payloads(expected.session, 1)
            assert probe.send_and_wait_event(kind, payload)['accepted']
        assert node.stop() == 0
    finally:
        node.close()


def _next_report(top: str, done: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The cheapest report after `done`."""
    session = Session(load_graph(top))
    for kind, payload in done:
        session.submit(kind, payload)
    return cheapest_payloads(session, 1)

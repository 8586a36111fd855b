"""Every kind of rejection carries its code, in the outcome and in the event document.

Clients match codes, not reason texts; each case here is one code, reached the way a client
would reach it on the shipped table assembly (or a small graph where that needs one), and
each rejection leaves the state exactly as it was.
"""
from __future__ import annotations


import pytest

from andor_planner.core.documents import event_document
from andor_planner.core.graph import load_graph
from andor_planner.core.items import HYPERARC, NODE
from andor_planner.core.outcomes import RejectionCode as Code
from andor_planner.core.session import Session

from planner_snapshots import ALTERNATIVES, LEG1, LEG2, SHIPPED, snapshot, write_file

START = [(NODE, 'Plate_initialPose'), (NODE, 'Leg1_initialPose'), (HYPERARC, 'h0'),
         (NODE, 'Plate_assemblyPose')]

#: code -> (graph, accepted reports first, then the report that must be rejected)
CASES = {
    Code.UNKNOWN_NAME: ('shipped', [], (NODE, 'Plate_initPose', None, None)),
    Code.UNKNOWN_SCOPE: ('shipped', [], (NODE, 'Leg1_initialPose', 'TableAsembly', None)),
    Code.WRONG_KIND: ('shipped', [], (NODE, 'h0', None, None)),
    Code.AMBIGUOUS: ('shipped', [], (NODE, 'Leg_middlePose', None, None)),
    Code.NOT_FEASIBLE: ('shipped', [], (HYPERARC, 'h0', None, None)),
    Code.NOT_OFFERED: ('alternatives', [(NODE, 'a'), (NODE, 'b'), (HYPERARC, 'ha')],
                       (HYPERARC, 'hb', None, None)),
    Code.ALREADY_SOLVED: ('shipped', [(NODE, 'Plate_initialPose')],
                          (NODE, 'Plate_initialPose', None, None)),
    Code.CONSUMED: ('shipped', START[:3], (NODE, 'Plate_initialPose', None, None)),
    Code.INACTIVE_INSTANCE: ('shipped', [], (HYPERARC, 'h2', LEG2, None)),
    Code.UNKNOWN_AGENT: ('shipped', START + [(HYPERARC, 'h2', LEG1)],
                         (HYPERARC, 'h3', LEG1, 'nobody')),
    Code.UNKNOWN_KIND: ('shipped', [], ('edge', 'h0', None, None)),
}


def _session(tmp_path, which: str, **options) -> Session:
    path = SHIPPED if which == 'shipped' else write_file(tmp_path, 'Alt.txt', ALTERNATIVES)
    return Session(load_graph(path), **options)


def _assert_rejected(session: Session, outcome, code: Code, before) -> None:
    assert not outcome.accepted
    assert outcome.code is code, outcome
    assert outcome.reason, 'a rejection says why, for people'
    assert snapshot(session.planner) == before, 'a rejection changes nothing'
    event = event_document(outcome, session.planner.revision, 'test')
    assert event['schema'] == 'andor_planner/event/2'
    assert event['code'] == code.value and event['accepted'] is False


@pytest.mark.parametrize('code', list(CASES), ids=str)
def test_each_rejection_of_a_report_carries_its_code(tmp_path, code):
    which, setup, (kind, name, scope, agent) = CASES[code]
    session = _session(tmp_path, which)
    for report in setup:
        assert session.report(*report).accepted, report
    before = snapshot(session.planner)
    _assert_rejected(session, session.report(kind, name, scope, agent), code, before)


def test_a_payload_that_cannot_be_read_is_malformed(tmp_path):
    session = _session(tmp_path, 'shipped')
    before = snapshot(session.planner)
    [outcome] = session.submit(NODE, '{"name": ')
    _assert_rejected(session, outcome, Code.MALFORMED, before)


def test_undo_with_nothing_to_take_back(tmp_path):
    session = _session(tmp_path, 'shipped')
    before = snapshot(session.planner)
    _assert_rejected(session, session.undo(), Code.NOTHING_TO_UNDO, before)


def test_a_closed_session_refuses_everything(tmp_path):
    session = _session(tmp_path, 'shipped')
    session.close()
    before = snapshot(session.planner)
    for outcome in (session.report(NODE, 'Plate_initialPose'), session.undo(),
                    session.reset()):
        _assert_rejected(session, outcome, Code.SESSION_CLOSED, before)


def test_a_journal_that_cannot_be_written_refuses_with_journal_error(tmp_path):
    blocker = tmp_path / 'not-a-folder'
    blocker.write_text('a file where the journal folder should be\n')
    session = _session(tmp_path, 'shipped', journal_file=str(blocker / 'run.jsonl'))
    assert session.journal_error
    before = snapshot(session.planner)
    for outcome in (session.report(NODE, 'Plate_initialPose'), session.undo(),
                    session.reset()):
        _assert_rejected(session, outcome, Code.JOURNAL_ERROR, before)
    assert blocker.read_text() == 'a file where the journal folder should be\n'


def test_accepted_outcomes_have_no_code(tmp_path):
    session = _session(tmp_path, 'shipped')
    outcome = session.report(NODE, 'Plate_initialPose')
    assert outcome.accepted and outcome.code is None
    assert event_document(outcome, 1, 'test')['code'] is None

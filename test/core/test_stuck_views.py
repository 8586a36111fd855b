"""The terminal views (`andor status`, `watch`) of a stuck run: no completion claimed, the
headline in the task's words, waiting for an away agent told apart from a dead end, and
what can be done. The views read the documents as a client receives them."""
from __future__ import annotations

import io
import json

from rich.console import Console

from andor_planner.cli.state_view import status_lines, watch_line, watch_panel
from andor_planner.core.documents import dumps, feasible_document
from andor_planner.core.planner import Planner

from test_stuck import at_the_leg, LEG1


def received(planner: Planner) -> dict:
    return json.loads(dumps(feasible_document(planner)))


def panel_text(doc: dict) -> str:
    out = io.StringIO()
    Console(file=out, width=120, color_system=None).print(
        watch_panel('/andor_planner', doc, None, []))
    return out.getvalue()


def test_a_dead_end_claims_no_completion_and_says_what_can_be_done():
    planner = at_the_leg()
    assert planner.report_failure('h4_human', LEG1, 'human', 'no glue').accepted
    doc = received(planner)
    assert doc['dead_end'] and doc['progress']['fraction'] is None
    lines = status_lines(doc, None)
    assert lines[0].endswith(f'dead end: {doc["stuck"]["headline"]}')
    assert '#' not in lines[1] and '%' not in lines[1] and 'stuck' in lines[1]
    assert 'what can be done:' in lines
    assert any('undo the last failure' in line for line in lines)
    assert any('reset' in line for line in lines)
    line = watch_line(doc, None)
    assert '#' not in line and f'{doc["progress"]["done"]} done' in line
    # The rich panel draws no filled bar (the bar's cells are all blank).
    panel = panel_text(doc)
    assert '━' not in panel.splitlines()[1] and 'steps done' in panel


def test_waiting_for_the_away_human_is_not_told_as_a_dead_end():
    planner = at_the_leg()
    assert planner.set_availability('human', False, 'on a call').accepted
    doc = received(planner)
    assert doc['stuck']['kind'] == 'waiting_for_agent'
    lines = status_lines(doc, None)
    assert lines[0].endswith('waiting for the human: away, on a call')
    assert 'dead end' not in lines[0]
    assert 'the human comes back' in [line.strip() for line in lines]
    assert 'waiting for the human' in watch_line(doc, None)


def test_a_run_in_progress_keeps_its_bar_and_percentage():
    doc = received(Planner(at_the_leg().graph))
    lines = status_lines(doc, None)
    assert lines[0].endswith('in progress') and '%' in lines[1]
    assert 'what can be done:' not in lines

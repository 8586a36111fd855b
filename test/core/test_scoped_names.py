"""Every name the planner prints is accepted back: ``scope:name`` (as in ``next_action``,
`andor status` and the events) means the item `name` of graph instance `scope`, in a report's
text and in the core's resolver; a name still unknown gets the nearest names."""
from __future__ import annotations

import os

import pytest

from andor_planner.core.graph import load_graph
from andor_planner.core.reports import parse_report, ReportRequest, split_scoped_name
from andor_planner.core.session import Session

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SHIPPED = os.path.join(ROOT, 'graphs', 'TableAssembly.txt')
LOWER = 'TableAssembly:h1:ConnectLegPlate'


@pytest.mark.parametrize('payload', [f'{LOWER}:h2', f'"{LOWER}:h2"',
                                     f'{{"name": "{LOWER}:h2"}}',
                                     f'{{"name": "{LOWER}:h2", "graph": "{LOWER}"}}'])
def test_a_scoped_name_is_read_as_the_name_and_its_graph(payload):
    assert parse_report(payload) == [ReportRequest('h2', LOWER)]


def test_a_scoped_name_with_another_graph_is_left_for_the_resolver_to_refuse():
    assert split_scoped_name('A:h2', 'B') == ('A:h2', 'B')
    assert split_scoped_name(':h2') == (':h2', None)
    assert split_scoped_name('h2:') == ('h2:', None)
    assert parse_report('{"name": "A:h2", "graph": "B"}') == [ReportRequest('A:h2', 'B')]


def test_the_names_of_next_action_play_the_shipped_example_to_the_end():
    session = Session(load_graph(SHIPPED))
    planner = session.planner
    steps = 0
    while not planner.solved:
        # What the planner offers, by the scoped name it prints, reported back as such.
        item, _ = next(iter(planner.feasible()))
        outcome = session.report(item.kind, item.scoped_name,
                                 agent='robot' if item.kind == 'hyperarc' else None)
        assert outcome.accepted, (item.scoped_name, outcome.reason)
        steps += 1
    assert steps >= 13      # the first offer each time, not the cheapest plan


def test_the_journal_of_scoped_reports_replays(tmp_path):
    journal = str(tmp_path / 'run.journal')
    session = Session(load_graph(SHIPPED), journal_file=journal)
    for name in ('TableAssembly:Plate_initialPose', 'TableAssembly:Leg1_initialPose',
                 'TableAssembly:Leg2_initialPose'):
        assert session.report('node', name).accepted
    assert session.report('hyperarc', 'TableAssembly:h0', agent='robot').accepted
    revision = session.planner.revision
    session.close()
    resumed = Session(load_graph(SHIPPED), journal_file=journal)
    assert resumed.planner.revision == revision
    assert resumed.planner.accepted_count == 4
    resumed.close()


@pytest.mark.parametrize('kind, name, expected', [
    ('hyperarc', 'TableAssembly:h9',
     "unknown hyper-arc 'h9' in graph TableAssembly; its hyper-arcs are h0, h1, h2, h3"),
    ('hyperarc', 'TableAssembly:h1:ConnectLegPlat:h2',
     "unknown graph scope 'TableAssembly:h1:ConnectLegPlat'; did you mean "
     f"'{LOWER}' or "),
    ('hyperarc', 'Tabl:h0', "unknown graph scope 'Tabl'; did you mean 'TableAssembly'"),
    ('node', 'TableAssembly:Plate_initPose', "unknown node 'Plate_initPose' in graph "
     "TableAssembly; did you mean 'Plate_initialPose'"),
])
def test_a_scoped_name_still_unknown_gets_the_nearest_names(kind, name, expected):
    outcome = Session(load_graph(SHIPPED)).planner.report(kind, name)
    assert not outcome.accepted
    assert outcome.reason.startswith(expected), outcome.reason

"""Killed at any moment, the node resumes exactly where its journal says it was.

The node runs as a user runs it (the venv's planner_node, LOCALHOST discovery, a domain of
this test's own) with a journal, on a generated hierarchical table. Each life: start it,
check that what it publishes is what the core computes from the journal's accepted
reports, drive it a little, and SIGKILL it at a seeded random point: right after a report
or undo went out, after its first answer, or after the state moved. The last life plays the
table to the end. Each life has a namespace of its own, so the probe that checks it can
only be hearing that process, never a killed one whose last messages are still on the way.
"""
from __future__ import annotations

import collections
import json
import math
import random
import signal
from typing import Optional

from std_srvs.srv import Trigger

from andor_planner.core.documents import feasible_document, plan_document
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import read_journal
from andor_planner.core.planner import Item, Planner
from andor_planner.core.session import replay

from reliability_harness import localhost_ros, PlannerProcess, ros_environment, unique_namespace
from ros_harness import as_json, Probe, subprocess_domain

SEED = 20260614
KILLS = 22
LEGS = 10
SOURCE = {'node': 'solved_nodes', 'hyperarc': 'solved_hyperarcs'}


def journal_state(top: str, journal: str, entries: Optional[int] = None) -> Planner:
    """The core's state after the journal's entries, or its first `entries` (what `andor
    replay` computes)."""
    contents = read_journal(journal)
    planner = Planner(load_graph(top))
    if contents.header is not None:
        assert contents.header.auto_solve_parents is False and not contents.warnings
        applied = replay(planner, contents.entries[:entries], lambda message: None)
        assert applied == len(contents.entries[:entries]), 'a journal entry was skipped'
    return planner


def assert_journal_kept_what_was_shown(probe: Probe, top: str, journal: str) -> None:
    """Everything the killed node had published is on disk: each state change is one
    journal entry and one revision (the node starts at 1 + the entries it replays), so the
    last ~/feasible it sent is the state after that many entries."""
    shown = probe.feasible
    entries = shown['revision'] - 1
    assert entries <= len(read_journal(journal).entries), 'published, then lost'
    assert without_revision(as_json(feasible_document(journal_state(top, journal, entries)))) \
        == without_revision(shown)
    answered = [e for e in probe.events if e['accepted']]
    if answered:
        assert answered[-1]['revision'] - 1 <= len(read_journal(journal).entries), \
            'answered as accepted, then lost'


def without_revision(doc: dict) -> dict:
    """Revisions count changes since a node started; the state is everything else."""
    return {key: value for key, value in doc.items() if key != 'revision'}


def cheapest(planner: Planner) -> Item:
    """Least cost, nodes before arcs, then file order (the golden-trace policy)."""
    return min(planner.feasible(), key=lambda pair: math.inf if pair[1] is None
               else pair[1])[0]


def payload(item: Item) -> str:
    return json.dumps({'name': item.name, 'graph': item.scope})


def assert_node_shows(probe: Probe, planner: Planner, what: str) -> None:
    """~/feasible and ~/get_plan of the node equal the core's state."""
    want = without_revision(as_json(feasible_document(planner)))
    probe.wait_for(lambda: probe.feasible is not None
                   and without_revision(probe.feasible) == want, f'{what}: ~/feasible')
    plan = json.loads(probe.call('get_plan').message)
    assert without_revision(plan) == without_revision(as_json(plan_document(planner))), what


def report_and_wait(probe: Probe, planner: Planner) -> None:
    """One report of the cheapest item, answered before the next is sent."""
    item = cheapest(planner)
    event = probe.send_and_wait_event(item.kind, payload(item))
    assert event['accepted'], event
    assert planner.report(item.kind, item.name, item.scope).accepted


def reports_ahead(planner: Planner, top: str, count: int) -> list[Item]:
    """The next `count` cheapest items, all of one kind: one topic keeps them in order."""
    scratch = Planner(load_graph(top))
    for record in planner.history:
        scratch.report(record.kind, record.name, record.scope, record.agent)
    items: list[Item] = []
    while len(items) < count and not scratch.solved:
        item = cheapest(scratch)
        if items and item.kind != items[0].kind:
            break
        assert scratch.report(item.kind, item.name, item.scope).accepted
        items.append(item)
    return items


def drive_then_pick_kill_point(probe: Probe, planner: Planner, top: str,
                               rng: random.Random) -> str:
    """A few answered reports, then something in flight; return once the seeded kill
    point is reached (it names what was in flight and when the kill comes)."""
    for _ in range(rng.randint(0, 2)):
        if not planner.solved:
            report_and_wait(probe, planner)
    events, states = len(probe.events), probe.feasible_count
    if planner.history and rng.random() < 0.2:
        what = 'undo'
        probe.triggers['undo'].call_async(Trigger.Request())
    else:
        items = reports_ahead(planner, top, rng.randint(1, 3))
        what = f'{len(items)} report(s)'
        for item in items:
            probe.send(item.kind, payload(item))
    when = rng.choice(('at once', 'after the first answer', 'after the state moved'))
    if when == 'after the first answer':
        probe.wait_for(lambda: len(probe.events) > events, f'the answer to the {what}')
    elif when == 'after the state moved':
        probe.wait_for(lambda: probe.feasible_count > states, f'the state after the {what}')
    return f'{what}, killed {when}'


def test_sigkill_at_random_points_and_restart_resumes_from_the_journal(tmp_path):
    rng = random.Random(SEED)
    top = write_table(str(tmp_path / 'graph'), LEGS, hierarchical=True)
    journal = str(tmp_path / 'journal.jsonl')
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain)
    kill_points: collections.Counter[str] = collections.Counter()
    for life in range(KILLS + 1):
        node = PlannerProcess(tmp_path, env, unique_namespace('crash'),
                              {'graph_file': top, 'journal_file': journal})
        # A probe participant of its own per life: one that outlived a SIGKILLed node was
        # seen to take 3 to 6 s to discover its successor on the same ports.
        try:
            with localhost_ros(domain) as ros:
                probe = ros.probe(node.planner)
                planner = journal_state(top, journal)
                assert_node_shows(probe, planner, f'life {life}, after the restart')
                log = node.log()
                if planner.revision > 1:
                    assert 'resumed from the journal' in log, log
                assert 'Traceback' not in log, log
                if life < KILLS:
                    kill_points[drive_then_pick_kill_point(probe, planner, top, rng)] += 1
                    node.kill()
                    assert_journal_kept_what_was_shown(probe, top, journal)
                    continue
                # The last life: the run completes.
                while not planner.solved:
                    report_and_wait(probe, planner)
                assert_node_shows(probe, planner, 'the end of the run')
                assert probe.feasible['solved'] is True
            assert node.stop(signal.SIGTERM) == 0
            assert 'Traceback' not in node.log()
        finally:
            node.close()
    assert journal_state(top, journal).solved
    assert sum(kill_points.values()) == KILLS
    # The seed must reach every kind of kill point, or the test proves less than it says.
    whens = {point.split('killed ')[1] for point in kill_points}
    assert whens == {'at once', 'after the first answer', 'after the state moved'}, \
        kill_points
    assert any(point.startswith('undo') for point in kill_points), kill_points

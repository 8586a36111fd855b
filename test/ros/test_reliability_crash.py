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
import os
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

from reliability_harness import (localhost_ros, LocalhostRos, PlannerProcess, ros_environment,
                                 unique_namespace)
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


def connected_probe(ros: LocalhostRos, node: PlannerProcess, what: str) -> Probe:
    """A probe of the node, once it has met the node (the failure names the life and
    carries the node's log: whether it published, and what it heard)."""
    try:
        return ros.probe(node.planner)
    except AssertionError as error:
        raise AssertionError(f'{what}: {error}\nthe node {node.planner}, pid '
                             f'{node.process.pid}, running: {node.process.poll() is None}, '
                             f'domain {node.domain}:\n{node.log()}') from error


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
    # One participant for all lives, a probe per life (and a namespace per life, so that a
    # probe never hears the last messages of a killed process).
    with localhost_ros(domain) as ros:
        for life in range(KILLS + 1):
            node = PlannerProcess(tmp_path, env, unique_namespace('crash'),
                                  {'graph_file': top, 'journal_file': journal})
            try:
                # Start-up first (its time is the machine's load), then discovery: a
                # probe that never meets the node says so with the node's own log.
                node.wait_ready()
                probe = connected_probe(ros, node, f'life {life}')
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
                    ros.release(probe)
                    continue
                # The last life: the run completes.
                while not planner.solved:
                    report_and_wait(probe, planner)
                assert_node_shows(probe, planner, 'the end of the run')
                assert probe.feasible['solved'] is True
                ros.release(probe)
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


# ----------------------------------------------------------------------------------------
# Across segment boundaries: a reset, a run-time graph switch, a reset after it.
def resumed_from(journal: str) -> Planner:
    """What a restarted node must show: the journal's current segment replayed on the
    graph the run is on, from the revision the segment records (as `Session` resumes)."""
    contents = read_journal(journal)
    planner = Planner(load_graph(contents.graph.file),
                      first_revision=contents.run_first_revision,
                      unavailable=dict(contents.header.unavailable))
    assert replay(planner, contents.run_entries, lambda message: None) == \
        len(contents.run_entries)
    return planner


def play(probe: Probe, planner: Planner, reports: int) -> None:
    for _ in range(reports):
        report_and_wait(probe, planner)


def settled(probe: Probe, planner: Planner, what: str) -> dict:
    """Wait until the node shows `planner`'s state, revision included; return it."""
    want = as_json(feasible_document(planner))
    probe.wait_for(lambda: probe.feasible == want, f'{what}: ~/feasible')
    return probe.feasible


def test_sigkill_across_resets_and_a_graph_switch_resumes_what_was_published(tmp_path):
    """Killed after a reset, after a run-time switch, after a reset on the switched-to
    graph and in the middle of a switch, and restarted each time with the first command
    line: the node shows exactly the state it had published last, revision included, on
    whichever graph the run was (or the state in flight, which the journal then has)."""
    first = write_table(str(tmp_path / 'first'), 3, hierarchical=True)
    second = write_table(str(tmp_path / 'second'), 2)
    journal = str(tmp_path / 'journal.jsonl')
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain)
    command_line = {'graph_file': first, 'journal_file': journal}
    shown: Optional[dict] = None

    def life(ros: LocalhostRos, drive) -> str:
        """Start the node, check it resumed what was shown, drive it, SIGKILL it; return
        its log."""
        nonlocal shown
        node = PlannerProcess(tmp_path, env, unique_namespace('segments'), command_line)
        try:
            node.wait_ready()
            probe = connected_probe(ros, node, 'a life')
            planner = resumed_from(journal)
            restarted = settled(probe, planner, 'after the restart')
            if shown is not None:
                assert restarted == shown, 'the restart does not show what was published'
            plan = json.loads(probe.call('get_plan').message)
            assert plan == as_json(plan_document(planner))
            shown = drive(probe, planner)
            node.kill()
            ros.release(probe)
            return node.log()
        finally:
            node.close()

    def reset_then_play(probe: Probe, planner: Planner) -> dict:
        play(probe, planner, 3)
        assert probe.call('reset').success
        planner.reset()
        play(probe, planner, 2)
        return settled(probe, planner, 'after the reset')

    def switch_then_play(probe: Probe, planner: Planner) -> dict:
        revision = planner.revision
        assert probe.set_planner_parameter('graph_file', second).successful
        probe.wait_for(lambda: any(e['action'] == 'graph_switched' for e in probe.events),
                       'graph_switched')
        switched = Planner(load_graph(second), first_revision=revision + 1)
        play(probe, switched, 2)
        return settled(probe, switched, 'after the switch')

    def reset_on_the_second_graph(probe: Probe, planner: Planner) -> dict:
        assert probe.planner_parameter('graph_file') == second
        assert probe.call('reset').success
        planner.reset()
        play(probe, planner, 1)
        return settled(probe, planner, 'after a reset on the second graph')

    def switch_in_flight(probe: Probe, planner: Planner) -> dict:
        assert probe.set_planner_parameter('graph_file', first).successful
        return shown    # killed before the switch is known to be done: see below

    with localhost_ros(domain) as ros:
        life(ros, reset_then_play)
        assert os.path.exists(f'{journal}.1'), 'the reset started no segment'
        life(ros, switch_then_play)
        log = life(ros, reset_on_the_second_graph)
        assert 'which the run had switched to' in log and f'graph_file is now {second}' in log
        life(ros, switch_in_flight)
        shown_before_the_switch = shown
        node = PlannerProcess(tmp_path, env, unique_namespace('segments'), command_line)
        try:
            node.wait_ready()
            probe = connected_probe(ros, node, 'the last life')
            planner = resumed_from(journal)
            restarted = settled(probe, planner, 'after the switch in flight')
            if read_journal(journal).graph.file == first:
                assert restarted['revision'] == shown_before_the_switch['revision'] + 1
                assert restarted['graph'] == 'TableAssembly' and planner.accepted_count == 0
            else:
                assert restarted == shown_before_the_switch
            while not planner.solved:
                report_and_wait(probe, planner)
            assert settled(probe, planner, 'the end')['solved'] is True
            ros.release(probe)
            assert node.stop() == 0
            assert 'Traceback' not in node.log()
        finally:
            node.close()

"""The node's process at the edges: one node per journal, nothing that blocks its start or
its end, SIGTERM while a large graph loads.

Each node runs as a user runs it (the venv's planner_node, LOCALHOST discovery, a domain of
this test's own). A node that should not start must exit 1 with one line saying why, and
never hang: every wait for it has a limit, and a process still running then fails the
test.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess

from andor_planner.core.generate import write_table
from andor_planner.core.journal import GraphEntry, read_journal

from reliability_harness import localhost_ros, PlannerProcess, ros_environment, unique_namespace
from ros_harness import diagnostic_values, subprocess_domain

#: A graph that takes seconds to load (about 9 s on the development machine): SIGTERM
#: must not wait for it.
LARGE_LEGS = 20_000
#: Seconds a node that must not start may take to say so (generous: a loaded machine).
START_TIMEOUT = 60.0


def refused_start(node: PlannerProcess) -> str:
    """Wait for a node that must not start; return what it said (it must exit 1)."""
    try:
        code = node.process.wait(timeout=START_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise AssertionError(f'still running after {START_TIMEOUT} s:\n{node.log()}') \
            from None
    log = node.log()
    assert code == 1, log
    assert 'Traceback' not in log, log
    return log


def test_a_second_node_on_a_held_journal_refuses_to_start(tmp_path):
    top = write_table(str(tmp_path / 'graph'), 2, hierarchical=True)
    journal = tmp_path / 'journal.jsonl'
    domain = subprocess_domain()
    env = ros_environment(tmp_path, domain)
    first = PlannerProcess(tmp_path, env, unique_namespace('held'),
                           {'graph_file': top, 'journal_file': str(journal)}, name='first')
    second = None
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(first.planner)
            assert probe.send_and_wait_event('node', 'Plate_initPose')['accepted']
            before = journal.read_bytes()

            second = PlannerProcess(tmp_path, env, unique_namespace('held'),
                                    {'graph_file': top, 'journal_file': str(journal)},
                                    name='second')
            log = refused_start(second)
            lines = [line for line in log.splitlines() if line.strip()]
            assert len(lines) == 1, log
            assert 'not started: journal' in lines[0] and 'held by another planner' in \
                lines[0] and 'give this one its own journal file' in lines[0], log
            assert journal.read_bytes() == before, 'the second node wrote the journal'

            # The first goes on untouched.
            assert probe.send_and_wait_event('node', 'Leg1_T')['accepted']
            assert len(read_journal(str(journal)).entries) == 2
        assert first.stop() == 0
    finally:
        first.close()
        if second is not None:
            second.close()


def test_named_pipes_at_start_up_are_refused_without_blocking(tmp_path):
    pipe = tmp_path / 'named.fifo'
    os.mkfifo(pipe)
    env = ros_environment(tmp_path, subprocess_domain())
    for parameter in ('graph_file', 'agents_file'):
        node = PlannerProcess(tmp_path, env, unique_namespace('pipe'), {parameter: str(pipe)},
                              name=parameter)
        try:
            log = refused_start(node)
            assert 'named pipe (FIFO), not a regular file' in log, log
            assert 'not started: fix the problems above' in log
        finally:
            node.close()


def test_sigterm_ends_the_node_while_a_large_graph_loads(tmp_path):
    top = write_table(str(tmp_path / 'small'), 2, hierarchical=True)
    large = write_table(str(tmp_path / 'large'), LARGE_LEGS, hierarchical=True)
    journal = tmp_path / 'journal.jsonl'
    pipe = tmp_path / 'graph.fifo'
    os.mkfifo(pipe)
    domain = subprocess_domain()
    node = PlannerProcess(tmp_path, ros_environment(tmp_path, domain), unique_namespace('term'),
                          {'graph_file': top, 'journal_file': str(journal),
                           'diagnostics_period': 0.1})
    try:
        with localhost_ros(domain) as ros:
            probe = ros.probe(node.planner)
            assert probe.send_and_wait_event('node', 'Plate_initPose')['accepted']
            refused = probe.set_planner_parameter('graph_file', str(pipe))
            assert not refused.successful and 'named pipe' in refused.reason
            assert probe.set_planner_parameter('graph_file', large).successful
            probe.diagnostics = None
            probe.wait_for(lambda: probe.diagnostics is not None
                           and diagnostic_values(probe)['graph_loading'] == large,
                           'the large graph loading')
            # Mid-load, the node still answers.
            plan = json.loads(probe.call('get_plan').message)
            assert plan['graph'] == 'TableAssembly' and plan['revision'] == 2
            assert node.stop(signal.SIGTERM) == 0
        log = node.log()
        assert 'Traceback' not in log, log
        assert f'loading {large}' in log and 'switched graph' not in log, log
        entries = read_journal(str(journal)).entries
        assert not any(isinstance(entry, GraphEntry) for entry in entries)
        assert len(entries) == 1
    finally:
        node.close()

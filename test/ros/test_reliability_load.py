"""Under load from another process nothing is lost, nothing is reordered, and the node keeps
answering ~/get_plan.

The node runs as a subprocess; this process plays a generated table again and again at about
1000 reports/s (a pace, not a requirement: speed is measured by benchmarks/bench_load.py),
with every tenth hyper-arc sent twice (the copy must be rejected), and a ~/reset between
plays. The two topics are not ordered between them, so the arcs of a play wait for
~/feasible to show its leaves. Meanwhile another thread keeps calling ~/get_plan.
"""
from __future__ import annotations

import json
import threading
import time

from std_srvs.srv import Trigger

from andor_planner.core.documents import feasible_document
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.planner import HYPERARC, NODE
from andor_planner.core.session import Session

from reliability_harness import (EventLog, localhost_ros, PlannerProcess, ros_environment,
                                 unique_namespace)
from ros_harness import as_json, Probe, subprocess_domain, TIMEOUT

SOURCE = {NODE: 'solved_nodes', HYPERARC: 'solved_hyperarcs'}
REPORTS = 3000
RATE = 1000.0
LEGS = 8


def one_play(top: str) -> tuple[list, list, dict]:
    """The leaves and the arcs of a cheapest play with auto_solve_parents, as (kind,
    payload, accepted); every tenth arc twice. Also the state it ends in."""
    session = Session(load_graph(top), auto_solve_parents=True)
    leaves, arcs = [], []
    while not session.planner.solved:
        item = min(session.planner.feasible(), key=lambda pair: pair[1])[0]
        payload = json.dumps({'name': item.name, 'graph': item.scope})
        assert session.submit(item.kind, payload)[0].accepted
        (leaves if item.kind == NODE else arcs).append((item.kind, payload, True))
        if item.kind == HYPERARC and len(arcs) % 10 == 9:
            arcs.append((item.kind, payload, False))       # already solved: rejected
    return leaves, arcs, as_json(feasible_document(session.planner))


def without_revision(doc: dict) -> dict:
    return {key: value for key, value in doc.items() if key != 'revision'}


def test_a_burst_from_another_process_is_all_answered_in_order(tmp_path):
    top = write_table(str(tmp_path / 'graph'), LEGS, hierarchical=True)
    leaves, arcs, final = one_play(top)
    domain = subprocess_domain()
    node = PlannerProcess(tmp_path, ros_environment(tmp_path, domain), unique_namespace(),
                          {'graph_file': top, 'auto_solve_parents': True,
                           'journal_file': str(tmp_path / 'journal.jsonl')})
    try:
        with localhost_ros(domain) as ros:
            probe: Probe = ros.probe(node.planner)
            log = ros.add(EventLog(planner=node.planner, context=ros.context))
            log.wait_count(0, 'connected')
            probe.wait_for(lambda: log.count_publishers(f'{node.planner}/events') > 0,
                           'the event log matched')
            plans: list[bool] = []
            stop = threading.Event()

            def ask_for_plans() -> None:
                while not stop.is_set():
                    response = probe.triggers['get_plan'].call(Trigger.Request(),
                                                               timeout_sec=TIMEOUT)
                    plans.append(response is not None and response.success)

            asker = threading.Thread(target=ask_for_plans)
            asker.start()
            sent: list[tuple[str, str, bool]] = []
            resets = 0
            revision = probe.feasible['revision']
            start = time.monotonic()

            def send(batch) -> None:
                nonlocal revision
                for kind, payload, accepted in batch:
                    due = start + len(sent) / RATE
                    if due > time.monotonic():
                        time.sleep(due - time.monotonic())    # pacing, not waiting on it
                    probe.send(kind, payload)
                    sent.append((SOURCE[kind], payload, accepted))
                    revision += accepted
                probe.wait_for(lambda: probe.feasible['revision'] >= revision,
                               f'~/feasible at revision {revision}')

            try:
                while True:
                    send(leaves)
                    send(arcs)
                    if len(sent) >= REPORTS:
                        break
                    assert probe.call('reset').success
                    revision += 1
                    resets += 1
                # Everything was answered; the last play ended where the core says.
                events = [e for e in log.wait_count(len(sent) + resets, 'an answer per report')
                          if e['source'] != 'reset']
            finally:
                stop.set()
                asker.join(timeout=TIMEOUT)
            assert len(events) == len(sent)
            for topic in SOURCE.values():
                mine = [(json.loads(p)['name'], ok) for t, p, ok in sent if t == topic]
                answers = [(e['name'], e['accepted']) for e in events if e['source'] == topic]
                assert answers == mine, f'{topic}: answers out of order or wrong'
            assert without_revision(probe.feasible) == without_revision(final)
            assert plans and all(plans), 'get_plan failed under load'
        assert node.stop() == 0
        assert 'Traceback' not in node.log()
    finally:
        node.close()

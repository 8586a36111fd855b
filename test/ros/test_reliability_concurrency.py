"""Two reporters at once: a robot executor and a human's perception, each a node of its own.

Reports for alternatives that exclude each other (the robot's h2 and the human's h5_human
both consume the leg and the plate) race: exactly one wins, the other is rejected with the
reason, and the final state is the core's after the accepted reports in the order the node
answered them on ~/events.
"""
from __future__ import annotations

import json
import math
import threading

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.outcomes import RejectionCode
from andor_planner.core.planner import HYPERARC, NODE
from andor_planner.core.session import Session

from reliability_harness import add_to, EventLog
from ros_harness import assert_code, assert_probe_matches, ExpectedState, Probe, TIMEOUT

LEGS = 4
PLAYS = 5


def replay_in_answer_order(top: str, events: list[dict]) -> ExpectedState:
    """The core's state after the accepted reports (and resets), in the order answered."""
    expected = ExpectedState(Session(load_graph(top)))
    for event in events:
        if event['action'] == 'reset':
            expected.session.reset()
        elif event['accepted']:
            outcome = expected.planner.report(event['action'], event['name'], event['graph'],
                                              event['agent'])
            assert outcome.accepted, (event, outcome.reason)
    return expected


def at_once(*sends) -> None:
    """Run the sends in threads of their own, released together."""
    barrier = threading.Barrier(len(sends))

    def run(send):
        barrier.wait(timeout=TIMEOUT)
        send()
    threads = [threading.Thread(target=run, args=(send,)) for send in sends]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=TIMEOUT)


def report(probe: Probe, kind: str, name: str, scope: str, agent: str = None):
    payload = {'name': name, 'graph': scope}
    if agent:
        payload['agent'] = agent
    return lambda: probe.send(kind, json.dumps(payload))


def test_exclusive_alternatives_reported_at_once_one_wins(ros, tmp_path):
    top = write_table(str(tmp_path / 'graph'), LEGS, hierarchical=True)
    ros.planner(graph_file=top, journal_file=str(tmp_path / 'journal.jsonl'))
    log = add_to(ros, EventLog(context=ros.context))
    robot, human = ros.probe(), ros.probe()
    ordered = ros.probe()           # the test's own sequential reports
    winners = {'robot': 0, 'human': 0}

    def answered(count: int) -> list[dict]:
        return log.wait_count(count, 'the answers')

    for play in range(PLAYS):
        if play:
            before = len(log.events)
            assert ordered.call('reset').success
            answered(before + 1)
        # The leaves and the plate, one by one (the topics are not ordered between them).
        for kind, name in [(NODE, 'Plate_initPose')] + [
                (NODE, f'Leg{i}_T') for i in range(1, LEGS + 1)] + [
                (HYPERARC, 'h0'), (NODE, 'Plate_assemblyPose')]:
            assert ordered.send_and_wait_event(kind, name)['accepted'], name
        for leg in range(1, LEGS + 1):
            scope = f'TableAssembly:h{leg}:ConnectLegPlate'
            before = len(log.events)
            at_once(report(robot, HYPERARC, 'h2', scope, 'robot'),
                    report(human, HYPERARC, 'h5_human', scope, 'human'))
            race = answered(before + 2)[before:before + 2]
            [winner] = [e for e in race if e['accepted']]
            [loser] = [e for e in race if not e['accepted']]
            assert {winner['name'], loser['name']} == {'h2', 'h5_human'}, race
            assert loser['graph'] == scope and loser['reason'], loser
            # The second found the leg and the plate taken, or the connection made.
            assert_code(loser, RejectionCode.CONSUMED, RejectionCode.NOT_OFFERED,
                        RejectionCode.ALREADY_SOLVED)
            winners[winner['agent']] += 1
            # Perception confirms what the winner made, then the leg.
            for name, where in [('Leg_Plate_Connected', scope),
                                (f'Leg{leg}_Plate_connected', 'TableAssembly')]:
                assert ordered.send_and_wait_event(
                    NODE, json.dumps({'name': name, 'graph': where}))['accepted']
        for kind, name in [(HYPERARC, f'h{max(21, LEGS + 1)}'), (NODE, 'Table_FinalPose')]:
            assert ordered.send_and_wait_event(kind, name)['accepted'], name
        ordered.wait_for(lambda: ordered.feasible['solved'], f'play {play} solved')

    expected = replay_in_answer_order(top, log.events)
    assert expected.planner.solved
    assert_probe_matches(ordered, expected, 'the final state')
    assert json.loads(ordered.call('get_plan').message) == expected.plan()
    assert sum(winners.values()) == PLAYS * LEGS


def test_robot_and_perception_play_side_by_side_on_both_topics(ros, tmp_path):
    """Each reporter acts on every new ~/feasible it sees, as a real one would: the robot
    runs the cheapest arc it is offered; the human runs a human arc when one is offered
    (racing the robot for the same leg), else confirms an offered node. Their views are
    often stale, so they collide; the node sorts it out."""
    top = write_table(str(tmp_path / 'graph'), LEGS, hierarchical=True)
    ros.planner(graph_file=top, journal_file=str(tmp_path / 'journal.jsonl'))
    log = add_to(ros, EventLog(context=ros.context))
    robot, human = ros.probe(), ros.probe()
    sent = {'robot': 0, 'human': 0}
    stop = threading.Event()

    def cost(item: dict) -> float:
        return math.inf if item['cost'] is None else item['cost']

    def act(probe: Probe, who: str) -> None:
        seen = None
        while not stop.is_set():
            with probe.changed:
                probe.changed.wait_for(lambda: stop.is_set() or (
                    probe.feasible is not None and probe.feasible['revision'] != seen), 1.0)
                doc = probe.feasible
            if stop.is_set() or doc is None or doc['revision'] == seen:
                continue
            seen = doc['revision']
            arcs = [i for i in doc['feasible'] if i['kind'] == HYPERARC and i['agent'] == who]
            nodes = [i for i in doc['feasible'] if i['kind'] == NODE and who == 'human']
            if not (arcs or nodes) or doc['solved']:
                continue
            item = min(arcs or nodes, key=cost)
            payload = {'name': item['name'], 'graph': item['graph']}
            if item['kind'] == HYPERARC:
                payload['agent'] = who
            probe.send(item['kind'], json.dumps(payload))
            sent[who] += 1

    threads = [threading.Thread(target=act, args=(robot, 'robot')),
               threading.Thread(target=act, args=(human, 'human'))]
    for thread in threads:
        thread.start()
    try:
        robot.wait_for(lambda: robot.feasible['solved'], 'the two reporters finishing',
                       timeout=TIMEOUT * 2)
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=TIMEOUT)
    events = log.wait_count(sent['robot'] + sent['human'], 'an answer for every report')
    assert len(events) == sent['robot'] + sent['human']
    assert all(e['reason'] for e in events)
    expected = replay_in_answer_order(top, events)
    assert expected.planner.solved
    assert_probe_matches(robot, expected, 'the final state')
    # Each leg was connected exactly once, whoever did it.
    for leg in range(1, LEGS + 1):
        scope = f'TableAssembly:h{leg}:ConnectLegPlate'
        done = [e for e in events if e['accepted'] and e['graph'] == scope
                and e['action'] == HYPERARC and e['name'] != 'h1']
        assert len(done) == 1, done
    # The race really happened: alternatives were reported against each other.
    lost = [e for e in events if not e['accepted'] and e['action'] == HYPERARC]
    assert lost, events

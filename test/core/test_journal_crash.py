"""Killed at any moment, a `Session` started again on its journal shows the state it last
acknowledged, or the one after when the change in flight was already on disk: reports,
undos, resets (each ends a journal segment) and run-time graph switches, SIGKILLed at
seeded points and at each step of starting a new segment.

The session runs in a child process (this file run as a script) that applies a seeded
sequence of changes, one per "go" it reads, and prints "ack <n>" after each. The test
computes the state after each prefix of the sequence without a journal, and compares.
"""
from __future__ import annotations

import functools
import os
import random
import signal
import subprocess
import sys
import time

from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import read_journal
from andor_planner.core.planner import NODE
from andor_planner.core.session import Session

from planner_snapshots import snapshot

SEED = 20261201
CHANGES = 160
RANDOM_KILLS = 20
#: Where a child dies while it starts a new segment (the reset or switch entry is on disk).
ROTATION_KILLS = ('before the link', 'after the link', 'after the rename')


def plan(seed: int, count: int) -> list[str]:
    """The changes of a run: mostly reports, some undos, resets and graph switches."""
    rng = random.Random(seed)
    return [rng.choice(('report',) * 6 + ('undo', 'reset', 'switch')) for _ in range(count)]


def apply(session: Session, change: str, graphs) -> None:
    """One change, decided from the session's own state (so the child and the test agree)."""
    if change == 'report':
        costed = [(item, cost) for item, cost in session.planner.feasible() if cost is not None]
        if costed:
            item = min(costed, key=lambda pair: (pair[1], pair[0].kind != NODE, pair[0].id))[0]
            assert session.report(item.kind, item.name, item.scope).accepted
    elif change == 'undo':
        session.undo()
    elif change == 'reset':
        assert session.reset().accepted
    else:
        other = graphs[1] if session.graph.content_hash == graphs[0].content_hash else graphs[0]
        assert session.switch_graph(other).accepted


def state(session: Session) -> tuple:
    return session.graph.content_hash, snapshot(session.planner)


@functools.lru_cache(maxsize=None)
def expected_states(top_one: str, top_two: str) -> list[tuple]:
    """The state after each prefix of the plan (index n: after n changes)."""
    graphs = (load_graph(top_one), load_graph(top_two))
    session = Session(graphs[0])
    states = [state(session)]
    for change in plan(SEED, CHANGES):
        apply(session, change, graphs)
        states.append(state(session))
    return states


def child(top_one: str, top_two: str, journal: str, start: int) -> None:
    """Resume on the journal, then apply the plan from change `start`, one per "go"."""
    graphs = (load_graph(top_one), load_graph(top_two))
    session = Session(load_graph(top_one), journal_file=journal)
    print('ready', flush=True)
    for number, change in enumerate(plan(SEED, CHANGES)[start:], start=start):
        command = sys.stdin.readline().split(maxsplit=1)
        if not command:
            return
        if len(command) == 2:
            _die_at(command[1].strip())
        apply(session, change, graphs)
        print(f'ack {number}', flush=True)


def _die_at(stage: str) -> None:
    """SIGKILL this process at `stage` of starting a new segment."""
    def kill():
        os.kill(os.getpid(), signal.SIGKILL)
    real_link, real_replace = os.link, os.replace

    def link(source, target):
        if stage == 'before the link':
            kill()
        real_link(source, target)
        if stage == 'after the link':
            kill()

    def rename(source, target):
        if stage != 'after the rename' and '.next-' in source:
            # No link was made: the kept segment's name already held this journal (linked by
            # a planner killed after its link). Up to the rename, that is the same state.
            kill()
        real_replace(source, target)
        if stage == 'after the rename' and '.next-' in source:
            kill()
    os.link, os.replace = link, rename


class Child:
    def __init__(self, tops: tuple[str, str], journal: str, start: int):
        self.process = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), *tops, journal, str(start)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.read() == 'ready'

    def read(self) -> str:
        return self.process.stdout.readline().strip()

    def change(self, number: int) -> None:
        self.process.stdin.write('go\n')
        self.process.stdin.flush()
        assert self.read() == f'ack {number}'

    def send(self, line: str) -> None:
        self.process.stdin.write(line + '\n')
        self.process.stdin.flush()

    def kill(self) -> None:
        self.process.kill()
        self.process.wait(timeout=60)
        self.process.stdin.close()
        self.process.stdout.close()


def restarted_state(top_one: str, journal: str) -> tuple:
    session = Session(load_graph(top_one), journal_file=journal)
    try:
        assert session.journal_error is None, session.journal_error
        return state(session)
    finally:
        session.close()


def test_sigkill_at_random_points_and_in_segment_rotation(tmp_path):
    tops = (write_table(tmp_path / 'one', 1), write_table(tmp_path / 'two', 2))
    journal = str(tmp_path / 'run.journal')
    states = expected_states(*tops)
    changes = plan(SEED, CHANGES)
    rng = random.Random(SEED)
    done = 0
    lives = [None] * RANDOM_KILLS + [(stage, kind) for stage in ROTATION_KILLS
                                     for kind in ('reset', 'switch')]
    rng.shuffle(lives)
    for life in lives:
        child = Child(tops, journal, done)
        for _ in range(rng.randint(0, 4)):
            child.change(done)
            done += 1
        if life is None:
            # The next change in flight, killed at once or some microseconds into it.
            child.send('go')
            spin = time.perf_counter() + rng.choice((0, 1e-4, 5e-4, 2e-3))
            while time.perf_counter() < spin:
                pass
            child.kill()
            now = restarted_state(tops[0], journal)
            assert now in (states[done], states[done + 1]), f'after change {done}'
            done += now == states[done + 1]
        else:
            stage, kind = life
            while changes[done] != kind:
                child.change(done)
                done += 1
            child.send(f'go {stage}')
            assert child.process.wait(timeout=60) == -signal.SIGKILL
            child.kill()
            # The entry was on disk before the segment was started: the change holds.
            assert restarted_state(tops[0], journal) == states[done + 1], \
                f'{kind} killed {stage}'
            # And the restart cleared the new segment the killed planner had begun.
            assert not [name for name in os.listdir(tmp_path) if '.next-' in name], \
                f'{kind} killed {stage}: a staged segment left behind'
            done += 1
    child = Child(tops, journal, done)
    while done < CHANGES:
        child.change(done)
        done += 1
    child.kill()
    assert restarted_state(tops[0], journal) == states[-1]
    # Every kept segment is a whole journal, and each ends with the change that ended it.
    kept = sorted(int(name.rsplit('.', 1)[1]) for name in os.listdir(tmp_path)
                  if name.startswith('run.journal.') and name.rsplit('.', 1)[1].isdigit())
    assert kept and kept == list(range(1, len(kept) + 1))
    for number in kept:
        contents = read_journal(f'{journal}.{number}')
        assert contents.warnings == () and contents.entries
        assert type(contents.entries[-1]).__name__ in ('ResetEntry', 'GraphEntry')


if __name__ == '__main__':
    child(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]))

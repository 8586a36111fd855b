#!/usr/bin/env python3
"""Benchmark of the planner's edges: a deep include chain, a long journal, an alias bomb.

Usage:
    python benchmarks/bench_edges.py                  # chain 20 000 deep, journal 100 000
    python benchmarks/bench_edges.py --depth 5000 --entries 10000

Each case runs in a fresh child process, so its time and peak memory (maximum resident set
size) are its own:

* include chain: ``L0.txt`` refined by ``L1.txt`` ... ``L<depth-1>.txt``, one arc each;
  ``check_graph`` on the top file (loaded, or refused with the reason).
* journal replay: a journal of ``entries`` entries (reports of the cheapest item of a
  flat table of ``legs`` legs, then of 2 legs, played to the end, then undone step by step,
  again and again), written through `Session`; then the start-up of a new `Session` on it
  (read, check, replay). Then the same with a reset every 1000 entries: each reset starts a
  new segment, so the start-up replays only the last.
* agents alias bomb: a YAML agents file of nine nested aliases (10^9 nodes once expanded),
  read by `load_agents_file` (time limit 60 s, memory limit 2 GiB).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def write_chain(folder: str, depth: int) -> str:
    for i in range(depth):
        lower = f'L{i + 1}' if i + 1 < depth else '-'
        with open(os.path.join(folder, f'L{i}.txt'), 'w', encoding='utf-8') as stream:
            stream.write(f'G{i} 2 r\nr 0\nx 0\nh 1 r 1 {lower}\nx\n')
    return os.path.join(folder, 'L0.txt')


def child_chain(top: str) -> dict:
    from andor_planner.core.graph import check_graph
    start = time.perf_counter()
    graph, problems = check_graph(top)
    seconds = time.perf_counter() - start
    errors = [p for p in problems if p.is_error]
    return {'seconds': seconds, 'loaded': graph is not None,
            'first_error': str(errors[0])[:160] if errors else ''}


def write_journal(folder: str, entries: int, legs: int, reset_every: int = 0
                  ) -> tuple[str, str]:
    """A journal of `entries` entries on a flat table of `legs` legs: the cheapest play in
    one batch (one fsync), undone step by step, again and again; with `reset_every`, a
    reset (which ends a segment) after about that many entries."""
    from andor_planner.core.generate import write_table
    from andor_planner.core.graph import load_graph
    from andor_planner.core.planner import Planner
    from andor_planner.core.session import Session
    top = write_table(os.path.join(folder, 'table'), legs)
    graph = load_graph(top)
    scratch = Planner(graph)
    play = []
    while not scratch.solved:
        item = min((pair for pair in scratch.feasible() if pair[1] is not None),
                   key=lambda pair: (pair[1], pair[0].kind != 'node', pair[0].id))[0]
        assert scratch.report(item.kind, item.name, item.scope).accepted
        play.append((item.kind, json.dumps({'name': item.name, 'graph': item.scope})))
    journal = os.path.join(folder, 'run.journal')
    session = Session(graph, journal_file=journal)
    written = since_reset = 0
    while written < entries:
        batch = play[:entries - written]
        assert all(o.accepted for outcomes in session.submit_all(batch) for o in outcomes)
        written += len(batch)
        since_reset += len(batch)
        if reset_every and since_reset >= reset_every and written < entries:
            assert session.reset().accepted
            written += 1
            since_reset = 0
            continue
        for _ in range(min(len(batch), entries - written)):
            assert session.undo().accepted
            written += 1
            since_reset += 1
    session.close()
    return top, journal


def child_replay(top: str, journal: str) -> dict:
    from andor_planner.core.graph import load_graph
    from andor_planner.core.session import Session
    graph = load_graph(top)
    start = time.perf_counter()
    session = Session(graph, journal_file=journal)
    seconds = time.perf_counter() - start
    replayed = session.replayed
    session.close()
    return {'seconds': seconds, 'replayed': replayed}


#: Nine levels of aliases, each ten of the one before: 10^9 strings once expanded. Under
#: "human", whose value an error message names.
ALIAS_BOMB = 'human:\n  - &a0 [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
    f'  - &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']\n' for i in range(1, 9))


def child_alias_bomb(path: str) -> dict:
    limit = 2 << 30
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from andor_planner.core.agents import AgentsFileError, load_agents_file
    start = time.perf_counter()
    try:
        load_agents_file(path)
        outcome = 'loaded'
    except AgentsFileError as err:
        outcome = f'refused ({len(str(err))} characters): {str(err)[:120]}'
    except MemoryError:
        outcome = 'MemoryError'
    return {'seconds': time.perf_counter() - start, 'outcome': outcome}


#: With --json, one JSON object per line and case instead of the text lines.
JSON_OUTPUT = False


def emit(case: str, label: str, text: str, **fields: object) -> None:
    """Print one result: a line for people, or with --json one object per line."""
    if JSON_OUTPUT:
        print(json.dumps({'case': case, 'label': label.strip(), **fields}), flush=True)
    else:
        print(f'{label}: {text}', flush=True)


def run_child(label: str, *args: str, timeout: float = 600) -> None:
    case = args[0]
    start = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, __file__, '--child', *args], capture_output=True,
                             text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        emit(case, label, f'did not finish in {timeout:.0f} s', outcome='timeout',
             timeout_s=timeout)
        return
    wall = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode:
        tail = out.stderr.strip().splitlines()[-1:]
        emit(case, label, f'FAILED after {wall:.1f} s: {tail}', outcome='failed',
             wall_s=wall, error=tail)
        return
    result = json.loads(out.stdout)
    # ru_maxrss of the children is the largest of any child so far: each case runs after
    # smaller ones, or is reported on its own.
    peak = usage.ru_maxrss / 1024
    emit(case, label, f'{json.dumps(result)}, peak RSS {peak:.0f} MiB', **result,
         peak_rss_mib=round(peak, 1))


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == '--child':
        case = sys.argv[2]
        result = {'chain': lambda: child_chain(sys.argv[3]),
                  'replay': lambda: child_replay(sys.argv[3], sys.argv[4]),
                  'bomb': lambda: child_alias_bomb(sys.argv[3])}[case]()
        print(json.dumps(result))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--depth', type=int, default=20_000)
    parser.add_argument('--entries', type=int, default=100_000)
    parser.add_argument('--legs', type=int, default=100, help='flat table of the journal')
    parser.add_argument('--only', choices=('bomb', 'chain', 'replay'))
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    args = parser.parse_args()
    global JSON_OUTPUT
    JSON_OUTPUT = args.json
    if not args.json:
        print(f'python {sys.version.split()[0]}, {os.cpu_count()} cpus, {os.uname().machine}')
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, 'bomb'):
            bomb = os.path.join(tmp, 'agents.yaml')
            with open(bomb, 'w', encoding='utf-8') as stream:
                stream.write(ALIAS_BOMB)
            run_child('agents file alias bomb', 'bomb', bomb, timeout=60)
        if args.only in (None, 'replay'):
            for legs, reset_every in ((args.legs, 0), (2, 0), (args.legs, 1000)):
                folder = os.path.join(tmp, f'journal{legs}-{reset_every}')
                os.mkdir(folder)
                start = time.perf_counter()
                top, journal = write_journal(folder, args.entries, legs, reset_every)
                label = (f'journal of {args.entries} entries, flat table of {legs} legs'
                         + (f', a reset every {reset_every}' if reset_every else ''))
                written = time.perf_counter() - start
                size = os.path.getsize(journal)
                emit('journal', label, f'written in {written:.1f} s, {size} bytes in the '
                     'current segment', entries=args.entries, legs=legs,
                     reset_every=reset_every, written_s=round(written, 3), segment_bytes=size)
                run_child(f'  start-up (read, check, replay) of the {label}', 'replay', top,
                          journal)
        if args.only in (None, 'chain'):
            folder = os.path.join(tmp, 'chain')
            os.mkdir(folder)
            top = write_chain(folder, args.depth)
            run_child(f'include chain {args.depth} deep', 'chain', top)


if __name__ == '__main__':
    main()

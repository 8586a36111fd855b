"""SPEC 1: whatever bytes a graph file holds, loading returns problems or a graph, fast.

Seeded random mutations of valid files (tokens and lines deleted, duplicated, swapped and
inserted; random bytes; truncation; absurd counts and costs). For each mutant `check_graph`
must return (graph, problems) or (None, problems with at least one error), never raise,
and finish within a time budget. A graph it returns must be usable by the planner.
"""
from __future__ import annotations

import os
import random
import signal
import time

import pytest

from andor_planner.core.generate import connection_graph, flat_table, hierarchical_table
from andor_planner.core.graph import check_graph
from andor_planner.core.planner import Planner
from andor_planner.core.problems import Problem

#: Seconds one mutant may take (loading and a few planner steps); a hang fails the test.
BUDGET = 2.0

SMALL = '''# a small graph with the extensions
Small 4 r   # header
r 0

a 0.5
b 2
c 0
h0 2 r 1 -
a
b
h1_human 1 r 3 -   # alternative
c
'''

WORDS = ['-', '#', '0', '1', '2', '0.5', '.5', '5.', '-1', '-0.5', 'nan', 'inf', '1e3',
         '1e999999999', '9' * 5000, '0.' + '9' * 5000, str(10 ** 12), str(10 ** 30), 'h0',
         'r', 'Plate_initPose', 'Table_FinalPose', 'basic_connection', 'basic_connection.txt',
         'TableAssembly', 'TableAssembly.txt', 'Small', '../x', '/', '.', '..', '\u00e9',
         '\u2028', '\x0b', '\x0c', '\r', '\t', '\ufeff', 'x' * 3000]


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One random edit of a file's bytes."""
    text = data.decode('utf-8', 'replace')
    kind = rng.randrange(11)
    if kind <= 3:
        tokens = text.split(' ') if rng.random() < 0.3 else text.split()
        if not tokens:
            return data + rng.choice(WORDS).encode()
        i, j = rng.randrange(len(tokens)), rng.randrange(len(tokens))
        if kind == 0:
            del tokens[i]
        elif kind == 1:
            tokens.insert(i, tokens[i])
        elif kind == 2:
            tokens[i], tokens[j] = tokens[j], tokens[i]
        else:
            tokens.insert(i, rng.choice(WORDS))
        sep = rng.choice([' ', '\n'])
        return sep.join(tokens).encode('utf-8', 'surrogatepass')
    if kind <= 7:
        lines = text.split('\n')
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        if kind == 4:
            del lines[i]
        elif kind == 5:
            lines.insert(i, lines[j])
        elif kind == 6:
            lines[i], lines[j] = lines[j], lines[i]
        else:
            lines.insert(i, ' '.join(rng.choice(WORDS) for _ in range(rng.randint(1, 6))))
        return '\n'.join(lines).encode('utf-8', 'surrogatepass')
    if kind == 8:
        at = rng.randrange(len(data) + 1)
        junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        return data[:at] + junk + data[at:]
    if kind == 9:
        return data[:rng.randrange(len(data) + 1)]
    # A count replaced by something absurd.
    tokens = text.split('\n')
    i = rng.randrange(len(tokens))
    words = tokens[i].split()
    if len(words) >= 2:
        words[1] = rng.choice([str(10 ** 12), '0', '-3', '1' + '0' * 4999, '1e9'])
        tokens[i] = ' '.join(words)
    return '\n'.join(tokens).encode()


class Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise Timeout()


def check_mutant(folder: str, files: dict[str, bytes], top: str) -> str:
    """Write the files, load the top one under the time budget; return 'graph'/'errors'."""
    for name, data in files.items():
        with open(os.path.join(folder, name), 'wb') as stream:
            stream.write(data)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, BUDGET)
    try:
        started = time.monotonic()
        graph, problems = check_graph(os.path.join(folder, top))
        assert all(isinstance(p, Problem) and p.message and isinstance(p.line, int)
                   and isinstance(p.column, int) and p.line >= 0 and p.column >= 0
                   for p in problems)
        errors = [p for p in problems if p.is_error]
        if graph is None:
            assert errors, 'no graph and no error'
            return 'errors'
        assert not errors, 'a graph returned despite errors: half-loaded'
        planner = Planner(graph, lower_leaves='report')
        for _ in range(5):
            items = planner.feasible()
            if not items or planner.solved:
                break
            planner.report(items[0][0].kind, items[0][0].name, items[0][0].scope)
        planner.plan()
        planner.assignments()
        assert time.monotonic() - started < BUDGET
        return 'graph'
    except Timeout:
        raise AssertionError(f'loading took more than {BUDGET} s (hang)') from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


BASES = {
    'flat': ({'TableAssembly.txt': flat_table(2)}, 'TableAssembly.txt'),
    'small': ({'Small.txt': SMALL}, 'Small.txt'),
    'hierarchical': ({'TableAssembly.txt': hierarchical_table(2),
                      'basic_connection.txt': connection_graph()}, 'TableAssembly.txt'),
}


@pytest.mark.parametrize('base', sorted(BASES))
def test_mutated_files_give_problems_or_a_graph(tmp_path, base):
    files, top = BASES[base]
    rng = random.Random(f'fuzz-{base}')
    outcomes = {'graph': 0, 'errors': 0}
    failures = []
    for case in range(700):
        mutant = {name: text.encode() for name, text in files.items()}
        target = rng.choice(sorted(mutant)) if rng.random() < 0.3 else top
        for _ in range(rng.randint(1, 4)):
            mutant[target] = mutate(mutant[target], rng)
        folder = tmp_path / str(case)
        folder.mkdir()
        try:
            outcomes[check_mutant(str(folder), mutant, top)] += 1
        except Exception as err:  # collect them all: one bug class shows many ways
            failures.append(f'case {case} ({folder}): {type(err).__name__}: '
                            f'{str(err)[:200]}')
    assert not failures, f'{len(failures)} mutants broke the loader:\n' + '\n'.join(
        failures[:15])
    # The mutations must not all be trivially fatal (nor all harmless).
    assert outcomes['graph'] > 20 and outcomes['errors'] > 200, outcomes


def test_absurd_numbers_are_problems_not_crashes(tmp_path):
    """Numbers Python cannot (or should not) turn into ints and fractions: each one is a
    located error saying it is out of range, never a ValueError or an hours-long expansion."""
    cases = {
        'G 1000000000000 r\nr 0\n': (1, 3, 'declares 1000000000000 nodes but only 1'),
        'G ' + '9' * 5000 + ' r\nr 0\n': (1, 3, 'positive integer of at most 30 digits'),
        'G 1 r\nr ' + '9' * 5000 + '\n': (2, 3, 'out of range'),
        'G 2 r\nr 0\na 0\nh0 ' + '7' * 5000 + ' r 1 -\na\n': (4, 4, 'at most 30 digits'),
        'G 1 r\nr 1e999999999\n': (2, 3, "cost '1e999999999', which is out of range"),
        'G 1 r\nr 0.' + '3' * 5000 + '\n': (2, 3, 'out of range'),
        'G 1 r\nr -1e999999999\n': (2, 3, 'negative cost'),
    }
    for text, (line, column, says) in cases.items():
        assert check_mutant(str(tmp_path), {'G.txt': text.encode()}, 'G.txt') == 'errors'
        _, problems = check_graph(str(tmp_path / 'G.txt'))
        (e,) = problems
        assert (e.line, e.column) == (line, column) and says in e.message, str(e)
        assert len(e.message) < 300           # a 5000-digit token is not echoed in full
    # In range, exponents and long integers are exact.
    (tmp_path / 'G.txt').write_text(
        'G 2 r\nr 1e30\na 0\nh0 1 r 123456789012345678901234567890 -\na\n')
    graph, problems = check_graph(str(tmp_path / 'G.txt'))
    assert problems == [] and graph.nodes[0].cost == 10 ** 30
    assert graph.arcs[0].cost == 123456789012345678901234567890

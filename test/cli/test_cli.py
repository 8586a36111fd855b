"""The `andor` command line as a user runs it: a real process, its output and exit code."""
import json
import os
import subprocess
import sys

import pytest

ENV = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF')


def andor(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'andor_planner.cli', *args],
                          capture_output=True, text=True, timeout=120, cwd=cwd, env=ENV)


@pytest.fixture
def flat1(tmp_path):
    out = andor('generate', 'table', '--legs', '1', '-o', str(tmp_path / 'flat1'))
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_generate_writes_the_table_family(tmp_path):
    out = andor('generate', 'table', '--legs', '4', '--hierarchical', '-o', str(tmp_path))
    assert out.returncode == 0
    assert os.path.isfile(tmp_path / 'TableAssembly_hierarchical.txt')
    assert os.path.isfile(tmp_path / 'basic_connection.txt')
    show = json.loads(andor('show', out.stdout.strip(), '--json').stdout)
    assert show['instances'] == 5
    assert show['depth'] == 2
    assert show['best_cost'] == 6


def test_simulate_prints_the_golden_trace(flat1):
    out = andor('simulate', flat1, '--policy', 'cheapest')
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == ('step 0 feasible: N Plate_initPose 3, N Leg1_T 3  '
                        '-> solve node Plate_initPose')
    assert lines[4] == ('step 4 feasible: H h1 4, H h2 2, H h5_human 6  '
                        '-> solve hyperarc h2')
    assert lines[-1] == 'solved in 8 steps'


def test_simulate_json_lines_and_summary(flat1):
    out = andor('simulate', flat1, '--json')
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert rows[0]['feasible'] == [
        {'kind': 'node', 'graph': 'TableAssembly', 'name': 'Plate_initPose', 'cost': 3},
        {'kind': 'node', 'graph': 'TableAssembly', 'name': 'Leg1_T', 'cost': 3}]
    assert rows[0]['chosen']['name'] == 'Plate_initPose'
    step4 = {i['name']: (i['cost'], i['agent']) for i in rows[4]['feasible']}
    assert step4 == {'h1': (4, 'robot'), 'h2': (2, 'robot'), 'h5_human': (6, 'human')}
    assert rows[-1] == {'solved': True, 'steps': 8, 'failures': 0, 'dead_end': False,
                        'dead_end_reason': None, 'remaining_cost': 0}


def test_simulate_hierarchical_report_mode_takes_6n_plus_5(tmp_path):
    top = andor('generate', 'table', '--legs', '3', '--hierarchical', '-o',
                str(tmp_path)).stdout.strip()
    out = andor('simulate', top, '--lower-leaves', 'report', '--json')
    assert json.loads(out.stdout.splitlines()[-1])['steps'] == 23


def test_random_policy_is_reproducible_by_seed(tmp_path):
    top = andor('generate', 'table', '--legs', '3', '-o', str(tmp_path)).stdout.strip()
    first = andor('simulate', top, '--policy', 'random', '--seed', '7')
    again = andor('simulate', top, '--policy', 'random', '--seed', '7')
    assert first.stdout == again.stdout
    assert first.returncode in (0, 1)


def test_random_policy_can_end_in_a_dead_end(tmp_path):
    graph = tmp_path / 'g.txt'
    # Two leaves, two arcs needing both: whichever runs first consumes a leaf the root's
    # only way needs.
    graph.write_text('G 4 root\nroot 0\nx 0\na 0\nb 0\n'
                     'h1 1 x 1 -\na\n'
                     'h2 2 root 1 -\nx\na\n')
    out = andor('simulate', str(graph), '--policy', 'random', '--seed', '1', '--json')
    summary = json.loads(out.stdout.splitlines()[-1])
    assert summary['dead_end'] is True
    assert 'consumed' in summary['dead_end_reason']
    assert out.returncode == 1


def test_validate_reports_every_problem_with_location(tmp_path):
    bad = tmp_path / 'bad.txt'
    bad.write_text('G 2 root\nroot 0\nleaf -3\nh1 1 root 1 -\nnowhere\n')
    out = andor('validate', str(bad))
    assert out.returncode == 1
    assert f'{bad}:3:6: error: node \'leaf\' has a negative cost' in out.stdout
    assert f'{bad}:5:1: error: hyper-arc \'h1\' has child \'nowhere\'' in out.stdout
    assert 'Traceback' not in out.stdout + out.stderr
    problems = json.loads(andor('validate', str(bad), '--json').stdout)
    assert {(p['line'], p['column'], p['severity']) for p in problems} >= {
        (3, 6, 'error'), (5, 1, 'error')}
    assert all(set(p) == {'file', 'line', 'column', 'severity', 'message'} for p in problems)


def test_validate_ok_and_missing_file(tmp_path, flat1):
    ok = andor('validate', flat1)
    assert ok.returncode == 0
    assert 'ok: 1 graph instance(s), 6 nodes, 7 hyper-arcs' in ok.stdout
    missing = andor('validate', str(tmp_path / 'nope.txt'))
    assert missing.returncode == 1
    assert 'cannot read the file' in missing.stdout
    assert 'Traceback' not in missing.stdout + missing.stderr


def test_plan_lists_steps_children_first(flat1):
    out = andor('plan', flat1, '--json')
    doc = json.loads(out.stdout)
    assert doc['schema'] == 'andor_planner/plan/1'
    assert doc['remaining_cost'] == 3
    names = [s['name'] for s in doc['steps']]
    assert len(names) == 8
    assert names.index('Plate_initPose') < names.index('h0') < names.index(
        'Plate_assemblyPose') < names.index('h2') < names.index('h31')
    assert names[-1] == 'Table_FinalPose'


def test_show_counts_the_shipped_example():
    graph = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs', 'TableAssembly.txt')
    doc = json.loads(andor('show', graph, '--json').stdout)
    assert (doc['graph'], doc['instances'], doc['nodes'], doc['hyperarcs'], doc['depth'],
            doc['best_cost']) == ('TableAssembly', 3, 15, 14, 2, 4)
    assert [i['graph'] for i in doc['instance_list']] == [
        'TableAssembly', 'TableAssembly:h1:ConnectLegPlate', 'TableAssembly:h2:ConnectLegPlate']


def test_dot_has_a_cluster_per_instance(tmp_path):
    graph = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs', 'TableAssembly.txt')
    out = andor('dot', graph, '-o', str(tmp_path / 'g.dot'))
    assert out.returncode == 0
    text = (tmp_path / 'g.dot').read_text()
    assert text.startswith('digraph andor {')
    assert text.count('subgraph cluster_') == 3


def test_bad_usage_exits_2_without_traceback(flat1):
    for args in (['simulate', flat1, '--policy', 'fastest'], ['generate', 'table'],
                 ['generate', 'table', '--legs', '0'], [], ['frobnicate']):
        out = andor(*args)
        assert out.returncode == 2, args
        assert 'Traceback' not in out.stderr


def test_journal_and_replay_agree(tmp_path, flat1):
    journal = tmp_path / 'run.jsonl'
    out = andor('simulate', flat1, '--journal', str(journal), '--json')
    assert out.returncode == 0
    lines = journal.read_text().splitlines()
    assert json.loads(lines[0])['schema'] == 'andor_planner/journal/2'
    assert len(lines) == 1 + 8
    state = json.loads(andor('replay', str(journal), '--json').stdout)
    assert state['solved'] is True
    assert state['journal_entries'] == 8
    # Half a journal leads to the state after four reports.
    (tmp_path / 'half.jsonl').write_text('\n'.join(lines[:5]) + '\n')
    half = json.loads(andor('replay', str(tmp_path / 'half.jsonl'), '--json').stdout)
    assert half['progress']['done'] == 4
    assert [i['name'] for i in half['feasible']] == ['h1', 'h2', 'h5_human']


def test_help_explains_each_command():
    out = andor('--help')
    for command in ('validate', 'show', 'plan', 'simulate', 'replay', 'dot', 'generate'):
        assert command in out.stdout
    sim = andor('simulate', '--help').stdout
    assert '--lower-leaves' in sim and '--seed' in sim and 'cheapest' in sim


def test_simulate_with_an_unwritable_journal_says_so(tmp_path, flat1):
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    out = andor('simulate', flat1, '--journal', str(blocker / 'run.jsonl'))
    assert out.returncode == 1
    assert 'Not a directory' in out.stderr and 'leave out --journal' in out.stderr
    assert 'Traceback' not in out.stderr


SHIPPED = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs', 'TableAssembly.txt')
LEG1 = 'TableAssembly:h1:ConnectLegPlate'


def test_simulate_with_failures_routes_around_them(tmp_path):
    out = andor('simulate', SHIPPED, '--fail', f'{LEG1}:h2', '--fail', f'{LEG1}:h3',
                '--json', '--journal', str(tmp_path / 'run.jsonl'))
    assert out.returncode == 0, out.stderr
    *steps, summary = [json.loads(line) for line in out.stdout.splitlines()]
    failed = [s['chosen']['name'] for s in steps if s['outcome'] == 'failed']
    assert failed == ['h2', 'h3']
    after = steps[[s['outcome'] for s in steps].index('failed', 6) + 1]['chosen']
    assert (after['graph'], after['name'], after['agent']) == (LEG1, 'h4_human', 'human')
    assert summary['solved'] and summary['failures'] == 2
    # The journal holds the failures: replaying it gives the solved state.
    replayed = json.loads(andor('replay', str(tmp_path / 'run.jsonl'), '--json').stdout)
    assert replayed['solved'] and replayed['journal_entries'] == len(steps)


def test_simulate_with_a_failure_rate_is_reproducible_and_ends():
    runs = [andor('simulate', SHIPPED, '--fail-rate', '0.3', '--seed', '4', '--json')
            for _ in range(2)]
    assert runs[0].stdout == runs[1].stdout
    summary = json.loads(runs[0].stdout.splitlines()[-1])
    assert summary['solved'] or summary['dead_end_reason']
    assert summary['failures'] == sum('"outcome":"failed"' in line
                                      for line in runs[0].stdout.splitlines())


def test_simulate_refuses_a_failure_of_an_arc_that_does_not_exist():
    out = andor('simulate', SHIPPED, '--fail', 'TableAssembly:h9')
    assert out.returncode == 2 and "no hyper-arc 'h9'" in out.stderr
    out = andor('simulate', SHIPPED, '--fail-rate', '1.5')
    assert out.returncode == 2

#!/usr/bin/env python3
"""Write docs/performance.md from the benchmarks' ``--json`` output.

Usage (from the checkout, after scripts/setup_venv.sh, with the venv's Python so the node
measured is this checkout's)::

    .venv/bin/python scripts/perf_report.py REFERENCE_GRAPHS_DIR      # run, then write
    .venv/bin/python scripts/perf_report.py --render-only             # write from the JSON

Every figure of docs/performance.md comes from this script: it runs each benchmark with
``--json`` (short runs: the machine is shared), keeps their output in
benchmarks/results.json (the machine, the date, the commands and every record), and renders
the Markdown from that file. Nobody edits docs/performance.md by hand; run this again.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import time
from typing import Any, Optional

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, 'benchmarks', 'results.json')
REPORT = os.path.join(ROOT, 'docs', 'performance.md')

#: (key, title, arguments after the script, what the case measures). ``{ref}`` is the
#: reference graphs folder. Runs are short on purpose: the machine is shared.
BENCHMARKS: list[tuple[str, str, list[str], str]] = [
    ('core', 'The planning core (bench_core.py)',
     ['bench_core.py', '{ref}', '--json', '--repeats', '3'],
     'Each graph in a fresh process: load (file read and checked, hierarchy built, planner '
     'made, first feasible set), then a full cheapest-first run in which one step is a '
     'report, the feasible set with costs, and the client\'s choice of the next item. '
     'Medians of 3 interleaved repeats.'),
    ('node', 'Through the node (bench_node.py)',
     ['bench_node.py', '--graphs', 'shipped,flat-1000,flat-10000', '--reports', '20',
      '--json'],
     'A client in another process sends one report every 200 ms and times it until the '
     '`~/feasible` it leads to arrives; the transport floor is the same message size sent '
     'by a plain publisher in the same run. No journal.'),
    ('startup', 'Node start-up, piece by piece (bench_node.py --phases)',
     ['bench_node.py', '--phases', 'flat-10000', '--json'],
     'Where the start-up of a node on a 10 000-leg flat table goes, phase by phase.'),
    ('load', 'Under load (bench_load.py)',
     ['bench_load.py', '--rates', '1000,5000', '--duration', '10', '--runs', '1', '--json'],
     'Node and publisher as separate processes, journal on, a generated 20-leg hierarchical '
     'table, 10 s per target rate; latency from sending an accepted report to receiving a '
     '`~/feasible` that includes it; lost: reports never answered on `~/events`.'),
    ('edges', 'Edges of the core (bench_edges.py)',
     ['bench_edges.py', '--depth', '5000', '--entries', '10000', '--json'],
     'A deep include chain, a long journal replayed at start-up (with and without resets), '
     'an agents file that is an alias bomb; each case in a fresh process.'),
    ('node_edges', 'Edges of the node (bench_node_edges.py)',
     ['bench_node_edges.py', '--switch-legs', '3000', '--bursts', '20000', '--json'],
     'A run-time switch to a large hierarchical table (the reply, the switch, the old '
     'graph\'s service and report round trips meanwhile), and a burst of reports sent as '
     'fast as a writer can, counted by a reliable keep-all subscriber of `~/events`.'),
]


def machine() -> dict[str, Any]:
    """The machine the figures were measured on, from /proc."""
    model = ''
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    memory_kib = 0
    try:
        with open('/proc/meminfo', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('MemTotal:'):
                    memory_kib = int(line.split()[1])
    except OSError:
        pass
    return {'cpu': model or platform.processor() or platform.machine(),
            'cores': os.cpu_count(), 'memory_gib': round(memory_kib / 1024 ** 2, 1),
            'arch': platform.machine(), 'python': platform.python_version(),
            'kernel': platform.release()}


def load_average() -> str:
    try:
        with open('/proc/loadavg', encoding='utf-8') as stream:
            return ' '.join(stream.read().split()[:3])
    except OSError:
        return ''


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(['git', '-C', ROOT, *args], capture_output=True, text=True,
                              check=False).stdout.strip()
    head = git('rev-parse', '--short', 'HEAD')
    dirty = git('status', '--porcelain', '--untracked-files=no', '--', 'andor_planner')
    return head + (' with uncommitted changes to andor_planner/' if dirty else '')


def json_records(text: str) -> tuple[list[dict], list[str]]:
    """The JSON objects a benchmark printed (one per line, or one indented list), and its
    other lines (failures it printed as text)."""
    decoder = json.JSONDecoder()
    records: list[dict] = []
    other: list[str] = []
    position, length = 0, len(text)
    while position < length:
        end = text.find('\n', position)
        end = length if end < 0 else end
        line = text[position:end].strip()
        if line[:1] in ('{', '['):
            value, stop = decoder.raw_decode(text, text.index(line[0], position))
            values = value if isinstance(value, list) else [value]
            for item in values:
                # bench_load --runs N prints a list of runs, each a list of rates.
                records.extend(item if isinstance(item, list) else [item])
            position = stop
            continue
        if line:
            other.append(line)
        position = end + 1
    return records, other


def run(reference: str) -> dict[str, Any]:
    """Run every benchmark and return what results.json holds."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out: dict[str, Any] = {
        'date': datetime.datetime.now(datetime.timezone.utc).date().isoformat(),
        'machine': machine(), 'commit': commit(), 'load_average_before': load_average(),
        'benchmarks': {}}
    for key, _title, args, _method in BENCHMARKS:
        argv = [a.replace('{ref}', reference) for a in args]
        command = [sys.executable, os.path.join(ROOT, 'benchmarks', argv[0]), *argv[1:]]
        print(f'== {key}: {" ".join(["benchmarks/" + argv[0], *argv[1:]])}', flush=True)
        start = time.monotonic()
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=ROOT,
                              check=False)
        records, other = json_records(done.stdout)
        out['benchmarks'][key] = {
            'command': ' '.join(['benchmarks/' + argv[0],
                                 *('REFERENCE_GRAPHS_DIR' if a == reference else a
                                   for a in argv[1:])]),
            'exit_code': done.returncode, 'seconds': round(time.monotonic() - start, 1),
            'records': records, 'notes': other,
            'stderr_tail': done.stderr.strip().splitlines()[-3:] if done.returncode else []}
        print(f'   {len(records)} record(s), exit code {done.returncode}', flush=True)
    out['load_average_after'] = load_average()
    return out


def cell(value: Any) -> str:
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if value == 0:
            return '0'
        digits = 3 if abs(value) < 1 else 2 if abs(value) < 100 else 0
        return f'{value:.{digits}f}'
    if isinstance(value, (list, dict)):
        return '`' + json.dumps(value) + '`'
    if value is None:
        return ''
    # Temporary folders of the run say nothing about the measurement.
    return re.sub(r'/tmp/[^ :]*/', '', str(value)).replace('|', '\\|').replace('\n', ' ')


#: Columns left out of the tables: where a case's files were (temporary folders, this
#: checkout), not what was measured.
HIDDEN = ('file', 'core')


def flatten(record: dict) -> dict:
    """One level of nesting as columns: ``latency_ms: {median, p99}`` becomes
    ``latency_ms median`` and ``latency_ms p99``."""
    out: dict = {}
    for key, value in record.items():
        if key in HIDDEN:
            continue
        if isinstance(value, dict):
            for inner, item in value.items():
                out[f'{key} {inner}'] = item
        else:
            out[key] = value
    return out


def table(records: list[dict]) -> list[str]:
    """A Markdown table of records, one column per key (in the order they first appear)."""
    if not records:
        return ['(no records)']
    records = [flatten(r) for r in records]
    keys: list[str] = []
    for record in records:
        keys.extend(k for k in record if k not in keys)
    lines = ['| ' + ' | '.join(keys) + ' |', '|' + '---|' * len(keys)]
    lines += ['| ' + ' | '.join(cell(r.get(k)) for k in keys) + ' |' for r in records]
    return lines


def tables(records: list[dict]) -> list[str]:
    """One table, or one per ``case`` when the records are of several kinds."""
    cases = list(dict.fromkeys(r.get('case') for r in records))
    if len(cases) <= 1:
        return table(records)
    lines: list[str] = []
    for case in cases:
        rows = [{k: v for k, v in r.items() if k != 'case'} for r in records
                if r.get('case') == case]
        lines += ['', f'`{case}`:', ''] + table(rows)
    return lines[1:]


def render(results: dict[str, Any]) -> str:
    m = results['machine']
    lines = [
        '# Performance',
        '',
        '<!-- Written by scripts/perf_report.py from benchmarks/results.json: do not edit by',
        '     hand; run `.venv/bin/python scripts/perf_report.py REFERENCE_GRAPHS_DIR`. -->',
        '',
        'Every figure on this page was measured by the benchmarks under `benchmarks/` and '
        'written here by `scripts/perf_report.py` from their `--json` output; the raw '
        'records are in `benchmarks/results.json`. Other pages link here instead of '
        'quoting figures.',
        '',
        f'* **Machine**: {m["cpu"]}, {m["cores"]} cores, {m["memory_gib"]} GiB memory '
        f'({m["arch"]}, Linux {m["kernel"]}), CPython {m["python"]}.',
        f'* **Date**: {results["date"]} (UTC); code at commit {results["commit"]}.',
        '* **Method**: each benchmark run once, one after the other, with the commands '
        'below (short runs: few reports, 10 s per load rate); the machine is shared with '
        'other work, so the load average was '
        f'{results["load_average_before"]} before and {results["load_average_after"]} '
        'after (1, 5, 15 minutes), and wall-clock figures can vary by a tenth or more '
        'from run to run. Each figure is one measurement of this session; times are '
        'milliseconds (`_ms`) or seconds (`_s`), memory MiB unless the column says '
        'otherwise.',
        '',
        'Reproduce: `scripts/setup_venv.sh`, then `.venv/bin/python scripts/perf_report.py '
        'REFERENCE_GRAPHS_DIR` (the reference graphs of the original implementation; the '
        '`kitchen` and `reference-*` rows need them). `benchmarks/run_all.sh` runs the same '
        'benchmarks with longer defaults and prints text instead.',
    ]
    for key, title, _args, method in BENCHMARKS:
        bench = results['benchmarks'].get(key)
        if bench is None:
            continue
        lines += ['', f'## {title}', '', method, '', f'`{bench["command"]}` '
                  f'(exit code {bench["exit_code"]}, {bench["seconds"]} s):', '']
        lines += tables(bench['records'])
        for note in bench['notes']:
            lines += ['', f'Printed besides: `{note}`']
        for line in bench['stderr_tail']:
            lines += ['', f'Error output: `{line}`']
    return '\n'.join(lines) + '\n'


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('reference', nargs='?', help='folder of the reference graphs')
    parser.add_argument('--render-only', action='store_true',
                        help='write docs/performance.md from benchmarks/results.json')
    args = parser.parse_args(argv)
    if args.render_only:
        with open(RESULTS, encoding='utf-8') as stream:
            results = json.load(stream)
    else:
        if not args.reference or not os.path.isdir(args.reference):
            parser.error('give the folder of the reference graphs '
                         '(e.g. /work/shared/reference-graphs)')
        results = run(os.path.abspath(args.reference))
        with open(RESULTS, 'w', encoding='utf-8') as stream:
            json.dump(results, stream, indent=1)
            stream.write('\n')
    with open(REPORT, 'w', encoding='utf-8') as stream:
        stream.write(render(results))
    print(f'wrote {os.path.relpath(REPORT, ROOT)}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

#!/usr/bin/env python3
"""Benchmark of the planning core: load time, first feasible set, time per report, memory.

Usage:
    python benchmarks/bench_core.py [REFERENCE_GRAPHS_DIR] [--json] [--repeats R]
                                    [--only NAME[,NAME...]] [--quick] [--baseline DIR]

Each case runs in a fresh child process (so peak RSS is the case's own): load and first
feasible set, then a full cheapest-policy run (the SPEC 8 client: least cost, nodes before
arcs on ties, then file order), where one report = the report plus the feasible set with
costs that the policy reads, and the policy's choice of the next item. With ``--repeats``
the cases run round-robin (case 1, case 2, ..., case 1, case 2, ...) and every figure is
the median over the repeats: on a shared machine the noise then hits all cases alike.

With ``--baseline DIR`` (a checkout of another commit) every case also runs with DIR's
planning core, interleaved with this one's, and is reported as ``<graph>@baseline``: before
and after figures from one session on one machine.

The human-readable table is the default. With ``--json`` one JSON object per line and
graph, with the keys ``graph`` (``flat-100`` ... ``hierarchical-10000``, ``kitchen`` when
the reference folder is given), ``steps``, ``load_ms``, ``per_report_ms``,
``peak_rss_mib`` and the split of a report: ``report_ms`` (``Planner.report``),
``feasible_ms`` (``Planner.feasible``) and ``choose_ms`` (the client's scan of it).
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Optional

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

#: (graph key, kind, legs or reference file, lower_leaves); the keys of --json.
TABLES = [('flat-100', 'flat', 100, 'auto'),
          ('flat-1000', 'flat', 1000, 'auto'),
          ('flat-10000', 'flat', 10000, 'auto'),
          ('hierarchical-100', 'hierarchical', 100, 'auto'),
          ('hierarchical-1000', 'hierarchical', 1000, 'auto'),
          ('hierarchical-10000', 'hierarchical', 10000, 'auto'),
          ('hierarchical-1000-report', 'hierarchical', 1000, 'report')]
#: Small cases, in the table only (not part of --quick).
SMALL = [('flat-5', 'flat', 5, 'auto'), ('flat-20', 'flat', 20, 'auto'),
         ('hierarchical-10', 'hierarchical', 10, 'auto')]
REFERENCE = [('kitchen', 'TRO-IKEAKitchenAssembly/KitchenAssembly.txt', 'report'),
             ('kitchen-auto', 'TRO-IKEAKitchenAssembly/KitchenAssembly.txt', 'auto'),
             ('reference-flat-10', 'TRO-TableAssembly/10Leg/TableAssembly.txt', 'auto'),
             ('reference-pl-5', 'TRO-PL_FOL-TableAssembly/5Leg/TableAssemblyPL.txt',
              'auto')]
#: Runs of one case inside its child, median taken there too: a run of a small graph
#: lasts a few milliseconds, which one scheduler hiccup would swamp.
INNER_RUNS_BELOW = 5000   # items; graphs smaller than this run five times per child


def measure(path: str, lower_leaves: str) -> dict:
    """Run in a child: load, first feasible set, full cheapest run."""
    import andor_planner
    from andor_planner.core.graph import load_graph
    from andor_planner.core.planner import Planner
    from andor_planner.core.policy import cheapest

    clock = time.perf_counter
    t0 = clock()
    graph = load_graph(path)
    planner = Planner(graph, lower_leaves=lower_leaves)
    first = planner.feasible()
    t_load = clock() - t0
    size = len(graph.nodes) + len(graph.arcs)
    repeats = 5 if size < INNER_RUNS_BELOW else 1
    runs, splits = [], []
    worst = 0.0
    reports = 0
    for _ in range(repeats):
        if runs:
            planner = Planner(graph, lower_leaves=lower_leaves)
            first = planner.feasible()
        reports = 0
        feasible = first
        t_report = t_feasible = 0.0
        t1 = clock()
        while not planner.solved and not planner.dead_end:
            item, _ = cheapest(feasible)
            s = clock()
            outcome = planner.report(item.kind, item.name, item.scope)
            m = clock()
            feasible = planner.feasible()
            e = clock()
            assert outcome.accepted, outcome
            t_report += m - s
            t_feasible += e - m
            worst = max(worst, e - s)
            reports += 1
        runs.append(clock() - t1)
        splits.append((t_report, t_feasible))
    t_run = statistics.median(runs)
    t_report, t_feasible = splits[runs.index(t_run)]     # an odd count: a real run
    per = 1e3 / max(reports, 1)
    return {'file': path, 'lower_leaves': lower_leaves, 'instances': len(graph.instances),
            'nodes': len(graph.nodes), 'arcs': len(graph.arcs), 'steps': reports,
            'load_ms': t_load * 1e3, 'run_ms': t_run * 1e3, 'per_report_ms': t_run * per,
            'report_ms': t_report * per, 'feasible_ms': t_feasible * per,
            'choose_ms': (t_run - t_report - t_feasible) * per,
            'worst_report_ms': worst * 1e3, 'solved': planner.solved,
            'gc_collections': [s['collections'] for s in gc.get_stats()],
            'core': os.path.dirname(andor_planner.__file__),
            'peak_rss_mib': peak_rss_mib()}


def peak_rss_mib() -> float:
    """The process's peak resident memory. VmHWM belongs to the address space, which exec
    renews; ru_maxrss would also count the parent's peak at fork time."""
    try:
        with open('/proc/self/status', encoding='ascii') as status:
            for line in status:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_child(path: str, lower_leaves: str, root: str = ROOT) -> dict:
    out = subprocess.run([sys.executable, __file__, '--child', path, lower_leaves, root],
                         capture_output=True, text=True)
    if out.returncode:
        last = out.stderr.strip().splitlines()[-1:]
        return {'error': last[0] if last else f'exit {out.returncode}'}
    return json.loads(out.stdout)


#: Figures taken as the median over repeats; the rest come from the first run.
MEDIAN_KEYS = ('load_ms', 'run_ms', 'per_report_ms', 'report_ms', 'feasible_ms',
               'choose_ms', 'worst_report_ms', 'peak_rss_mib')


def combine(results: list[dict]) -> dict:
    good = [r for r in results if 'error' not in r]
    if not good:
        return results[0]
    out = dict(good[0])
    for key in MEDIAN_KEYS:
        out[key] = statistics.median(r[key] for r in good)
    out['repeats'] = len(good)
    return out


def row(key: str, r: dict) -> str:
    if 'error' in r:
        return f'{key:<26} FAILED: {r["error"]}'
    return (f'{key:<26} {r["instances"]:>5} {r["nodes"]:>6} {r["arcs"]:>6} '
            f'{r["load_ms"]:>9.2f} {r["steps"]:>6} {r["per_report_ms"]:>8.4f} '
            f'{r["report_ms"]:>8.4f} {r["feasible_ms"]:>8.4f} {r["choose_ms"]:>8.4f} '
            f'{r["worst_report_ms"]:>8.3f} {r["run_ms"]:>9.1f} {r["peak_rss_mib"]:>7.1f}')


HEADER = (f'{"graph":<26} {"inst":>5} {"nodes":>6} {"arcs":>6} {"load ms":>9} '
          f'{"steps":>6} {"ms/rep":>8} {"report":>8} {"feasib.":>8} {"choose":>8} '
          f'{"worst":>8} {"run ms":>9} {"RSS MiB":>7}')


def main(argv: Optional[list[str]] = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '--child':
        sys.path.insert(0, argv[3])         # the planning core to measure
        print(json.dumps(measure(argv[1], argv[2])))
        return
    sys.path.insert(0, ROOT)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('reference', nargs='?', help='folder of the reference graphs')
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    parser.add_argument('--repeats', type=int, default=1,
                        help='interleaved runs per case (figures are medians)')
    parser.add_argument('--only', default='', help='comma-separated graph keys')
    parser.add_argument('--quick', action='store_true',
                        help='only the large tables and the Kitchen')
    parser.add_argument('--baseline', metavar='DIR',
                        help='also run every case with the core of this checkout')
    args = parser.parse_args(argv)
    from andor_planner.core.generate import write_table

    only = {k for k in args.only.split(',') if k}
    with tempfile.TemporaryDirectory() as tmp:
        cases: list[tuple[str, str, str]] = []
        for key, kind, legs, mode in ([] if args.quick else SMALL) + TABLES:
            if only and key not in only:
                continue
            cases.append((key, write_table(os.path.join(tmp, f'{kind}{legs}'), legs,
                                           hierarchical=kind == 'hierarchical'), mode))
        if args.reference:
            for key, rel, mode in REFERENCE:
                if (only and key not in only) or (args.quick and key != 'kitchen'):
                    continue
                cases.append((key, os.path.join(args.reference, rel), mode))
        roots = [('', ROOT)]
        if args.baseline:
            roots.append(('@baseline', os.path.abspath(args.baseline)))
        results: dict[str, list[dict]] = {key + suffix: [] for key, _, _ in cases
                                          for suffix, _ in roots}
        for _ in range(max(1, args.repeats)):
            for key, path, mode in cases:
                for suffix, root in roots:
                    results[key + suffix].append(run_child(path, mode, root))
        if not args.json:
            print(f'python {sys.version.split()[0]}, {os.cpu_count()} cpus, '
                  f'{os.uname().machine}, {max(1, args.repeats)} interleaved repeat(s), '
                  'medians')
            print(HEADER)
        for key in results:
            r = combine(results[key])
            if args.json:
                print(json.dumps({'graph': key, **r}), flush=True)
            else:
                print(row(key, r), flush=True)


if __name__ == '__main__':
    main()

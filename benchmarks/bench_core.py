#!/usr/bin/env python3
"""Benchmark of the planning core: load time, first feasible set, time per report, memory.

Usage:
    python benchmarks/bench_core.py                       # generated tables
    python benchmarks/bench_core.py REFERENCE_GRAPHS_DIR  # also the reference's own files

Each case is loaded in a fresh child process (so peak memory is the case's own): load and
first feasible set, then a full cheapest-policy run (the SPEC 8 client: least cost, nodes
before arcs on ties, then file order), where one report = the report plus the feasible set
with costs the policy reads to choose the next one.
"""
from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

FLAT = (5, 9, 20, 100, 1000)
HIERARCHICAL = (10, 1000)


def measure(path: str, lower_leaves: str) -> dict:
    """Run in a child: load, first feasible set, full cheapest run."""
    import tracemalloc
    from andor_planner.core.graph import load_graph
    from andor_planner.core.planner import Planner
    from andor_planner.core.policy import cheapest

    # Peak memory of loading, traced in a first pass (tracing slows allocation down).
    tracemalloc.start()
    Planner(load_graph(path), lower_leaves=lower_leaves).feasible()
    _, peak_load = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    t0 = time.perf_counter()
    graph = load_graph(path)
    planner = Planner(graph, lower_leaves=lower_leaves)
    first = planner.feasible()
    t_load = time.perf_counter() - t0
    # Small graphs run several times (median): one run is a few milliseconds, which the
    # noise of a shared machine would swamp.
    repeats = 5 if len(graph.nodes) + len(graph.arcs) < 5000 else 1
    runs = []
    worst = 0.0
    for _ in range(repeats):
        if runs:
            planner = Planner(graph, lower_leaves=lower_leaves)
            first = planner.feasible()
        reports = 0
        feasible = first
        t1 = time.perf_counter()
        while not planner.solved and not planner.dead_end:
            item, _ = cheapest(feasible)
            s = time.perf_counter()
            outcome = planner.report(item.kind, item.name, item.scope)
            assert outcome.accepted, outcome
            feasible = planner.feasible()
            worst = max(worst, time.perf_counter() - s)
            reports += 1
        runs.append(time.perf_counter() - t1)
    t_run = statistics.median(runs)
    return {'file': path, 'instances': len(graph.instances), 'nodes': len(graph.nodes),
            'arcs': len(graph.arcs), 'load_ms': t_load * 1e3, 'reports': reports,
            'run_ms': t_run * 1e3, 'per_report_ms': t_run * 1e3 / max(reports, 1),
            'worst_report_ms': worst * 1e3, 'solved': planner.solved,
            'peak_load_mib': peak_load / 2**20,
            'max_rss_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run_case(label: str, path: str, lower_leaves: str = 'auto') -> None:
    out = subprocess.run([sys.executable, __file__, '--child', path, lower_leaves],
                         capture_output=True, text=True)
    if out.returncode:
        print(f'{label:<34} FAILED: {out.stderr.strip().splitlines()[-1:]}')
        return
    r = json.loads(out.stdout)
    print(f'{label:<34} {r["instances"]:>5} {r["nodes"]:>6} {r["arcs"]:>6} '
          f'{r["load_ms"]:>9.2f} {r["reports"]:>6} {r["per_report_ms"]:>9.4f} '
          f'{r["worst_report_ms"]:>8.3f} {r["run_ms"]:>9.1f} {r["peak_load_mib"]:>8.2f} '
          f'{r["max_rss_mib"]:>7.1f}', flush=True)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == '--child':
        print(json.dumps(measure(sys.argv[2], sys.argv[3])))
        return
    from andor_planner.core.generate import write_table
    print(f'python {sys.version.split()[0]}, {os.cpu_count()} cpus, {os.uname().machine}')
    print(f'{"case":<34} {"inst":>5} {"nodes":>6} {"arcs":>6} {"load+1st":>9} '
          f'{"steps":>6} {"ms/rep":>9} {"worst":>8} {"run ms":>9} {"load MiB":>8} '
          f'{"RSS MiB":>7}')
    with tempfile.TemporaryDirectory() as tmp:
        for legs in FLAT:
            run_case(f'flat table, {legs} legs', write_table(
                os.path.join(tmp, f'flat{legs}'), legs))
        for legs in HIERARCHICAL:
            top = write_table(os.path.join(tmp, f'hier{legs}'), legs, hierarchical=True)
            run_case(f'hierarchical table, {legs} legs', top)
            run_case('  same, lower_leaves=report', top, 'report')
    if len(sys.argv) > 1:
        ref = sys.argv[1]
        cases = [
            ('reference flat 9 legs', 'TRO-TableAssembly/9Leg/TableAssembly.txt', 'auto'),
            ('reference flat 10 legs', 'TRO-TableAssembly/10Leg/TableAssembly.txt', 'auto'),
            ('reference PL 5 legs', 'TRO-PL_FOL-TableAssembly/5Leg/TableAssemblyPL.txt',
             'auto'),
            ('reference Kitchen, report', 'TRO-IKEAKitchenAssembly/KitchenAssembly.txt',
             'report'),
            ('reference Kitchen, auto', 'TRO-IKEAKitchenAssembly/KitchenAssembly.txt',
             'auto'),
        ]
        for label, rel, mode in cases:
            run_case(label, os.path.join(ref, rel), mode)


if __name__ == '__main__':
    main()

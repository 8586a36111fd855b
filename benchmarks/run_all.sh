#!/usr/bin/env bash
# Every benchmark of the project in one command, each printing its figures:
#   the core (bench_core.py: load, time per report, memory),
#   the node as a client sees it (bench_node.py: closed loop at 5 reports/s against the
#   transport floor, start-up and memory; then where start-up goes at 10 000 legs),
#   the node under load (bench_load.py: 1000 reports/s three times, and the capacity).
# Usage: benchmarks/run_all.sh [REFERENCE_GRAPHS_DIR]   (QUICK=1: short runs, to try it out)
# It installs this checkout into the venv first (scripts/setup_venv.sh), so the node measured
# is the code here. Takes about 10 minutes; run it on a quiet machine and more than once.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$("$here/../scripts/setup_venv.sh")"
python="$venv/bin/python"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
reports=50 duration=30 runs=3
if [ -n "${QUICK:-}" ]; then reports=10 duration=5 runs=1; fi

echo "== core: bench_core.py"
"$python" "$here/bench_core.py" "$@"
echo
echo "== node: bench_node.py (closed loop, 5 reports/s, no journal; $reports reports per graph)"
"$python" "$here/bench_node.py" --reports "$reports"
echo
echo "== node start-up at 10 000 legs, piece by piece: bench_node.py --phases flat-10000"
"$python" "$here/bench_node.py" --phases flat-10000
echo
echo "== load: bench_load.py (journal on, $runs run(s) of ${duration} s per rate)"
"$python" "$here/bench_load.py" --rates 1000,5000 --duration "$duration" --runs "$runs"

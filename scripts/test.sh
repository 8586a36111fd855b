#!/usr/bin/env bash
# The test command: sets everything up from nothing, then runs the whole suite.
# Extra arguments go to pytest (e.g. scripts/test.sh -k golden, scripts/test.sh -m ros).
# --fast: the tier that starts no ROS and no browser and leaves out the slow tests,
# -m "not ros and not browser and not slow" (docs/testing.md names the tiers).
set -euo pipefail
FAST_TIER='not ros and not browser and not slow'
args=()
for arg in "$@"; do
    if [ "$arg" = --fast ]; then
        args+=(-m "$FAST_TIER")
    else
        args+=("$arg")
    fi
done
here="$(cd "$(dirname "$0")/.." && pwd)"
venv="$("$here/scripts/setup_venv.sh")"
# Nothing leaves this machine; each test process also takes its own ROS_DOMAIN_ID.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
log_dir="$(mktemp -d)"
export ROS_LOG_DIR="$log_dir/ros"
report="$log_dir/junit.xml"
cd "$here"
status=0
"$venv/bin/python" -m pytest -p no:cacheprovider --junitxml="$report" ${args[@]+"${args[@]}"} || status=$?
# A run that executes no test is a failure, whatever pytest says.
ran="$("$venv/bin/python" - "$report" <<'PY'
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
suites = [root] if root.tag == 'testsuite' else list(root)
print(sum(int(s.get('tests', 0)) - int(s.get('skipped', 0)) for s in suites))
PY
)" || ran=0
echo "tests executed: $ran" >&2
if [ "$ran" -eq 0 ]; then
    echo "no test was executed: failing" >&2
    exit 1
fi
exit "$status"

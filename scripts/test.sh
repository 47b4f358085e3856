#!/usr/bin/env bash
# The one test command: set up .venv (quick when nothing changed), then run the suite.
#
# Usage: scripts/test.sh [pytest args...]
#   scripts/test.sh                       the whole suite (python -m pytest test)
#   scripts/test.sh -k decompose -x       the whole suite, filtered
#   scripts/test.sh test/test_flake8.py   only the given file(s) or node id(s)
# Exits non-zero if a test fails and also if no test ran (pytest's exit code 5).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup_venv.sh

# Keep ROS traffic on this host, in a domain of this run's own unless one is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}"

# Run `test` unless the arguments already name a path to test.
targets=(test)
for arg in "$@"; do
    if [[ "$arg" != -* && -e "${arg%%::*}" ]]; then
        targets=()
        break
    fi
done

echo "test.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
rc=0
.venv/bin/python -m pytest "${targets[@]}" "$@" || rc=$?
if [[ $rc -eq 5 ]]; then
    echo "test.sh: no test ran; that counts as a failure" >&2
    exit 1
fi
exit "$rc"

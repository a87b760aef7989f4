#!/usr/bin/env bash
# The project's test command (CI runs exactly this):  bash scripts/test.sh [pytest args]
# Brings the setup up to date, sources the environment, runs the static checks (scripts/lint.sh:
# ruff and mypy) and then pytest over tests/ and ws/src/*/test/. With path arguments, runs only
# pytest on those (no static checks), for a quick single test. Fails when no test is collected.
set -uo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT" || exit 1
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" || { echo "test.sh: environment setup failed" >&2; exit 1; }

have_path_arg=0
for arg in "$@"; do
    case "$arg" in -*) ;; *) [ -e "${arg%%::*}" ] && have_path_arg=1 ;; esac
done
paths=()
if [ "$have_path_arg" = 0 ]; then
    bash "$ROOT/scripts/lint.sh" || {
        echo "test.sh: FAILED: static checks (scripts/lint.sh) found problems; tests not run" >&2
        exit 1
    }
    bash "$ROOT/docker/ci.sh"  # Docker and the swarm's image for tests/test_containers.py (never fails the run)
    [ -d tests ] && paths+=(tests)
    for d in ws/src/*/test; do [ -d "$d" ] && paths+=("$d"); done
fi

# importlib import mode: test files of different packages may share a basename.
python -m pytest -p no:cacheprovider --import-mode=importlib -ra --color=no \
    --timeout="${PYTEST_TIMEOUT:-900}" "${paths[@]}" "$@"
rc=$?
if [ "$rc" = 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests" >&2
    exit 1
fi
exit "$rc"

#!/usr/bin/env bash
# The project's test command (CI runs exactly this):  bash scripts/test.sh [--quick] [pytest args]
# Brings the setup up to date, sources the environment, runs the static checks (scripts/lint.sh:
# ruff and mypy) and then pytest over tests/ and ws/src/*/test/. With path arguments, runs only
# pytest on those (no static checks), for a quick single test. --quick: only the ROS-free tests
# (the test classes: markers in pyproject.toml, given in conftest.py), no static checks.
# Fails when no test is collected.
set -uo pipefail

QUICK_MARKERS="not ros and not docker and not root and not slow"
PARALLEL_MARKERS="not ros and not docker and not root"  # the full suite runs these on one worker per core

usage() {
    cat <<USAGE
usage: bash scripts/test.sh [--quick] [PATH ...] [pytest options]

  (no arguments)  the full suite, as CI runs it: static checks (scripts/lint.sh: ruff, mypy), Docker and the
                  swarm's image for the container test (docker/ci.sh), then pytest over tests/ and
                  ws/src/*/test/ in two parts: -m "$PARALLEL_MARKERS" on one worker per
                  core, then the rest (ROS graphs, containers, namespaces) one test at a time
  --quick         only the ROS-free tests, -m "$QUICK_MARKERS",
                  one pytest worker per core (TEST_WORKERS=N to choose), no static checks
                  (about 165 s of CPU with a warm numba cache: about 1.5 minutes on a quiet
                  2-core machine, 3 to 4.5 minutes on one shared at load 6-7)
  PATH ...        only pytest on those files or folders (FILE::TEST too), no static checks
  other options   passed to pytest (-m EXPR, -k EXPR, -x, -q ...)

Test classes (pytest markers, registered in pyproject.toml, given to every test by conftest.py):
  ros     starts rclpy nodes or ROS processes (a test-unique ROS_DOMAIN_ID, LOCALHOST discovery)
  docker  needs Docker and the swarm's image (skipped without them)
  root    network namespaces, iptables, ROS 1 in a namespace (skipped without root)
  slow    more than about 20 s on 2 cores
e.g.  bash scripts/test.sh --quick -x
      bash scripts/test.sh ws/src/trial_manager/test -m "not slow" -q
USAGE
}

quick=0
args=()
for arg in "$@"; do
    case "$arg" in
        -h | --help) usage; exit 0 ;;
        --quick) quick=1 ;;
        *) args+=("$arg") ;;
    esac
done
set -- "${args[@]+"${args[@]}"}"

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT" || exit 1
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh" || { echo "test.sh: environment setup failed" >&2; exit 1; }

have_path_arg=0
for arg in "$@"; do
    case "$arg" in -*) ;; *) [ -e "${arg%%::*}" ] && have_path_arg=1 ;; esac
done
paths=()
marks=()
if [ "$quick" = 1 ]; then
    marks=(-m "$QUICK_MARKERS")
    if python -c "import xdist" 2>/dev/null; then  # one worker per core, a test file's tests on one worker
        marks+=(-n "${TEST_WORKERS:-auto}" --dist loadfile)
    else
        echo "test.sh: pytest-xdist is not installed: the quick tests run in one process" >&2
    fi
fi
if [ "$have_path_arg" = 0 ]; then
    if [ "$quick" = 0 ]; then
        bash "$ROOT/scripts/lint.sh" || {
            echo "test.sh: FAILED: static checks (scripts/lint.sh) found problems; tests not run" >&2
            exit 1
        }
        bash "$ROOT/docker/ci.sh"  # Docker and the swarm's image for tests/test_containers.py (never fails the run)
    fi
    [ -d tests ] && paths+=(tests)
    for d in ws/src/*/test; do [ -d "$d" ] && paths+=("$d"); done
fi

# Test paths, markers (--strict-markers) and the importlib import mode (test files of different
# packages may share a basename) are also in pyproject.toml, for a plain `python -m pytest`.
run_pytest() {
    python -m pytest -p no:cacheprovider --import-mode=importlib -ra --color=no \
        --timeout="${PYTEST_TIMEOUT:-900}" "$@"
}
if [ "$quick" = 0 ] && [ "$have_path_arg" = 0 ] && [ "$#" = 0 ] && python -c "import xdist" 2>/dev/null; then
    # The full suite in two parts: the tests that start no ROS process, no container and no namespace on one
    # worker per core (they only compute), then the others one at a time (real-time graphs must not share
    # the cores with another test).
    echo "test.sh: part 1 of 2: $PARALLEL_MARKERS, one worker per core" >&2
    run_pytest -m "$PARALLEL_MARKERS" -n "${TEST_WORKERS:-auto}" --dist loadfile --durations=10 "${paths[@]}"
    rc1=$?
    echo "test.sh: part 2 of 2: not ($PARALLEL_MARKERS), one test at a time" >&2
    run_pytest -m "not ($PARALLEL_MARKERS)" --durations=25 "${paths[@]}"
    rc2=$?
    if [ "$rc1" = 5 ] && [ "$rc2" = 5 ]; then
        echo "test.sh: FAILED: pytest collected no tests" >&2
        exit 1
    fi
    for rc in "$rc1" "$rc2"; do
        case "$rc" in 0 | 5) ;; *) echo "test.sh: FAILED (part 1: status $rc1, part 2: status $rc2)" >&2; exit "$rc" ;; esac
    done
    exit 0
fi
run_pytest "${marks[@]+"${marks[@]}"}" "${paths[@]}" "$@"
rc=$?
if [ "$rc" = 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests" >&2
    exit 1
fi
exit "$rc"

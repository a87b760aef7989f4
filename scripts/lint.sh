#!/usr/bin/env bash
# Static checks (scripts/test.sh runs them before the tests):  bash scripts/lint.sh
# ruff (pyflakes, pycodestyle, import order, docstrings) and mypy over ws/src, tests/ and the root
# conftest.py, both configured in pyproject.toml. Uses the tools in .venv/ (pinned in
# requirements.txt) when present. Exits non-zero when either finds anything.
set -uo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT" || exit 1

tool() {
    if [ -x "$ROOT/.venv/bin/$1" ]; then echo "$ROOT/.venv/bin/$1"; else command -v "$1"; fi
}
RUFF="$(tool ruff)" || { echo "lint.sh: ruff not found (bash scripts/setup.sh installs it)" >&2; exit 1; }
MYPY="$(tool mypy)" || { echo "lint.sh: mypy not found (bash scripts/setup.sh installs it)" >&2; exit 1; }
TARGETS=(ws/src tests conftest.py docker)

status=0
echo "lint.sh: ruff check ${TARGETS[*]}"
"$RUFF" check --no-cache --output-format concise "${TARGETS[@]}" || status=1
echo "lint.sh: mypy ${TARGETS[*]}"
"$MYPY" "${TARGETS[@]}" || status=1
if [ "$status" != 0 ]; then
    echo "lint.sh: FAILED: fix the findings above (configuration: pyproject.toml)" >&2
fi
exit "$status"

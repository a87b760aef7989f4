#!/usr/bin/env bash
# Compile the numba kernels into the cache that scripts/env.sh uses, once per kernel sources
# (scripts/setup.sh runs it last; about a minute the first time, a tenth of a second after that).
#   The cache folder is numba's own: ${NUMBA_CACHE_DIR:-<repo>/.cache/numba}/<hash>, the hash that
#   flocking_core.jit_cache computes over every kernel module (the same default as scripts/env.sh).
#   python -m flock_bringup.warm fills it; the stamp <folder>/.warmed records the kernel files' sizes and
#   times and the requirements' stamp, so it runs again when any of them changes (numba itself
#   recompiles a kernel whose file changed).
#   LD_FLOCKING_SKIP_WARM=1 skips it (the kernels are then compiled by whatever runs them first, each
#   node before it reports ready).
# Usage: bash scripts/warm.sh [--quiet] [--force]   (--quiet: nothing printed when up to date)
set -euo pipefail

QUIET=0
FORCE=0
for arg in "$@"; do
    case "$arg" in
        --quiet) QUIET=1 ;;
        --force) FORCE=1 ;;
        *) echo "warm.sh: unknown argument: $arg" >&2; exit 2 ;;
    esac
done
[ "${LD_FLOCKING_SKIP_WARM:-0}" = 1 ] && exit 0

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
WS="$ROOT/ws"
log() { echo "[setup] $*" >&2; }
[ -x "$VENV/bin/python" ] && [ -f "$WS/install/setup.bash" ] || exit 0  # nothing built yet: nothing to warm

export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$ROOT/.cache/numba}"  # as scripts/env.sh sets it
JIT_CACHE="$WS/src/flocking_core/flocking_core/jit_cache.py"
[ -f "$JIT_CACHE" ] || exit 0  # the core is not there yet (an image's early layer): nothing to warm
# jit_cache.py imports nothing of the project: load it alone (no numba import, a few tens of ms).
read_stamp() {
    "$VENV/bin/python" - "$JIT_CACHE" "$VENV/.stamp-requirements" <<'EOF'
import importlib.util, pathlib, sys
spec = importlib.util.spec_from_file_location("jit_cache_alone", sys.argv[1])
jit = importlib.util.module_from_spec(spec)
spec.loader.exec_module(jit)
requirements = pathlib.Path(sys.argv[2])
print(jit.cache_folder() / jit.WARM_STAMP)
print(jit.warm_key() + "requirements " + (requirements.read_text().strip() if requirements.exists() else ""))
EOF
}
info="$(read_stamp)"
stamp="$(head -n 1 <<<"$info")"
key="$(tail -n +2 <<<"$info")"
if [ "$FORCE" = 0 ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ]; then
    [ "$QUIET" = 1 ] || log "numba kernels up to date ($(dirname "$stamp"))"
    exit 0
fi

log "compiling the numba kernels into $(dirname "$stamp") (first time: about a minute; log: .cache/warm.log)"
mkdir -p "$ROOT/.cache"
(
    set +eu
    export LD_FLOCKING_SKIP_SETUP=1
    # shellcheck source=scripts/env.sh
    source "$ROOT/scripts/env.sh" >/dev/null
    python -m flock_bringup.warm
) >"$ROOT/.cache/warm.log" 2>&1 && rc=0 || rc=$?
[ "$rc" -lt 128 ] || exit "$rc"  # interrupted: no stamp, the next setup tries again
if [ "$rc" = 0 ]; then
    grep '^\[setup\]' "$ROOT/.cache/warm.log" >&2 || true
else  # the same sources would fail again: stamped all the same, compiled on first use instead
    tail -n 20 "$ROOT/.cache/warm.log" >&2
    log "warning: compiling the numba kernels failed (log: .cache/warm.log); they are compiled on first use"
fi
mkdir -p "$(dirname "$stamp")"
printf '%s\n' "$key" >"$stamp"

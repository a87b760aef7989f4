# Source this file (bash):  source scripts/env.sh
# Brings the setup up to date (scripts/setup.sh; about a second when nothing changed), activates
# .venv/, sources ws/install/setup.bash and exports the project's defaults:
#   ROS_AUTOMATIC_DISCOVERY_RANGE  LOCALHOST unless already set (DDS traffic stays on this host)
#   RMW_IMPLEMENTATION             rmw_fastrtps_cpp (the only middleware the wheels provide)
#   NUMBA_CACHE_DIR                <repo>/.cache/numba unless already set
#   MPLBACKEND                     Agg unless already set
# Set LD_FLOCKING_SKIP_SETUP=1 to skip the up-to-date check (e.g. in many parallel processes
# after one explicit `bash scripts/setup.sh`).
# It returns non-zero (and leaves the shell open) when setup fails.

if [ -z "${BASH_VERSION:-}" ]; then
    echo "scripts/env.sh: source it from bash (ws/install/setup.bash is bash-only)" >&2
    return 1 2>/dev/null || exit 1
fi

# _ldf_path_clean VAR [EXTRA]: append EXTRA (if given), drop empty and duplicate entries.
_ldf_path_clean() {
    local name="$1" part out=""
    local -a parts
    IFS=: read -r -a parts <<<"${!name-}${2:+:$2}"
    for part in "${parts[@]}"; do
        [ -n "$part" ] || continue
        case ":$out:" in *":$part:"*) continue ;; esac
        out="${out:+$out:}$part"
    done
    if [ -n "$out" ]; then export "$name=$out"; else unset "$name"; fi
}

_ldf_env_main() {
    local root
    root="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)" || return 1

    if [ "${LD_FLOCKING_SKIP_SETUP:-0}" != 1 ] || [ ! -f "$root/ws/install/setup.bash" ]; then
        bash "$root/scripts/setup.sh" --quiet || {
            echo "scripts/env.sh: setup failed" >&2
            return 1
        }
    fi

    # The venv's activate and colcon's setup.bash are not written for `set -u` / `set -e`:
    # relax the caller's options while sourcing them, then restore them.
    local saved_flags="$-"
    set +eu
    # shellcheck source=/dev/null
    source "$root/.venv/bin/activate"
    # shellcheck source=/dev/null
    source "$root/ws/install/setup.bash"
    case "$saved_flags" in *e*) set -e ;; esac
    case "$saved_flags" in *u*) set -u ;; esac

    # The venv is the underlay (the ROS wheels install there): keep it on the ament/CMake paths
    # after the workspace, and drop empty entries (colcon leaves a trailing ':' in
    # LD_LIBRARY_PATH when it was empty, which means "the current directory").
    _ldf_path_clean AMENT_PREFIX_PATH "$root/.venv"
    _ldf_path_clean CMAKE_PREFIX_PATH "$root/.venv"
    _ldf_path_clean LD_LIBRARY_PATH
    _ldf_path_clean PYTHONPATH

    export LD_FLOCKING_ROOT="$root"
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
    export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$root/.cache/numba}"
    export MPLBACKEND="${MPLBACKEND:-Agg}"
    mkdir -p "$NUMBA_CACHE_DIR"
}

_ldf_env_rc=0
_ldf_env_main || _ldf_env_rc=$?
unset -f _ldf_env_main _ldf_path_clean
if [ "$_ldf_env_rc" != 0 ]; then
    unset _ldf_env_rc
    return 1 2>/dev/null || exit 1
fi
unset _ldf_env_rc

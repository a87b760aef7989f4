#!/usr/bin/env bash
# Build the swarm's image (docker/Dockerfile) from the repository root:
#   1. a wheelhouse in docker/wheels/: `pip wheel` of the image's requirements (requirements.txt without
#      docker/image-exclude.txt), so the build needs no package index (skipped while the list is unchanged);
#   2. docker build with the base images given (default: python:3.11-slim-bookworm from your registry; on a
#      machine that reaches no registry run docker/base.sh first and pass --base/--build-base, or --local-base).
# Usage: bash docker/build.sh [--tag TAG] [--base IMAGE] [--build-base IMAGE] [--local-base] [--no-cache]
#                             [--label KEY=VALUE]
# Prints the image's size and the build's wall time last.
set -euo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TAG="flock-swarm:latest"
BASE="python:3.11-slim-bookworm"
BUILD_BASE=""
EXTRA=()
while [ $# -gt 0 ]; do
    case "$1" in
        --tag) TAG="$2"; shift ;;
        --base) BASE="$2"; shift ;;
        --build-base) BUILD_BASE="$2"; shift ;;
        --local-base) BASE="flock-base:bookworm"; BUILD_BASE="flock-build-base:bookworm" ;;
        --no-cache) EXTRA+=(--no-cache) ;;
        --label) EXTRA+=(--label "$2"); shift ;;
        -h|--help) sed -n '2,9p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "build.sh: unknown argument: $1" >&2; exit 2 ;;
    esac
    shift
done
log() { echo "[docker/build] $*" >&2; }
command -v docker >/dev/null || { log "ERROR: no docker command"; exit 1; }
docker info >/dev/null 2>&1 || { log "ERROR: the Docker daemon is not running (start dockerd)"; exit 1; }
BUILD_BASE="${BUILD_BASE:-$BASE}"

# 1. The wheelhouse, built with this machine's project environment (same Python minor version and platform as
#    the image: the ROS wheels are CPython 3.10-3.13, x86-64).
WHEELS="$ROOT/docker/wheels"
REQS="$(sh "$ROOT/docker/image-requirements.sh" "$ROOT/requirements.txt" "$ROOT/docker/image-exclude.txt")"
KEY="$(printf '%s' "$REQS" | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$WHEELS/.stamp" 2>/dev/null)" != "$KEY" ] || ! ls "$WHEELS"/*.whl >/dev/null 2>&1; then
    [ -x "$ROOT/.venv/bin/python" ] || bash "$ROOT/scripts/setup.sh" --quiet
    log "pip wheel of the image's requirements into docker/wheels/ (about half a minute)"
    rm -f "$WHEELS"/*.whl "$WHEELS/.stamp"
    printf '%s\n' "$REQS" >"$WHEELS/.requirements.txt"
    "$ROOT/.venv/bin/python" -m pip wheel -q --disable-pip-version-check -r "$WHEELS/.requirements.txt" \
        -w "$WHEELS" 2>&1 | grep -v "WARNING: Location" >&2 || true
    ls "$WHEELS"/*.whl >/dev/null 2>&1 || { log "ERROR: pip wheel produced no wheels"; exit 1; }
    echo "$KEY" >"$WHEELS/.stamp"
fi

# 2. The image.
if ! docker image inspect "$BASE" >/dev/null 2>&1 && [[ "$BASE" == flock-base:* ]]; then
    bash "$ROOT/docker/base.sh"
fi
log "docker build -t $TAG (base $BASE, build stage $BUILD_BASE)"
start=$(date +%s.%N)
DOCKER_BUILDKIT=0 docker build "${EXTRA[@]}" -f "$ROOT/docker/Dockerfile" -t "$TAG" \
    --build-arg "BASE_IMAGE=$BASE" --build-arg "BUILD_IMAGE=$BUILD_BASE" "$ROOT" >&2
end=$(date +%s.%N)
size="$(docker image inspect -f '{{.Size}}' "$TAG")"
awk -v tag="$TAG" -v size="$size" -v start="$start" -v end="$end" \
    'BEGIN { printf "{\"tag\": \"%s\", \"size_mb\": %.0f, \"build_s\": %.1f}\n", tag, size / 1e6, end - start }'

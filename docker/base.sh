#!/usr/bin/env bash
# Build the base images from Debian packages alone, for machines that reach no container registry:
#   flock-base:bookworm        Debian 12 minbase + python3 (3.11), venv, CA certificates (the runtime base)
#   flock-build-base:bookworm  the same + cmake, make, gcc/g++ and the Python headers (the build stage's base)
# Each is `debootstrap --variant=minbase bookworm` into a folder, then `docker import`. About a minute
# each the first time (the .debs are cached in .cache/debootstrap for the second); a tag that already
# exists is kept (--force rebuilds). Then build the image with them:
#   bash docker/build.sh --base flock-base:bookworm --build-base flock-build-base:bookworm
# Usage: bash docker/base.sh [--force] [--mirror URL]   (root; needs debootstrap: apt-get install debootstrap)
set -euo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MIRROR="http://deb.debian.org/debian"
FORCE=0
while [ $# -gt 0 ]; do
    case "$1" in
        --force) FORCE=1 ;;
        --mirror) MIRROR="$2"; shift ;;
        -h|--help) sed -n '2,10p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "base.sh: unknown argument: $1" >&2; exit 2 ;;
    esac
    shift
done
log() { echo "[docker/base] $*" >&2; }
[ "$(id -u)" = 0 ] || { log "ERROR: debootstrap needs root"; exit 1; }
command -v docker >/dev/null || { log "ERROR: no docker command (apt-get install docker.io)"; exit 1; }
if ! command -v debootstrap >/dev/null; then
    log "installing debootstrap"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap >&2
fi

RUNTIME_DEBS="python3,python3-venv,ca-certificates"
BUILD_DEBS="$RUNTIME_DEBS,python3-dev,cmake,make,gcc,g++"
CACHE="$ROOT/.cache/debootstrap"
mkdir -p "$CACHE"

make_base() {  # make_base TAG DEBS
    local tag="$1" debs="$2" dir
    if [ "$FORCE" = 0 ] && docker image inspect "$tag" >/dev/null 2>&1; then
        log "$tag exists (--force rebuilds it)"
        return
    fi
    dir="$(mktemp -d "${TMPDIR:-/tmp}/flock-rootfs.XXXXXX")"
    trap 'rm -rf "$dir"' RETURN
    log "debootstrap bookworm ($debs) -> $tag"
    debootstrap --variant=minbase --cache-dir="$CACHE" --include="$debs" bookworm "$dir" "$MIRROR" \
        >"$CACHE/debootstrap-${tag%%:*}.log" 2>&1 \
        || { tail -n 20 "$CACHE/debootstrap-${tag%%:*}.log" >&2; log "ERROR: debootstrap failed"; exit 1; }
    # Lean: no apt lists, docs or locales beyond C; the image's apt still works after `apt-get update`.
    rm -rf "$dir"/var/lib/apt/lists/* "$dir"/var/cache/apt/*.bin "$dir"/usr/share/doc/* "$dir"/usr/share/man/*
    find "$dir/usr/share/locale" -mindepth 1 -maxdepth 1 ! -name 'C*' -exec rm -rf {} + 2>/dev/null || true
    tar -C "$dir" -c . | docker import \
        --change 'ENV LANG=C.UTF-8 PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'CMD ["/bin/bash"]' - "$tag" >/dev/null
    log "$tag: $(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.0f MB", $1/1e6}')"
}

make_base flock-base:bookworm "$RUNTIME_DEBS"
make_base flock-build-base:bookworm "$BUILD_DEBS"

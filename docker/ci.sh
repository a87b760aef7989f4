#!/usr/bin/env bash
# Get Docker ready for the container test (tests/test_containers.py); scripts/test.sh runs it before the suite.
# As root on Debian/Ubuntu it installs docker.io, docker-compose and debootstrap when missing, starts dockerd when
# no daemon answers, and builds flock-swarm:latest (docker/base.sh + docker/build.sh, about 6 minutes from
# nothing) when the image is missing or older than the sources (a label holds their hash). It never fails the
# run: when a step cannot be done it says why and the container test skips with its reason.
# FLOCK_SKIP_DOCKER=1 skips it all.
set -uo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
log() { echo "[docker/ci] $*" >&2; }
[ "${FLOCK_SKIP_DOCKER:-0}" = 1 ] && { log "FLOCK_SKIP_DOCKER=1: skipped"; exit 0; }

if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    debs=()
    command -v dockerd >/dev/null 2>&1 || debs+=(docker.io)
    command -v docker-compose >/dev/null 2>&1 || docker compose version >/dev/null 2>&1 || debs+=(docker-compose)
    command -v debootstrap >/dev/null 2>&1 || debs+=(debootstrap)
    if [ "${#debs[@]}" -gt 0 ]; then
        log "installing ${debs[*]}"
        DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y -qq --no-install-recommends "${debs[@]}" \
            >/dev/null 2>&1 || log "apt-get install ${debs[*]} failed"
    fi
fi
if ! timeout 20 docker info >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v dockerd >/dev/null 2>&1; then
        log "starting dockerd (log: /var/log/flock-dockerd.log)"
        nohup dockerd >/var/log/flock-dockerd.log 2>&1 &
        for _ in $(seq 60); do timeout 5 docker info >/dev/null 2>&1 && break; sleep 1; done
    fi
fi
timeout 20 docker info >/dev/null 2>&1 || { log "no Docker daemon: the container test will skip"; exit 0; }

hash="$(cd "$ROOT" && git ls-files -z requirements.txt scripts docker ws/src 2>/dev/null | xargs -0 sha256sum \
        2>/dev/null | sha256sum | cut -c1-16)"
have="$(docker image inspect -f '{{index .Config.Labels "flock.source"}}' flock-swarm:latest 2>/dev/null || true)"
if [ "$have" = "$hash" ]; then
    log "flock-swarm:latest is up to date (sources $hash)"
    exit 0
fi
log "building flock-swarm:latest (sources $hash; log: .cache/docker-ci-build.log)"
mkdir -p "$ROOT/.cache"
if timeout 1500 bash "$ROOT/docker/build.sh" --local-base --label "flock.source=$hash" \
        >"$ROOT/.cache/docker-ci-build.log" 2>&1; then
    log "built: $(tail -n 1 "$ROOT/.cache/docker-ci-build.log")"
else
    tail -n 15 "$ROOT/.cache/docker-ci-build.log" >&2
    log "the image build failed: the container test will skip"
fi
exit 0

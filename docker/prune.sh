#!/bin/sh
# Make the build stage's venv lean before the runtime stage copies it (docker/Dockerfile): drop what no role
# needs at run time (pybullet's bundled models and examples, its EGL renderer, the packages' own test suites,
# C headers) and strip pybullet's debug symbols (134 MB -> 8 MB). docker/warm.py runs both physics backends
# afterwards, so a prune that broke something fails the build.
set -eu
venv="$1"
site="$(echo "$venv"/lib/python3.*/site-packages)"
rm -rf "$site"/pybullet_data "$site"/pybullet_envs "$site"/pybullet_robots \
       "$site"/eglRenderer*.so "$venv"/include
for pkg in numpy scipy pandas matplotlib numba llvmlite; do
    find "$site/$pkg" -type d -name tests -prune -exec rm -rf {} + 2>/dev/null || true
done
strip --strip-unneeded "$site"/pybullet*.so
find "$venv" -name '*.a' -delete

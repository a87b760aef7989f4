#!/usr/bin/env bash
# What a robot's computer runs once (idempotent: run it again after pulling):  bash scripts/robot_setup.sh
#
# - With a system ROS 2 Jazzy ($ROS_SETUP, default /opt/ros/jazzy/setup.bash; e.g. Ubuntu 24.04 arm64,
#   where the PyPI ROS wheels do not exist): sources it, makes .venv-robot/ with --system-site-packages
#   (the system's rclpy; numpy, numba and PyYAML from apt if installed, else pip, pinned as in
#   requirements.txt), and colcon builds only the robot's packages (flocking_interfaces, flocking_core,
#   flocking_ros, ld_flocking) into ws/install-robot/ (build files in ws/build-robot/).
# - Otherwise: bash scripts/setup.sh (the PyPI ROS 2 wheels, x86-64), which gives `flock robot`.
# It prints which one it used and how to start the robot's LD node.
set -euo pipefail

ROOT="$(cd -P "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROS_SETUP="${ROS_SETUP:-/opt/ros/jazzy/setup.bash}"
log() { echo "[robot_setup] $*" >&2; }
die() { echo "[robot_setup] ERROR: $*" >&2; exit 1; }

if [ ! -f "$ROS_SETUP" ]; then
    log "no system ROS 2 Jazzy ($ROS_SETUP not found): using the PyPI wheels (scripts/setup.sh)"
    bash "$ROOT/scripts/setup.sh"
    log "used: PyPI wheels. Start this robot with:"
    log "  source scripts/env.sh && flock robot --id K --config ws/src/ld_flocking/config/robot.yaml \\"
    log "      --discovery-server WORKSTATION_IP:11811"
    exit 0
fi

log "system ROS 2 found: $ROS_SETUP"
set +u  # ROS setup files are not written for `set -u`
# shellcheck source=/dev/null
source "$ROS_SETUP"
set -u
[ "${ROS_DISTRO:-}" = jazzy ] || log "warning: ROS_DISTRO is '${ROS_DISTRO:-unset}', this project targets jazzy"

VENV="$ROOT/.venv-robot"
if [ ! -x "$VENV/bin/python" ]; then
    log "creating $VENV (python3 -m venv --system-site-packages)"
    python3 -m venv --system-site-packages "$VENV" || die "python3 -m venv failed (apt-get install python3-venv)"
fi
if ! "$VENV/bin/python" -c 'import rclpy' 2>/dev/null; then
    die "rclpy is not importable from $VENV: is $ROS_SETUP a complete ROS 2 install (ros-jazzy-ros-base)?"
fi
if ! "$VENV/bin/python" -c 'import numpy, numba, yaml' 2>/dev/null; then
    pins=$(grep -E '^(numpy|numba|PyYAML)==' "$ROOT/requirements.txt" | tr '\n' ' ')
    log "pip install $pins(or apt-get install python3-numpy python3-numba python3-yaml)"
    # shellcheck disable=SC2086
    "$VENV/bin/python" -m pip install --no-input $pins || die "pip install $pins failed"
fi
COLCON="$(command -v colcon || true)"
if [ -z "$COLCON" ]; then
    log "colcon not found: pip install colcon-common-extensions into $VENV (or apt-get install python3-colcon-common-extensions)"
    "$VENV/bin/python" -m pip install --no-input colcon-common-extensions || die "pip install colcon failed"
    COLCON="$VENV/bin/colcon"
fi

log "colcon build --packages-up-to ld_flocking into ws/install-robot/"
(
    cd "$ROOT/ws"
    # shellcheck source=/dev/null
    source "$VENV/bin/activate"
    "$COLCON" build --base-paths src --packages-up-to ld_flocking \
        --build-base build-robot --install-base install-robot \
        --event-handlers desktop_notification- status- --cmake-args -DBUILD_TESTING=OFF
) || die "colcon build failed (see ws/log/latest_build/)"

cat >"$ROOT/ws/install-robot/robot_env.bash" <<EOF
# Source this (bash) on the robot: the system ROS 2, the robot's venv, the robot's packages.
source "$ROS_SETUP"
source "$VENV/bin/activate"
source "$ROOT/ws/install-robot/setup.bash"
EOF
log "used: system ROS 2 ($ROS_SETUP). Start this robot with:"
log "  source ws/install-robot/robot_env.bash && export ROS_DISCOVERY_SERVER=WORKSTATION_IP:11811"
log "  python -m ld_flocking.node --robot K --ros-args -p companion_wait:=0.05 -p max_sensing_age:=0.3"

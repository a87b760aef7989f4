#!/usr/bin/env bash
# The image's entry point: docker run IMAGE ROLE [OPTIONS], ROLE one of robot, sim, camera, tracker, manager,
# discovery, view (a node of the swarm, exec'd in place of this script so that it gets docker stop's SIGTERM)
# or trial / any flock command (flock run-trial ... against the graph). `--help` lists the roles.
set -eo pipefail
# shellcheck source=/dev/null
source /opt/flock/scripts/env.sh
exec python -m flock_testbeds.containers.role "$@"

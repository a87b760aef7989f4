#!/bin/sh
# Print requirements.txt (argument 1) without the packages named in docker/image-exclude.txt (argument 2):
# the image's requirements, with the very same pins. Used by docker/build.sh and docker/Dockerfile.
set -eu
names="$(grep -v -e '^#' -e '^[[:space:]]*$' "$2" | paste -sd'|' -)"
grep -v -i -E "^(${names})[[:space:]]*==" "$1"

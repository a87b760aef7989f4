# One image for every role of the simulated swarm: robot, sim, camera, tracker, manager, discovery, view, trial
# (docker/entrypoint.sh; docker/README.md). Build it with docker/build.sh, from the repository root:
#   bash docker/build.sh                                   # base python:3.11-slim-bookworm from your registry
#   bash docker/build.sh --base flock-base:bookworm --build-base flock-build-base:bookworm   # no registry
# BASE_IMAGE: the runtime base, a Debian 12 with python3 (3.10-3.13) and venv; BUILD_IMAGE: the build stage's
# base (default BASE_IMAGE; scripts/setup.sh installs cmake, make, gcc/g++ and the Python headers there with apt
# when they are missing). Both must have python3 at the same path: the build stage's venv is copied as it is.
ARG BASE_IMAGE=python:3.11-slim-bookworm
ARG BUILD_IMAGE=${BASE_IMAGE}

FROM ${BUILD_IMAGE} AS build
WORKDIR /opt/flock
# The wheelhouse docker/build.sh fills (pip wheel of the image's requirements): no index needed when it is there.
COPY docker/wheels/ /wheels/
COPY requirements.txt docker/image-exclude.txt docker/image-requirements.sh /tmp/req/
RUN sh /tmp/req/image-requirements.sh /tmp/req/requirements.txt /tmp/req/image-exclude.txt > requirements.txt
COPY scripts/ scripts/
ENV LD_FLOCKING_ROOT=/opt/flock NUMBA_CACHE_DIR=/opt/flock/.cache/numba MPLBACKEND=Agg LD_FLOCKING_SKIP_NET_TOOLS=1 \
    LD_FLOCKING_SKIP_WARM=1
# Layers from the least to the most often changed: the Python packages, the interface packages (C code), the rest.
RUN mkdir -p ws/src && if ls /wheels/*.whl >/dev/null 2>&1; then export PIP_NO_INDEX=1 PIP_FIND_LINKS=/wheels; fi \
    && bash scripts/setup.sh && rm -f .venv/pip-install.log
COPY ws/src/flocking_interfaces/ ws/src/flocking_interfaces/
COPY ws/src/tf2_msgs/ ws/src/tf2_msgs/
RUN bash scripts/setup.sh
COPY ws/src/ ws/src/
RUN bash scripts/setup.sh && rm -rf ws/log && .venv/bin/python -m compileall -q ws/src >/dev/null
COPY docker/entrypoint.sh docker/healthcheck.py docker/warm.py docker/prune.sh docker/
RUN sh docker/prune.sh /opt/flock/.venv
# Compile the numba kernels once, here, so that no container compiles them at start-up.
RUN bash -c 'LD_FLOCKING_SKIP_SETUP=1 source scripts/env.sh && python docker/warm.py'

FROM ${BASE_IMAGE}
RUN (getent group flock || groupadd --gid 1000 flock) >/dev/null \
    && useradd --uid 1000 --gid flock --create-home --shell /bin/bash flock \
    && mkdir -p /data && chown flock:flock /data
COPY --from=build /opt/flock /opt/flock
RUN chown -R flock:flock /opt/flock/.cache
ENV LD_FLOCKING_ROOT=/opt/flock LD_FLOCKING_SKIP_SETUP=1 NUMBA_CACHE_DIR=/opt/flock/.cache/numba MPLBACKEND=Agg \
    PATH=/opt/flock/.venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    ROS_LOG_DIR=/tmp/ros_log FLOCK_HEALTH_FILE=/tmp/flock_health.json PYTHONUNBUFFERED=1
USER flock
WORKDIR /home/flock
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=5s --timeout=3s --start-period=60s --retries=3 \
    CMD ["/opt/flock/.venv/bin/python", "-I", "/opt/flock/docker/healthcheck.py"]
ENTRYPOINT ["/opt/flock/docker/entrypoint.sh"]
CMD ["--help"]

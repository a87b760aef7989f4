"""Shared fixtures: a test-unique, host-local ROS 2 environment for tests that start real nodes.

A session fixture removes stale Fast DDS shared-memory files (``flocking_ros.shm``: those no living
process holds) before the first test and after the last, so killed test processes leave none behind.
"""
from __future__ import annotations

import contextlib
import os
from typing import Callable, ContextManager, Iterator

import pytest

_KEYS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY")


@contextlib.contextmanager
def isolated_ros_env(offset: int) -> Iterator[None]:
    """Set an isolated ROS environment for the duration; restore the previous values afterwards.

    ROS_DOMAIN_ID is derived from this process's id and ``offset`` (1..100); discovery is LOCALHOST.
    """
    saved = {k: os.environ.get(k) for k in _KEYS}
    os.environ["ROS_DOMAIN_ID"] = str(1 + (os.getpid() + offset) % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope="session")
def ros_env_factory() -> Callable[[int], ContextManager[None]]:
    """Give tests an isolated ROS environment, used as a context manager (see isolated_ros_env)."""
    return isolated_ros_env


@pytest.fixture(scope="session", autouse=True)
def _clean_fast_dds_shm() -> Iterator[None]:
    """Remove stale Fast DDS files from /dev/shm at the start and the end of the session (never a live one)."""
    try:
        from flocking_ros.shm import clean_stale_shm, clean_until_settled
    except ImportError:  # the workspace is not built: nothing here starts Fast DDS either
        yield
        return
    clean_stale_shm()
    yield
    clean_until_settled()  # waits out the files of processes killed in the last seconds

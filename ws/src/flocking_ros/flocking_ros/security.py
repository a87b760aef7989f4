"""Refuse to start when DDS Security is asked for: the PyPI Fast DDS cannot provide it.

The ``ros-jazzy-*`` wheels' Fast DDS is built without DDS Security (its ``fastrtps/config.h`` has
``HAVE_SECURITY 0`` and no security plugins ship), so ``ROS_SECURITY_ENABLE=true`` (SROS2) would fail
obscurely or, worse, run unprotected. Every ``flock`` command and every node main calls
``refuse_security`` (or ``security_refusal``) first and stops with one clear message and exit status 2,
unless the Fast DDS in use (its ``config.h``) says it has security (a security-enabled system install).
ROS-free: importing this module does not load rclpy.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Mapping

EXIT_STATUS = 2


def security_requested(env: Mapping[str, str] | None = None) -> bool:
    """Whether ``ROS_SECURITY_ENABLE`` is "true" (any case) in ``env`` (default: this process's)."""
    env = os.environ if env is None else env
    return env.get("ROS_SECURITY_ENABLE", "").strip().lower() == "true"


def fastdds_config_h(env: Mapping[str, str] | None = None) -> Path | None:
    """Find the ``fastrtps/config.h`` of the Fast DDS in use (None if there is none).

    This interpreter's prefix (the wheels) first, then the ``AMENT_PREFIX_PATH`` prefixes (a system install).
    """
    env = os.environ if env is None else env
    prefixes = [sys.prefix, *[p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]]
    for prefix in prefixes:
        path = Path(prefix) / "include" / "fastrtps" / "config.h"
        if path.is_file():
            return path
    return None


def fastdds_has_security(env: Mapping[str, str] | None = None) -> bool:
    """Whether the Fast DDS in use was built with DDS Security (``#define HAVE_SECURITY 1`` in its config.h)."""
    path = fastdds_config_h(env)
    if path is None:
        return False
    found = re.search(r"#define\s+HAVE_SECURITY\s+(\d+)", path.read_text(encoding="utf-8", errors="replace"))
    return bool(found and found.group(1) != "0")


def security_refusal(env: Mapping[str, str] | None = None) -> str | None:
    """Return the message that refuses DDS Security, or None when not requested or this Fast DDS has it."""
    if not security_requested(env) or fastdds_has_security(env):
        return None
    where = fastdds_config_h(env) or "no fastrtps/config.h found"
    return ("ROS_SECURITY_ENABLE=true, but this Fast DDS is built without DDS Security (HAVE_SECURITY 0 in "
            f"{where}; the PyPI ROS 2 wheels never have it), so SROS2 cannot work here; unset ROS_SECURITY_ENABLE, "
            "or run on a security-enabled ROS 2 install (apt or source build, see docs/DEPLOYMENT.md)")


def refuse_security(program: str) -> None:
    """Exit with status 2 and one line ``<program>: error: ...`` on stderr when DDS Security is requested."""
    message = security_refusal()
    if message is not None:
        print(f"{program}: error: {message}", file=sys.stderr, flush=True)
        raise SystemExit(EXIT_STATUS)

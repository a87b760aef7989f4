"""The discovery and transport environment of a ROS 2 process, set before ``rclpy.init`` reads it (ROS-free).

A participant finds the others through the standard environment variables: ``ROS_DISCOVERY_SERVER``
("HOST:PORT", a Fast DDS client of that server), ``ROS_SUPER_CLIENT`` (a client that learns the whole
graph: the workstation's tools and the trial manager), ``ROS_STATIC_PEERS`` ("HOST;HOST", unicast
discovery) and ``ROS_AUTOMATIC_DISCOVERY_RANGE``. On a lossy link the reliable writers also need a short
heartbeat (``lossy_link_env``). The robot side (``ld_flocking.robot_main``) and the workstation's
``flock_bringup.discovery`` (which adds the discovery server itself) both use this module.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

DEFAULT_PORT = 11811  # Fast DDS's default discovery server port (UDP)
# Reliable writers' heartbeat period on a lossy link. A reliable reader delivers in order, so one lost
# command holds the later ones back until the writer's next heartbeat brings the repair: Fast DDS's
# default period, 3 s, is long enough for a robot's watchdog to stop it (measured: docs/DEPLOYMENT.md).
WRITER_HEARTBEAT_S = 0.02


def parse_endpoint(text: str, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """Split "HOST[:PORT]" into (host, port); raises ValueError naming what is wrong."""
    host, sep, port_text = text.strip().rpartition(":")
    if not sep:
        host, port_text = text.strip(), str(default_port)
    if not host:
        raise ValueError(f"discovery server '{text}': expected HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"discovery server '{text}': port '{port_text}' is not a number") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"discovery server '{text}': port {port} is outside 1..65535")
    return host, port


def client_env(server: str = "", peers: Sequence[str] = (), super_client: bool = False) -> dict[str, str]:
    """Return the environment of a discovery-server client (``server`` "HOST:PORT") or static-peer participant.

    ``peers`` are hosts; empty when neither is given (multicast, as by default).
    """
    if server and peers:
        raise ValueError("give a discovery server or static peers, not both")
    env: dict[str, str] = {}
    if server:
        host, port = parse_endpoint(server)
        env["ROS_DISCOVERY_SERVER"] = f"{host}:{port}"
        if super_client:
            env["ROS_SUPER_CLIENT"] = "TRUE"
    elif peers:
        env["ROS_STATIC_PEERS"] = ";".join(p.strip() for p in peers if p.strip())
    return env


def check_discovery_range(env: Mapping[str, str]) -> None:
    """Refuse ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` with a server or static peers (ValueError).

    Found with Fast DDS 2.14 / rmw_fastrtps (Jazzy): OFF also silences the discovery server's clients and
    static peers, so nothing is ever matched. LOCALHOST (or unset) works with both.
    """
    uses = env.get("ROS_DISCOVERY_SERVER") or env.get("ROS_STATIC_PEERS")
    if uses and env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper() == "OFF":
        raise ValueError("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF turns off the discovery server and static peers too "
                         "(nothing would be matched): unset it or set LOCALHOST")


def profile_file(name: str, text: str) -> str:
    """Write a Fast DDS XML profile ``text`` as ``name`` in the temporary folder (unless it is there); its path."""
    path = Path(tempfile.gettempdir()) / name
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    return str(path)


def writer_profile(heartbeat: float) -> str:
    """Return a Fast DDS XML default profile giving reliable writers a ``heartbeat`` s heartbeat period."""
    nanos = int(round(heartbeat * 1e9))
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
  <data_writer profile_name="flock_lossy_link_writer" is_default_profile="true"><times>
    <heartbeatPeriod><sec>{nanos // 1_000_000_000}</sec><nanosec>{nanos % 1_000_000_000}</nanosec></heartbeatPeriod>
  </times></data_writer>
</profiles></dds>
"""


def lossy_link_env(heartbeat: float = WRITER_HEARTBEAT_S) -> dict[str, str]:
    """Return the environment that gives a process's reliable writers a ``heartbeat`` s heartbeat (0: Fast DDS's).

    The profile goes in ``FASTRTPS_DEFAULT_PROFILES_FILE``; a file the user set there already is kept (empty dict).
    """
    if heartbeat <= 0 or os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return {}
    if not 0.001 <= heartbeat <= 10.0:
        raise ValueError(f"writer heartbeat must be in [0.001, 10] s (or 0 for Fast DDS's default), got {heartbeat}")
    name = f"flock_writer_heartbeat_{int(round(heartbeat * 1e6))}us.xml"
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": profile_file(name, writer_profile(heartbeat))}

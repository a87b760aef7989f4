"""The compose file of a simulated swarm in containers: discovery server, simulator, trial manager, N robots.

``compose_spec`` returns it as a mapping (``write_compose`` as YAML): one service per role of the image
(``flock_testbeds.containers.role``), every container with a fixed address on one user-defined bridge network with an
explicit subnet (``internal``: no route out of the host; unicast discovery through the server, all DDS traffic UDP),
``init`` (a tiny init forwards ``docker stop``'s SIGTERM), a grace period, a restart policy and the image's
healthcheck. Nothing waits for another's health to start (a Fast DDS client keeps calling its server until it
answers, so all start at once); the robots depend on the simulator and the manager, so ``docker compose down``
stops every robot (each commands zero and exits) before the simulator. Trial results go to the named volume ``results``.

Several hosts: ``part`` ``workstation`` (discovery server, simulator, manager) on one machine and ``robots`` with
``robot_ids`` on the others, all with ``host_network`` (each container on its host's network) and ``server`` the
workstation's "IP:11811": the same services, pointed at one discovery server.
"""
from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flock_bringup.discovery import parse_endpoint
from flock_bringup.graph_config import GraphConfig
from flocking_ros.sensing_mode import Sensing

DEFAULT_SUBNET = "172.28.0.0/24"
DEFAULT_IMAGE = "flock-swarm:latest"
NETWORK = "flocknet"
# host offsets in the subnet: .1 is the bridge (the host), robot k is .(ROBOT_BASE + k)
ADDRESSES = {"discovery": 2, "sim": 3, "manager": 4, "camera": 5, "tracker": 6}
ROBOT_BASE = 10
MAX_ROBOTS = 200
PARTS = ("all", "workstation", "robots")


def swarm_graph(**fields: Any) -> GraphConfig:
    """Return a containerised swarm's graph: 10 robots in obs1 unless ``fields`` (``GraphConfig`` fields) say."""
    return GraphConfig(**dict({"robots": 10, "world": "obs1"}, **fields))


@dataclass
class SwarmSpec:
    """What the compose file runs: a graph (``GraphConfig``, as ``flock up``'s) plus the network and the image."""

    graph: GraphConfig = field(default_factory=swarm_graph)
    subnet: str = DEFAULT_SUBNET
    image: str = DEFAULT_IMAGE
    grace_s: int = 10  # docker stop: SIGTERM, then SIGKILL after this long
    part: str = "all"  # all, workstation (discovery, simulator, manager) or robots (robot_ids only)
    robot_ids: tuple[int, ...] = ()  # the robots of this file (default: all of them)
    host_network: bool = False  # each container on its host's network (several hosts) instead of the bridge
    server: str = ""  # the discovery server "IP:PORT" (default: the one on the bridge)

    def check(self) -> ipaddress.IPv4Network:
        """Return the subnet; ValueError naming what is wrong."""
        robots = self.graph.robots
        if not 1 <= robots <= MAX_ROBOTS:
            raise ValueError(f"robots must be in [1, {MAX_ROBOTS}] (one container each), got {robots}")
        try:
            net = ipaddress.IPv4Network(self.subnet)
        except ValueError as error:
            raise ValueError(f"subnet '{self.subnet}': {error}") from None
        if net.num_addresses < ROBOT_BASE + robots + 2:
            raise ValueError(f"subnet {net} has {net.num_addresses} addresses, too few for {robots} robots")
        if not net.is_private:
            raise ValueError(f"subnet {net} is not a private range: the swarm's network must not shadow real hosts")
        if not 1 <= self.grace_s <= 600:
            raise ValueError(f"grace period must be in [1, 600] s, got {self.grace_s}")
        Sensing.parse(self.graph.sensing)
        if self.part not in PARTS:
            raise ValueError(f"part must be one of {', '.join(PARTS)}, got '{self.part}'")
        bad = [k for k in self.robot_ids if not 0 <= k < robots]
        if bad:
            raise ValueError(f"robot ids {bad} are outside 0..{robots - 1}")
        if self.host_network and not self.server:
            raise ValueError("host_network needs server: the workstation's discovery server IP:PORT")
        if self.server:
            parse_endpoint(self.server)
        return net

    def address(self, offset: int) -> str:
        """Return the address ``offset`` hosts into the subnet."""
        return str(self.check().network_address + offset)

    def server_address(self) -> str:
        """Return the discovery server's "ADDRESS:PORT" (``server``, else the one on the bridge)."""
        return self.server or f"{self.address(ADDRESSES['discovery'])}:11811"

    def graph_options(self) -> list[str]:
        """Return the graph options every node role gets (the same as ``flock up``'s)."""
        g = self.graph
        return ["--world", g.world, "--robots", str(g.robots), "--backend", g.backend, "--mode", g.mode,
                "--sensing", g.sensing]


def _service(spec: SwarmSpec, command: list[str], offset: int, hostname: str) -> dict[str, Any]:
    """Return one service of the compose file."""
    service: dict[str, Any] = {
        "image": spec.image, "command": command, "hostname": hostname, "init": True,
        "restart": "unless-stopped", "stop_grace_period": f"{spec.grace_s}s",
        "environment": {"FLOCK_DISCOVERY_SERVER": spec.server_address(), "ROS_DISCOVERY_SERVER": spec.server_address()},
    }
    if spec.host_network:
        # Fast DDS makes a participant's GUID from the host's addresses and the process id: containers sharing
        # the host's network must not share process ids too (they would take each other's GUIDs), so pid: host.
        service.update(network_mode="host", pid="host")
        del service["hostname"]  # a host-network container has its host's name
        # Measured: on the host's network the image's LOCALHOST range lets discovery through the server match
        # every endpoint but no data flow; SUBNET (with the discovery server: no multicast discovery) works.
        service["environment"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    else:
        service["networks"] = {NETWORK: {"ipv4_address": spec.address(offset)}}
    return service


def compose_spec(spec: SwarmSpec) -> dict[str, Any]:
    """Return the compose file of ``spec`` as a mapping."""
    net = spec.check()
    services: dict[str, Any] = {}
    if spec.part != "robots":
        services.update(_workstation(spec))
    if spec.part != "workstation":
        local = spec.part == "all"  # robots beside the workstation's services wait for them
        for k in spec.robot_ids or range(spec.graph.robots):
            command = ["robot", "--id", str(k), "--mode", spec.graph.mode]
            services[f"robot_{k}"] = _service(spec, command, ROBOT_BASE + k, f"robot-{k}")
            if local:
                services[f"robot_{k}"]["depends_on"] = {"discovery": {"condition": "service_started"},
                                                        "sim": {"condition": "service_started"},
                                                        "manager": {"condition": "service_started"}}
    out: dict[str, Any] = {"services": services}
    if not spec.host_network:
        out["networks"] = {NETWORK: {"driver": "bridge", "internal": True, "ipam": {"config": [{"subnet": str(net)}]}}}
    if spec.part != "robots":
        out["volumes"] = {"results": {}}
    return out


def _workstation(spec: SwarmSpec) -> dict[str, Any]:
    """Return the discovery server, simulator, trial manager (and camera and tracker) services."""
    services = {"discovery": _service(spec, ["discovery", "--port", spec.server_address().rsplit(":", 1)[1]],
                                      ADDRESSES["discovery"], "discovery")}
    del services["discovery"]["environment"]["ROS_DISCOVERY_SERVER"]  # the server is no client of itself
    for role in ["sim", "manager"] + (["camera", "tracker"] if spec.graph.sensing == Sensing.TRACKER else []):
        command = [role, *spec.graph_options()] + (["--record-dir", "/data"] if role == "manager" else [])
        services[role] = dict(_service(spec, command, ADDRESSES[role], role),
                              depends_on={"discovery": {"condition": "service_started"}})
        services[role]["environment"]["ROS_SUPER_CLIENT"] = "TRUE"
    services["manager"]["volumes"] = ["results:/data"]
    return services


def write_compose(spec: SwarmSpec, path: str | Path) -> Path:
    """Write the compose file of ``spec`` to ``path`` (YAML, with a header saying how it was made)."""
    path = Path(path)
    g = spec.graph
    header = (f"# The simulated swarm in containers: {g.robots} robots in {g.world}, {g.backend} physics, "
              f"{g.mode}.\n# Generated by `flock containers compose --robots {g.robots} --world {g.world} "
              f"--backend {g.backend} --mode {g.mode}`; docker/README.md explains it.\n")
    body = yaml.safe_dump(compose_spec(spec), sort_keys=False, default_flow_style=False, width=120)
    path.write_text(header + body, encoding="utf-8")
    return path

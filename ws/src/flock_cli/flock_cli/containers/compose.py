"""The compose file of a simulated swarm in containers: discovery server, simulator, trial manager, N robots.

``compose_spec`` returns it as a mapping (``write_compose`` as YAML): one service per role of the image
(``flock_cli.containers.role``), every container with a fixed address on one user-defined bridge network with an
explicit subnet (``internal``: no route out of the host; unicast discovery through the server, all DDS traffic UDP),
``init`` (a tiny init forwards ``docker stop``'s SIGTERM), a grace period, a restart policy and the image's
healthcheck. The robots depend on the simulator and the manager, so ``docker compose down`` stops every robot
(each commands zero and exits) before the simulator. Trial results go to the named volume ``results``.
"""
from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

DEFAULT_SUBNET = "172.28.0.0/24"
DEFAULT_IMAGE = "flock-swarm:latest"
NETWORK = "flocknet"
# host offsets in the subnet: .1 is the bridge (the host), robot k is .(ROBOT_BASE + k)
ADDRESSES = {"discovery": 2, "sim": 3, "manager": 4, "camera": 5, "tracker": 6}
ROBOT_BASE = 10
MAX_ROBOTS = 200


@dataclass
class SwarmSpec:
    """What the compose file runs: the graph options of ``flock up`` plus the network and the image."""

    robots: int = 10
    world: str = "obs1"
    backend: str = "batch"
    mode: str = "lockstep"
    sensing: str = "sim"
    subnet: str = DEFAULT_SUBNET
    image: str = DEFAULT_IMAGE
    grace_s: int = 10  # docker stop: SIGTERM, then SIGKILL after this long

    def check(self) -> ipaddress.IPv4Network:
        """Return the subnet; ValueError naming what is wrong."""
        if not 1 <= self.robots <= MAX_ROBOTS:
            raise ValueError(f"robots must be in [1, {MAX_ROBOTS}] (one container each), got {self.robots}")
        try:
            net = ipaddress.IPv4Network(self.subnet)
        except ValueError as error:
            raise ValueError(f"subnet '{self.subnet}': {error}") from None
        if net.num_addresses < ROBOT_BASE + self.robots + 2:
            raise ValueError(f"subnet {net} has {net.num_addresses} addresses, too few for {self.robots} robots")
        if not net.is_private:
            raise ValueError(f"subnet {net} is not a private range: the swarm's network must not shadow real hosts")
        if not 1 <= self.grace_s <= 600:
            raise ValueError(f"grace period must be in [1, 600] s, got {self.grace_s}")
        return net

    def address(self, offset: int) -> str:
        """Return the address ``offset`` hosts into the subnet."""
        return str(self.check().network_address + offset)

    def server(self) -> str:
        """Return the discovery server's "ADDRESS:PORT" on the network."""
        return f"{self.address(ADDRESSES['discovery'])}:11811"

    def graph_options(self) -> list[str]:
        """Return the graph options every node role gets (the same as ``flock up``'s)."""
        return ["--world", self.world, "--robots", str(self.robots), "--backend", self.backend,
                "--mode", self.mode, "--sensing", self.sensing]


def _service(spec: SwarmSpec, command: list[str], offset: int, hostname: str) -> dict[str, Any]:
    """Return one service of the compose file."""
    return {
        "image": spec.image, "command": command, "hostname": hostname, "init": True,
        "restart": "unless-stopped", "stop_grace_period": f"{spec.grace_s}s",
        "environment": {"FLOCK_DISCOVERY_SERVER": spec.server(), "ROS_DISCOVERY_SERVER": spec.server()},
        "networks": {NETWORK: {"ipv4_address": spec.address(offset)}},
    }


def compose_spec(spec: SwarmSpec) -> dict[str, Any]:
    """Return the compose file of ``spec`` as a mapping."""
    net = spec.check()
    ready = {"condition": "service_healthy"}
    services: dict[str, Any] = {"discovery": _service(spec, ["discovery"], ADDRESSES["discovery"], "discovery")}
    del services["discovery"]["environment"]["ROS_DISCOVERY_SERVER"]  # the server is no client of itself
    workstation = ["sim", "manager"] + (["camera", "tracker"] if spec.sensing == "tracker" else [])
    for role in workstation:
        command = [role, *spec.graph_options()] + (["--record-dir", "/data"] if role == "manager" else [])
        services[role] = dict(_service(spec, command, ADDRESSES[role], role), depends_on={"discovery": ready})
        services[role]["environment"]["ROS_SUPER_CLIENT"] = "TRUE"
    services["manager"]["volumes"] = ["results:/data"]
    for k in range(spec.robots):
        command = ["robot", "--id", str(k), "--mode", spec.mode]
        services[f"robot_{k}"] = dict(_service(spec, command, ROBOT_BASE + k, f"robot-{k}"),
                                      depends_on={"discovery": ready, "sim": {"condition": "service_started"},
                                                  "manager": {"condition": "service_started"}})
    return {
        "services": services,
        "networks": {NETWORK: {"driver": "bridge", "internal": True,
                               "ipam": {"config": [{"subnet": str(net)}]}}},
        "volumes": {"results": {}},
    }


def write_compose(spec: SwarmSpec, path: str | Path) -> Path:
    """Write the compose file of ``spec`` to ``path`` (YAML, with a header saying how it was made)."""
    path = Path(path)
    header = (f"# The simulated swarm in containers: {spec.robots} robots in {spec.world}, {spec.backend} physics, "
              f"{spec.mode}.\n# Generated by `flock containers compose --robots {spec.robots} --world {spec.world} "
              f"--backend {spec.backend} --mode {spec.mode}`; docker/README.md explains it.\n")
    body = yaml.safe_dump(compose_spec(spec), sort_keys=False, default_flow_style=False, width=120)
    path.write_text(header + body, encoding="utf-8")
    return path

"""The container roles and the generated compose file, without Docker: what each container would run."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from flock_bringup.graph import GraphConfig, graph_commands
from flock_testbeds.containers.compose import SwarmSpec, compose_spec, swarm_graph, write_compose
from flock_testbeds.containers.role import main as role_main
from flock_testbeds.containers.role import parser, role_command

REPO = Path(__file__).resolve().parents[4]


def test_a_node_role_runs_what_flock_up_runs_with_the_servers_client_environment() -> None:
    args = parser("sim").parse_args(["sim", "--world", "obs1", "--robots", "4", "--backend", "batch",
                                "--discovery-server", "172.28.0.2:11811"])
    command, env = role_command(args)
    expected = graph_commands(GraphConfig(robots=4, world="obs1", backend="batch", include_ld=False))["swarm_sim"]
    assert command == expected
    assert env["ROS_DISCOVERY_SERVER"] == "172.28.0.2:11811" and env["ROS_SUPER_CLIENT"] == "TRUE"


def test_a_robot_role_is_flock_robot_on_sim_time_acting_on_complete_cycles_in_lockstep() -> None:
    args = parser("robot").parse_args(["robot", "--id", "3", "--discovery-server", "10.0.0.2:11811"])
    command, env = role_command(args)
    assert command[1:5] == ["-m", "flock_cli", "robot", "--id"] and "3" in command
    assert command[command.index("--companion-wait") + 1] == "0" and "--use-sim-time" in command
    assert "ROS_SUPER_CLIENT" not in env


@pytest.mark.parametrize("argv, message", [
    (["robot", "--discovery-server", "h:11811"], "needs --id"),
    (["sim", "--world", "obs1"], "no discovery server"),
    (["sim", "--world", "nowhere", "--discovery-server", "h:11811"], "nowhere"),
    (["tracker", "--discovery-server", "h:11811"], "need --sensing tracker"),
])
def test_a_bad_role_option_is_one_line_and_status_2(argv: list[str], message: str,
                                                     capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FLOCK_DISCOVERY_SERVER", raising=False)
    assert role_main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_the_compose_file_puts_every_robot_on_an_internal_network_with_a_fixed_address() -> None:
    spec = compose_spec(SwarmSpec(graph=swarm_graph(robots=3), subnet="10.77.0.0/24"))
    network = spec["networks"]["flocknet"]
    assert network["internal"] and network["ipam"]["config"] == [{"subnet": "10.77.0.0/24"}]
    services = spec["services"]
    assert set(services) == {"discovery", "sim", "manager", "robot_0", "robot_1", "robot_2"}
    assert services["robot_2"]["networks"]["flocknet"]["ipv4_address"] == "10.77.0.12"
    for name, service in services.items():
        assert service["init"] and service["restart"] == "unless-stopped", name
        assert service["environment"]["FLOCK_DISCOVERY_SERVER"] == "10.77.0.2:11811", name
    # the robots depend on the simulator: compose stops every robot first
    assert "sim" in services["robot_0"]["depends_on"]
    assert services["manager"]["volumes"] == ["results:/data"]


@pytest.mark.parametrize("spec, message", [
    (SwarmSpec(graph=swarm_graph(robots=0)), "robots must be"),
    (SwarmSpec(subnet="8.8.8.0/24"), "not a private range"),
    (SwarmSpec(graph=swarm_graph(robots=10), subnet="10.0.0.0/29"), "too few"),
    (SwarmSpec(subnet="10.0.0.300/24"), "subnet"),
])
def test_a_bad_swarm_spec_names_what_is_wrong(spec: SwarmSpec, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        compose_spec(spec)


def test_the_shipped_compose_file_is_the_generated_one(tmp_path: Path) -> None:
    shipped = REPO / "docker" / "compose.yaml"
    generated = write_compose(SwarmSpec(graph=swarm_graph(robots=10)), tmp_path / "compose.yaml")
    assert yaml.safe_load(shipped.read_text()) == yaml.safe_load(generated.read_text())


def test_several_hosts_share_one_discovery_server_on_their_host_networks() -> None:
    six = swarm_graph(robots=6)
    workstation = compose_spec(SwarmSpec(graph=six, part="workstation", host_network=True, server="10.42.0.1:11811"))
    robots = compose_spec(SwarmSpec(graph=six, part="robots", robot_ids=(3, 4, 5), host_network=True,
                                    server="10.42.0.1:11811"))
    assert set(workstation["services"]) == {"discovery", "sim", "manager"}
    assert set(robots["services"]) == {"robot_3", "robot_4", "robot_5"}
    assert "networks" not in workstation and "networks" not in robots
    for service in [*workstation["services"].values(), *robots["services"].values()]:
        assert service["network_mode"] == "host" and service["pid"] == "host"
        assert service["environment"]["FLOCK_DISCOVERY_SERVER"] == "10.42.0.1:11811"
        assert service["environment"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert "depends_on" not in robots["services"]["robot_3"]  # its simulator is on another host
    with pytest.raises(ValueError, match="needs server"):
        compose_spec(SwarmSpec(part="robots", host_network=True))
    with pytest.raises(ValueError, match="outside"):
        compose_spec(SwarmSpec(graph=swarm_graph(robots=3), robot_ids=(3,)))

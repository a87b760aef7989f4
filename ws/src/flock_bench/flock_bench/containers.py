"""``flock bench containers``: the swarm in containers, measured (the last line printed is JSON).

1. ``--build``: the image's build time from nothing (``--no-cache``) and from a warm cache (one source file changed);
2. start-up: seconds from ``compose up`` returning until the trial manager sees every robot;
3. exactness: one lockstep trial (batch physics) in containers against the single-process graph and the batch engine,
   same seed: the costs must be equal;
4. a robot container killed mid-trial (SIGKILL of its node): its robot stops (the simulator's watchdog), the trial is
   scored, the restart policy brings the container back and the next trial has all robots;
5. memory and CPU per robot container at rest and during a trial (``docker stats``);
6. ``compose stop``: seconds, exit codes, and whether every robot had stopped before the simulator.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from flock_testbeds.containers import docker_cli
from flock_testbeds.containers.compose import DEFAULT_IMAGE, SwarmSpec, swarm_graph, write_compose


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the bench's options."""
    parser.add_argument("--robots", type=int, default=10)
    parser.add_argument("--world", default="obs1")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--theta", type=float, default=0.005)
    parser.add_argument("--subnet", default="172.28.77.0/24", help="the bench network's subnet (removed after)")
    parser.add_argument("--image", default=DEFAULT_IMAGE)
    parser.add_argument("--build", action="store_true", help="also time image builds (from nothing: minutes)")
    parser.add_argument("--kill-robot", type=int, default=3, help="the robot whose container is killed mid-trial")


class Swarm:
    """A compose project of the bench: start, probe, kill, stop."""

    def __init__(self, spec: SwarmSpec, project: str) -> None:
        self.spec, self.project = spec, project
        self.file = str(write_compose(spec, Path(tempfile.mkdtemp(prefix="flock_swarm_")) / "compose.yaml"))

    def compose(self, *args: str, timeout: float = 300.0) -> str:
        """Run a compose command of the project; return its output."""
        return docker_cli.compose(self.project, self.file, *args, timeout=timeout).stdout

    def container(self, service: str) -> str:
        """Return the container id of ``service``."""
        return docker_cli.container_id(self.project, self.file, service)

    def probe(self, *args: str, timeout: float = 900.0) -> dict[str, Any]:
        """Run ``flock_testbeds.containers.probe args`` in the manager's container; return its JSON line."""
        done = docker_cli.run(["docker", "exec", self.container("manager"), "/opt/flock/docker/entrypoint.sh",
                               "python", "-m", "flock_testbeds.containers.probe", *args], timeout=timeout, check=False)
        lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
        if not lines:
            raise docker_cli.DockerError(f"probe {args[0]} printed nothing: {done.stderr.strip()[-600:]}")
        return json.loads(lines[-1])

    def node_pid(self, service: str) -> int:
        """Return the host pid of ``service``'s node (the child of the container's init)."""
        init = int(docker_cli.inspect(self.container(service), "{{.State.Pid}}"))
        with open(f"/proc/{init}/task/{init}/children", encoding="ascii") as text:
            children = [int(pid) for pid in text.read().split()]
        if not children:
            raise docker_cli.DockerError(f"{service}: its init (pid {init}) has no child")
        return children[0]

    def stats(self) -> dict[str, dict[str, float]]:
        """Return each container's CPU (% of one core) and memory (MB) now (``docker stats --no-stream``)."""
        ids = self.compose("ps", "-q").split()
        out = docker_cli.run(["docker", "stats", "--no-stream", "--format",
                              "{{.Name}}\t{{.CPUPerc}}\t{{.MemUsage}}", *ids], timeout=60).stdout
        table: dict[str, dict[str, float]] = {}
        for line in out.splitlines():
            name, cpu, memory = line.split("\t")
            table[name] = {"cpu_pct": float(cpu.rstrip("%")), "mem_mb": _megabytes(memory.split("/")[0])}
        return table


def _megabytes(text: str) -> float:
    """Parse docker's memory figure ("71.2MiB", "1.1GiB") in MB (2**20 bytes)."""
    text = text.strip()
    for unit, scale in (("KiB", 1 / 1024), ("MiB", 1.0), ("GiB", 1024.0), ("kB", 1 / 1000), ("MB", 1.0),
                        ("GB", 1000.0), ("B", 1 / 2**20)):
        if text.endswith(unit):
            return float(text[: -len(unit)]) * scale
    return float("nan")


def robot_figures(table: dict[str, dict[str, float]]) -> dict[str, float]:
    """Return the median and max CPU and memory of the robot containers in a stats table."""
    robots = [row for name, row in table.items() if "robot" in name]
    if not robots:
        return {}
    cpu, memory = [r["cpu_pct"] for r in robots], [r["mem_mb"] for r in robots]
    return {"cpu_pct_median": statistics.median(cpu), "cpu_pct_max": max(cpu),
            "mem_mb_median": statistics.median(memory), "mem_mb_max": max(memory)}


def build_times(image: str) -> dict[str, float]:
    """Time a build from nothing and a rebuild after one source file changed (warm cache); seconds."""
    import subprocess

    root = Path(os.environ.get("LD_FLOCKING_ROOT", "."))
    build = ["bash", str(root / "docker" / "build.sh"), "--local-base", "--tag", image]

    def timed(extra: list[str]) -> float:
        start = time.monotonic()
        subprocess.run(build + extra, check=True, capture_output=True, timeout=3600)
        return time.monotonic() - start

    cold = timed(["--no-cache"])
    marker = root / "ws" / "src" / "flock_cli" / "flock_cli" / "containers" / "__init__.py"
    text = marker.read_text(encoding="utf-8")  # the build cache compares contents: change one byte
    try:
        marker.write_text(text + "\n", encoding="utf-8")
        warm = timed([])
    finally:
        marker.write_text(text, encoding="utf-8")
    return {"build_from_nothing_s": round(cold, 1), "build_warm_one_file_changed_s": round(warm, 1)}


def reference_costs(spec: SwarmSpec, seed: int, theta: float) -> dict[str, float]:
    """Return the cost of the trial on the batch engine and through the single-process graph on this host."""
    from flock_bringup.graph import Graph, GraphConfig
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec
    from trial_manager.client import TrialClient

    engine = BatchEngine(spec.graph.world)
    batch = engine.run([TrialSpec(params=LDParams.default(), theta=theta, seed=seed)])[0]
    saved = {key: os.environ.get(key) for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update(ROS_DOMAIN_ID=str(1 + (os.getpid() + 88) % 100), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    try:
        with Graph(GraphConfig(robots=spec.graph.robots, world=spec.graph.world, backend="batch", mode="lockstep")), \
                TrialClient(timeout=60.0) as client:
            client.wait_ready(timeout=120.0)
            graph = client.run_trial(world=spec.graph.world, theta=theta, seed=seed)
    finally:
        for key, value in saved.items():
            os.environ.pop(key, None) if value is None else os.environ.__setitem__(key, value)
    return {"batch_engine_C": batch.C, "single_process_graph_C": graph.C}


def _during(swarm: Swarm, work: threading.Thread, period: float = 3.0) -> list[dict[str, dict[str, float]]]:
    """Sample ``swarm.stats()`` while ``work`` runs."""
    samples = []
    while work.is_alive():
        samples.append(swarm.stats())
        work.join(timeout=period)
    return samples


def kill_check(swarm: Swarm, robot: int, seed: int, theta: float) -> dict[str, Any]:
    """Kill a robot's node mid-trial; return what the trial said and how the container came back."""
    service = f"robot_{robot}"
    box: dict[str, Any] = {}
    work = threading.Thread(target=lambda: box.update(swarm.probe("trial", "--world", swarm.spec.graph.world, "--seed",
                                                                  str(seed), "--theta", str(theta))))
    work.start()
    time.sleep(4.0)
    os.kill(swarm.node_pid(service), 9)
    killed_at = time.monotonic()
    back = nan = float("nan")
    while time.monotonic() - killed_at < 120:  # the restart policy, while the trial goes on
        if int(docker_cli.inspect(swarm.container(service), "{{.RestartCount}}")) >= 1 and \
                docker_cli.inspect(swarm.container(service), "{{.State.Running}}") == "true":
            back = time.monotonic() - killed_at
            break
        time.sleep(0.2)
    work.join(timeout=900)
    rejoined = swarm.probe("ready", "--robots", str(swarm.spec.graph.robots), "--timeout", "60")
    after = swarm.probe("trial", "--world", swarm.spec.graph.world, "--seed", str(seed + 1), "--theta", "0")
    killed = box.get("robots", [{}] * (robot + 1))[robot]
    return {"trial_scored": bool(box.get("ok")), "killed_robot_failed": bool(killed.get("failed")),
            "killed_robot_cause": killed.get("cause", ""), "killed_trial_C": box.get("C", nan),
            "restart_count": int(docker_cli.inspect(swarm.container(service), "{{.RestartCount}}")),
            "running_again_after_s": round(back, 2), "rejoined": bool(rejoined.get("ready")),
            "next_trial_completed": bool(after.get("completed")),
            "next_trial_watchdog_failures": sum(r["cause"] == "watchdog" for r in after.get("robots", []))}


def stop_check(swarm: Swarm) -> dict[str, Any]:
    """Stop the swarm (compose stop); return its seconds, the exit codes and the robots-first order."""
    names = {service: swarm.container(service) for service in ("sim", "manager", "discovery")}
    robots = [swarm.container(f"robot_{k}") for k in range(swarm.spec.graph.robots)]
    start = time.monotonic()
    swarm.compose("stop", "--timeout", str(swarm.spec.grace_s), timeout=600)
    seconds = time.monotonic() - start
    codes = {cid: int(docker_cli.inspect(cid, "{{.State.ExitCode}}")) for cid in [*names.values(), *robots]}
    finished = {cid: docker_cli.inspect(cid, "{{.State.FinishedAt}}") for cid in [*names.values(), *robots]}
    stopped_clean = sum("stopped by SIGTERM" in docker_cli.run(["docker", "logs", cid], check=False).stderr
                        for cid in robots)
    services = {cid: name for name, cid in names.items()} | {cid: f"robot_{k}" for k, cid in enumerate(robots)}
    return {"stop_s": round(seconds, 2), "exit_codes": sorted(set(codes.values())),
            "killed_after_grace": sorted(services[cid] for cid, code in codes.items() if code == 137),
            "robots_stopped_before_sim": all(finished[cid] <= finished[names["sim"]] for cid in robots),
            "robots_logged_stop": stopped_clean}


def bench_containers(args: argparse.Namespace) -> dict[str, Any]:
    """Run the container bench; return its figures."""
    reason = docker_cli.available()
    if reason:
        raise OSError(f"flock bench containers needs a running Docker daemon: {reason}")
    figures: dict[str, Any] = {"robots": args.robots, "world": args.world, "seed": args.seed, "theta": args.theta}
    if args.build:
        figures.update(build_times(args.image))
    figures["image_size_mb"] = round(int(docker_cli.inspect(args.image, "{{.Size}}")) / 1e6)
    spec = SwarmSpec(graph=swarm_graph(robots=args.robots, world=args.world, backend="batch", mode="lockstep"),
                     subnet=args.subnet, image=args.image)
    swarm = Swarm(spec, f"flockbench{os.getpid()}")
    try:
        start = time.monotonic()
        swarm.compose("up", "-d", timeout=600)
        started = time.monotonic()
        ready = swarm.probe("ready", "--robots", str(args.robots), "--timeout", "120")
        figures.update(up_s=round(started - start, 2), matched_after_start_s=round(time.monotonic() - started, 2),
                       ready=ready.get("ready"))
        time.sleep(5.0)
        figures["robot_container_at_rest"] = robot_figures(swarm.stats())
        box: dict[str, Any] = {}
        work = threading.Thread(target=lambda: box.update(swarm.probe(
            "trial", "--world", args.world, "--seed", str(args.seed), "--theta", str(args.theta))))
        work.start()
        samples = _during(swarm, work)
        figures["robot_container_in_trial"] = robot_figures({f"{name}#{i}": row for i, table in enumerate(samples)
                                                             for name, row in table.items()})
        figures.update(containers_C=box.get("C"), containers_T=box.get("T"), containers_wall_s=box.get("wall_s"))
        figures.update(reference_costs(spec, args.seed, args.theta))
        figures["costs_equal"] = figures["containers_C"] == figures["batch_engine_C"] == \
            figures["single_process_graph_C"]
        figures["kill"] = kill_check(swarm, args.kill_robot, args.seed + 100, 0.0)  # no random failure first
        figures["stop"] = stop_check(swarm)
    finally:
        swarm.compose("down", "--volumes", "--timeout", "5", timeout=600)
    return figures

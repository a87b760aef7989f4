"""Thin wrappers of the ``docker`` and compose command lines (the only way this package talks to Docker).

Compose is ``docker compose`` (v2) when that plugin exists, else ``docker-compose`` (v1, Debian's package);
both read the same file. Every call has a timeout, and a failure is an ``OSError`` with the command's last
output lines, so nothing waits forever.
"""
from __future__ import annotations

import shutil
import subprocess
from functools import lru_cache
from typing import Sequence


class DockerError(OSError):
    """A docker or compose command failed (the message names it and gives its output's tail)."""


def run(command: Sequence[str], timeout: float = 120.0, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``command``, capturing its output; DockerError when it fails (with ``check``) or times out."""
    try:
        done = subprocess.run(list(command), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise DockerError(f"'{' '.join(command)}' did not finish in {timeout:.0f} s") from None
    except FileNotFoundError:
        raise DockerError(f"'{command[0]}' not found: install Docker (Debian: apt-get install docker.io)") from None
    if check and done.returncode != 0:
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-8:])
        raise DockerError(f"'{' '.join(command)}' failed (status {done.returncode}): {tail}")
    return done


def available() -> str:
    """Return '' when a Docker daemon answers, else why not."""
    if not shutil.which("docker"):
        return "no docker command"
    try:
        done = subprocess.run(["docker", "info", "--format", "{{.ServerVersion}}"], capture_output=True, text=True,
                              timeout=20)
    except (subprocess.TimeoutExpired, OSError) as error:
        return f"docker info: {error}"
    return "" if done.returncode == 0 else f"the Docker daemon does not answer: {done.stderr.strip()[-200:]}"


@lru_cache(maxsize=1)
def compose_command() -> tuple[str, ...]:
    """Return the compose program: ``docker compose`` (v2) or ``docker-compose`` (v1); DockerError if neither."""
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True,
                                                 timeout=20).returncode == 0:
        return ("docker", "compose")
    if shutil.which("docker-compose"):
        return ("docker-compose",)
    raise DockerError("no compose: install the docker compose plugin or docker-compose (apt-get install "
                      "docker-compose)")


def compose(project: str, file: str, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """Run ``compose -p project -f file args``."""
    return run([*compose_command(), "-p", project, "-f", file, *args], timeout=timeout)


def container_id(project: str, file: str, service: str) -> str:
    """Return the id of ``service``'s container; DockerError when it has none."""
    found = compose(project, file, "ps", "-q", service, timeout=60).stdout.split()
    if not found:
        raise DockerError(f"service {service} of project {project} has no container")
    return found[0]


def inspect(container: str, template: str) -> str:
    """Return ``docker inspect -f template container``."""
    return run(["docker", "inspect", "-f", template, container], timeout=30).stdout.strip()

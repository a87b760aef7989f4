"""Find and remove what a ``Lan`` made, by its name: for tests' checks and after its maker was killed.

A ``Lan`` writes ``/run/flock-lan/<name>.pid`` (its process id) when it starts and removes it when it closes;
``sweep`` (run by every ``Lan.start``) removes the LANs whose process is gone. Only names of the form a
``Lan`` gives are matched: namespaces ``<name>-ws`` / ``<name>-r<k>``, links ``<name>b|w|<k>``, and FORWARD
rules naming the bridge ``<name>b``.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

MARKERS = Path("/run/flock-lan")  # <name>.pid: the process that made a LAN, for ``sweep`` after a kill -9


def sh(*argv: str, check: bool = True) -> subprocess.CompletedProcess:
    """Run one command (no shell), capturing its output; raise with its stderr when it fails and ``check``."""
    done = subprocess.run(list(argv), capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if check and done.returncode != 0:
        raise OSError(f"{' '.join(argv)}: {done.stderr.strip() or f'exit status {done.returncode}'}")
    return done


def _owned(name: str) -> tuple[list[str], list[str], list[str]]:
    """Return the namespaces, root-namespace links and FORWARD rules (``-S`` form) that belong to the LAN ``name``."""
    ns_re, link_re = re.compile(rf"{re.escape(name)}-(ws|r\d+)"), re.compile(rf"{re.escape(name)}(b|w|\d+)")
    spaces = [line.split()[0] for line in sh("ip", "netns", "list").stdout.splitlines()
              if line.split() and ns_re.fullmatch(line.split()[0])]
    links = [ifname for line in sh("ip", "-o", "link", "show").stdout.splitlines()
             if link_re.fullmatch(ifname := line.split(":")[1].strip().split("@")[0])]
    rules = []
    if shutil.which("iptables"):
        rules = [line for line in sh("iptables", "-w", "-S", "FORWARD").stdout.splitlines()
                 if f" {name}b " in f"{line} "]
    return spaces, links, rules


def leftovers(name: str) -> list[str]:
    """Namespaces, links and FORWARD rules of the LAN ``name`` that still exist (empty after ``close``)."""
    spaces, links, rules = _owned(name)
    return [f"netns {n}" for n in spaces] + [f"link {n}" for n in links] + [f"rule {r}" for r in rules]


def remove(name: str) -> list[str]:
    """Remove whatever of the LAN ``name`` still exists (its processes killed first); return what was removed."""
    spaces, links, rules = _owned(name)
    for ns in spaces:
        for pid in sh("ip", "netns", "pids", ns, check=False).stdout.split():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
    for rule in rules:
        sh("iptables", "-w", *rule.replace("-A ", "-D ", 1).split(), check=False)
    for link in links:
        sh("ip", "link", "del", link, check=False)
    for ns in spaces:
        sh("ip", "netns", "del", ns, check=False)
    return [*spaces, *links, *rules]


def sweep() -> list[str]:
    """Remove the LANs whose creating process is gone (killed before ``close``); return the names removed."""
    removed = []
    for marker in sorted(MARKERS.glob("*.pid")) if MARKERS.is_dir() else []:
        try:
            pid = int(marker.read_text().strip() or "0")
            os.kill(pid, 0)
            continue  # its creator still runs
        except ProcessLookupError:
            pass
        except (ValueError, PermissionError, OSError):
            continue
        remove(marker.stem)
        marker.unlink(missing_ok=True)
        removed.append(marker.stem)
    return removed

"""The running-trial marker: how a restarted trial manager knows that its predecessor died mid-trial.

When a trial starts the manager writes ``trial_running.json`` (world, seed, theta, started_at wall
time, record_dir) to its state folder: ``record_dir`` if set, else the ``state_dir`` parameter
(default ``~/.local/state/ld_flocking/domain_<ROS_DOMAIN_ID>``); it removes the marker when the
trial ends (succeeded, aborted or canceled). A marker found at start-up is a trial that never
ended: the new manager reports it as aborted (``interrupted_record``). Writes and removals are
atomic (a temporary file, then ``os.replace``), so a reader never sees half a marker.
"""
from __future__ import annotations

import json
import os
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

MARKER = "trial_running.json"


def default_state_dir() -> str:
    """Return ``~/.local/state/ld_flocking/domain_<ROS_DOMAIN_ID>`` (expanded; domain 0 when unset)."""
    domain = os.environ.get("ROS_DOMAIN_ID", "") or "0"
    return str(Path("~/.local/state/ld_flocking").expanduser() / f"domain_{domain}")


def state_folder(record_dir: str, state_dir: str) -> Path:
    """Return the folder of the marker: ``record_dir`` if set, else ``state_dir`` (``~`` expanded)."""
    return Path(record_dir or state_dir).expanduser()


def wall_time() -> str:
    """Return the wall time now, ISO 8601 with the UTC offset, to the second."""
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def write_marker(folder: Path, info: dict[str, Any]) -> None:
    """Write ``info`` as the marker in ``folder`` (created if needed), atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(prefix=".trial_running.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as out:
            json.dump(info, out)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, folder / MARKER)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def remove_marker(folder: Path) -> None:
    """Remove the marker of ``folder``, if any, atomically (renamed away, then deleted)."""
    marker = folder / MARKER
    if not marker.exists():
        return
    gone = folder / f".{MARKER}.{os.getpid()}.removed"
    try:
        os.replace(marker, gone)
    except FileNotFoundError:
        return
    gone.unlink(missing_ok=True)


def read_marker(folder: Path) -> dict[str, Any] | None:
    """Return the marker of ``folder`` (None when there is none; ``{}`` when it cannot be read)."""
    marker = folder / MARKER
    try:
        text = marker.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError:
        return {}
    try:
        info = json.loads(text)
    except ValueError:
        return {}
    return info if isinstance(info, dict) else {}


def interrupted_record(marker: dict[str, Any], restarted: str) -> dict[str, Any]:
    """Return the aborted summary of the trial that ``marker`` names, the manager restarted at ``restarted``."""
    return {"world": marker.get("world"), "seed": marker.get("seed"), "theta": marker.get("theta"),
            "started_at": marker.get("started_at"), "record_dir": marker.get("record_dir", ""),
            "completed": False, "aborted": True,
            "message": f"interrupted: the trial manager stopped during the trial (restarted {restarted})"}

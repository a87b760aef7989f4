"""Every trial that started leaves one record: the running-trial marker and the lines of ``results.jsonl``.

A trial starts when the manager accepts its goal. It then ends in exactly one line of
``record_dir/results.jsonl`` with a ``status``: ``completed`` or ``timed out`` (scored, written by the
manager after the trial), ``cancelled`` (scored up to the cancel), ``aborted`` (the simulator, the pose
source or the LD nodes failed it, or the goal could not be set up: ``reason`` says why) or
``interrupted`` (the manager itself died: its successor finds the marker at start-up and writes the
line, after making the dead trial's bag readable, ``trial_manager.bag.recover_bags``). Aborted and
interrupted records also go out on ``/trial_manager/aborted`` (std_msgs/String JSON, transient local).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rclpy.node import Node
from std_msgs.msg import String

from flocking_ros.adapter import LATCHED, QUIET_PUB

from .bag import recover_bags
from .interrupted import interrupted_record, read_marker, remove_marker, state_folder, wall_time, write_marker
from .record import append_summary


def aborted_record(request: Any, default_world: str, trial: int, reason: str, started_at: str) -> dict[str, Any]:
    """Return the ``results.jsonl`` record of a trial (goal ``request``) aborted for ``reason``."""
    return {"world": request.world or default_world, "seed": int(request.seed), "theta": float(request.theta),
            "trial_id": trial, "started_at": started_at, "status": "aborted", "completed": False, "aborted": True,
            "message": reason}


class TrialLedger:
    """The trial manager ``node``'s marker of the running trial and its records (``record_dir`` '' = none)."""

    def __init__(self, node: Node, record_dir: str, state_dir: str) -> None:
        self.node = node
        self.record_dir = record_dir
        self.marker_dir = state_folder(record_dir, state_dir)
        self.aborted_pub = node.create_publisher(String, "~/aborted", LATCHED, event_callbacks=QUIET_PUB)
        self.started_at = ""  # wall time the running trial started (ISO 8601)

    def report_interrupted(self) -> str:
        """At start-up: report a trial the previous manager never finished (its marker is still here).

        Returns the hex goal id of that trial ('' when none is known), so that a client's resend of it is not
        run as a new trial.
        """
        marker = read_marker(self.marker_dir)
        if marker is None:
            if self.record_dir:  # a bag left open by a manager that died without its marker
                self._recover(self.record_dir, None)
            return ""
        record = interrupted_record(marker, wall_time())
        record["status"] = "interrupted"
        self.node.get_logger().warning(f"{record['message']}: world {record['world']}, seed {record['seed']}, "
                                       f"started {record['started_at']}; reported as aborted")
        if record["record_dir"]:
            recovered = self._recover(record["record_dir"], record)
            if recovered:
                record["bag_path"] = str(recovered[-1])
            self.append(record, Path(record["record_dir"]))
        self.unmark()
        self.aborted_pub.publish(String(data=json.dumps(record)))
        return str(marker.get("goal_id", ""))

    def _recover(self, folder: str, record: dict[str, Any] | None) -> list[Path]:
        """Make the bags in ``folder`` left open by a dead writer readable (their result: ``record``)."""
        try:
            recovered = recover_bags(folder, record)
        except OSError as error:
            self.node.get_logger().error(f"could not recover the bags in {folder}: {error}")
            return []
        for path in recovered:
            self.node.get_logger().warning(f"recovered the bag {path}, left open by a trial manager that died")
        return recovered

    def mark_running(self, request: Any, default_world: str, trial: int, goal: str = "") -> None:
        """Write the running-trial marker of goal ``request`` (hex id ``goal``); a warning if it cannot be written."""
        self.started_at = wall_time()
        info = {"world": request.world or default_world, "seed": int(request.seed), "theta": float(request.theta),
                "trial_id": trial, "started_at": self.started_at, "record_dir": self.record_dir, "goal_id": goal}
        try:
            write_marker(self.marker_dir, info)
        except OSError as error:
            self.node.get_logger().warning(f"no running-trial marker (an interruption will go unreported): {error}")

    def unmark(self) -> None:
        """Remove the running-trial marker (the trial ended and is recorded)."""
        try:
            remove_marker(self.marker_dir)
        except OSError as error:
            self.node.get_logger().warning(f"could not remove the running-trial marker: {error}")

    def append(self, record: dict[str, Any], folder: Path | None = None) -> None:
        """Append ``record`` to ``results.jsonl`` of ``folder`` (default: record_dir; nothing if none is set)."""
        folder = folder if folder is not None else (Path(self.record_dir) if self.record_dir else None)
        if folder is None:
            return
        try:
            append_summary(folder, record)
        except OSError as error:
            self.node.get_logger().error(f"could not record the trial in {folder}: {error}")

    def aborted(self, record: dict[str, Any]) -> None:
        """Record the aborted trial ``record``: its line and ``~/aborted``."""
        self.append(record)
        self.aborted_pub.publish(String(data=json.dumps(record)))

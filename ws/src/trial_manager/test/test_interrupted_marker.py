"""The running-trial marker: atomic write and removal, and the aborted record it becomes (no ROS graph)."""
from __future__ import annotations

import json

from trial_manager.interrupted import (
    MARKER,
    interrupted_record,
    read_marker,
    remove_marker,
    state_folder,
    write_marker,
)


def test_marker_round_trip_leaves_no_temporary_files(tmp_path):
    folder = tmp_path / "state"
    info = {"world": "tiny5", "seed": 3, "theta": 0.1, "started_at": "2026-01-01T00:00:00+00:00",
            "record_dir": str(tmp_path)}
    assert read_marker(folder) is None
    write_marker(folder, info)
    assert read_marker(folder) == info and [p.name for p in folder.iterdir()] == [MARKER]
    write_marker(folder, dict(info, seed=4))  # replaced whole
    assert (read_marker(folder) or {})["seed"] == 4
    remove_marker(folder)
    remove_marker(folder)  # twice is fine
    assert read_marker(folder) is None and list(folder.iterdir()) == []


def test_unreadable_marker_is_still_an_interruption(tmp_path):
    (tmp_path / MARKER).write_text("{half", encoding="utf-8")
    assert read_marker(tmp_path) == {}
    record = interrupted_record({}, "now")
    assert record["aborted"] is True and record["completed"] is False and record["record_dir"] == ""


def test_interrupted_record_names_the_trial_and_the_restart(tmp_path):
    marker = {"world": "obs1", "seed": 7, "theta": 0.0, "started_at": "then", "record_dir": "/r"}
    record = interrupted_record(marker, "2026-12-15T09:00:00+00:00")
    assert record["message"] == ("interrupted: the trial manager stopped during the trial "
                                 "(restarted 2026-12-15T09:00:00+00:00)")
    assert (record["world"], record["seed"], record["started_at"], record["record_dir"]) == ("obs1", 7, "then", "/r")
    json.dumps(record)
    assert state_folder("", str(tmp_path)) == tmp_path and state_folder("/r", str(tmp_path)).as_posix() == "/r"

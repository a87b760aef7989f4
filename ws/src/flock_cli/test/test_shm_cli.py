"""``flock shm-clean`` prints every file it removes and a summary, and leaves a locked name alone.

A folder of made-up Fast DDS files (no ROS): one stale segment, one whose lock this test holds.
"""
from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

import pytest


def test_shm_clean_prints_what_it_removed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from flock_cli.cli import main

    for name in ("fastrtps_0123456789abcdef", "fastrtps_aaaaaaaaaaaaaaaa"):
        for file in (name, name + "_el"):
            (tmp_path / file).write_bytes(b"")
            os.utime(tmp_path / file, (time.time() - 60, time.time() - 60))
    fd = os.open(tmp_path / "fastrtps_aaaaaaaaaaaaaaaa_el", os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a living holder
    try:
        assert main(["shm-clean", "--shm-dir", str(tmp_path)]) == 0
    finally:
        os.close(fd)
    out = capsys.readouterr().out.splitlines()
    assert out == [f"removed {tmp_path}/fastrtps_0123456789abcdef", f"removed {tmp_path}/fastrtps_0123456789abcdef_el",
                   "1 stale Fast DDS shared-memory name(s) and 0 orphaned port(s) removed (2 files); 1 in use, "
                   "0 too new to judge, 0 busy"]
    assert sorted(os.listdir(tmp_path)) == ["fastrtps_aaaaaaaaaaaaaaaa", "fastrtps_aaaaaaaaaaaaaaaa_el"]
    assert main(["shm-clean", "--shm-dir", str(tmp_path), "--min-age", "-1"]) == 2  # a user error, one line

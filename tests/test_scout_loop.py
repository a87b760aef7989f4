"""The whole Scout loop: emulated Scouts' motion moves the simulated floor, the camera and tracker sense it.

In one emulated LAN (``flock_testbeds.lan.scout_lab``): per robot host a real ROS 1 master (Debian's rosmaster)
and the Scout motor emulator; on the workstation what ``flock lab --sensing tracker`` runs (simulator in real
time, synthetic overhead camera, tracker, trial manager), the floor link and one ``flock robot --base scout
--ros1-master http://<robot host>:11311`` per robot. A trial run from the workstation's namespace must
complete, scored from the tracked poses, with every Scout kept alive by its bridge (>= 5 Hz, no deadman stop
mid-trial), and cost within ``TOLERANCE`` (the issue's 10 %) of the same trial (world, seed, parameters,
robot: the Scout's geometry and limits) with the ``wheels`` base on the same testbed. ``flock bench scout``
is the 10-robot comparison; this is the smallest that checks the claim: 3 robots in the 4 m test world at
time scale 2 (the deadman and the keep-alive run on the wall clock, so the bridge's 10 Hz still holds).

Needs root (network namespaces), Debian's ROS 1 and the Fast DDS discovery server; skipped with the reason.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from flock_testbeds.lan.cleanup import leftovers
from flock_testbeds.lan.netns import Lan
from flock_testbeds.lan.scout_lab import ScoutLab, ScoutSetup, run_trials, scout_lab_graph, scout_lab_unavailable

ROBOTS = 3
WORLD = str(Path(__file__).parent / "fixtures" / "tiny5.yaml")
SEED = 1
TIME_SCALE = 2.0
TOLERANCE = 0.10  # relative difference of the Scout trial's cost to the wheels trial's
KEEP_ALIVE_HZ = 5.0  # the Scout's motors stop 0.6 s after the last command: at least 5 Hz

REASON = scout_lab_unavailable("scout")
pytestmark = pytest.mark.skipif(bool(REASON), reason=REASON or "runs")


def _trial(lan: Lan, base: str, logs: Path) -> dict[str, Any]:
    """Run the seeded trial through a fresh testbed with ``base`` on ``lan``; return the driver's trial event."""
    config = scout_lab_graph(base, robots=ROBOTS, world=WORLD, time_scale=TIME_SCALE, log_dir=str(logs / base))
    return run_trials(ScoutLab(lan, config, ScoutSetup(base)), [SEED], ready_timeout=90.0, wall_timeout=90.0)[0]


def test_emulated_scouts_complete_a_lab_trial_within_tolerance_of_wheels(ros_env_factory: Any,
                                                                         tmp_path: Path) -> None:
    with ros_env_factory(91):
        lan = Lan(robots=ROBOTS)
        with lan:
            scout = _trial(lan, "scout", tmp_path)
            wheels = _trial(lan, "wheels", tmp_path)
        assert leftovers(lan.name) == [], "the LAN left things behind"
    for trial in (scout, wheels):
        assert trial["completed"] and trial["failures"] == 0, trial
        assert trial["pose_source"] == "overhead_tracker", trial
    counts = scout["scouts"]
    assert counts["cmd"] >= KEEP_ALIVE_HZ * ROBOTS * scout["wall_s"], counts  # every Scout kept alive
    assert counts["deadman"] == 0, counts  # no Scout's motors stopped for want of a command
    assert counts["command"] > 0, counts  # the emulators' motors moved on the bridges' commands
    relative = scout["C"] / wheels["C"] - 1.0
    print(f"scout C={scout['C']:.3f} T={scout['T']:.1f}  wheels C={wheels['C']:.3f} T={wheels['T']:.1f}  "
          f"relative {relative:+.1%}  scouts {counts}")
    assert abs(relative) <= TOLERANCE, (scout, wheels)

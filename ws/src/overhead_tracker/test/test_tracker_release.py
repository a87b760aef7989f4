"""The tracker's sensing release: a tracked frame's sensing waits for the trial manager's go of its stamp."""
from __future__ import annotations

import pytest

from overhead_tracker.release import KEEP_FRAMES, SensingRelease


def test_a_frame_waits_for_its_go_and_takes_the_go_cycle() -> None:
    release: SensingRelease[str] = SensingRelease("go")
    assert release.tracked(100, "frame 100") is None  # no trial yet: wait
    assert release.go(100, 0, stop=False) == "frame 100"  # cycle 0 of a trial
    assert release.tracked(100, "again") == 0  # a re-render of the released frame goes out at once
    assert release.tracked(200, "frame 200") is None
    assert release.go(200, 1, stop=False) == "frame 200"


def test_a_stop_closes_the_gate_and_old_frames_are_dropped() -> None:
    release: SensingRelease[str] = SensingRelease("go")
    for stamp in range(KEEP_FRAMES + 3):
        release.tracked(stamp, f"frame {stamp}")
    assert release.go(0, 0, stop=False) is None  # dropped: only the last KEEP_FRAMES wait
    assert release.go(5, 1, stop=False) == "frame 5"
    assert release.go(4, 1, stop=False) is None  # older than a released go: gone
    assert release.go(6, 2, stop=True) is None
    assert release.tracked(6, "after the trial") is None  # no trial: nothing goes out


def test_gate_always_sends_every_frame_and_bad_gates_are_refused() -> None:
    always: SensingRelease[str] = SensingRelease("always")
    assert always.tracked(1, "x") == -1
    with pytest.raises(ValueError, match="sensing_gate must be one of go, always"):
        SensingRelease("sometimes")

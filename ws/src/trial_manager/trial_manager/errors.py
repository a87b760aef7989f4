"""The trial manager's own error: a trial that could not be run or finished."""
from __future__ import annotations


class TrialError(RuntimeError):
    """A trial could not be run (the simulator or an LD node did not answer, or refused)."""

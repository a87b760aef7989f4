"""Stop cleanly on SIGTERM and SIGHUP, as on Ctrl-C.

``docker stop``, systemd and ``timeout`` send SIGTERM; a closed terminal sends SIGHUP. ``flock``
turns both into ``Terminated`` (a KeyboardInterrupt), so every command that started processes stops
them in the same ``finally`` blocks that serve Ctrl-C.
"""
from __future__ import annotations

import signal
from types import FrameType

TERMINATING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process got SIGTERM or SIGHUP; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    """Signal handler: turn the signal into ``Terminated`` in the main thread."""
    raise Terminated(signum)


def install_termination_handlers() -> None:
    """Make SIGTERM and SIGHUP raise ``Terminated`` in the main thread (call once, from the main thread)."""
    for signum in TERMINATING_SIGNALS:
        signal.signal(signum, _raise_terminated)

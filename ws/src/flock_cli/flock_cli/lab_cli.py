"""``flock lab``: (being written for issue 10)."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``lab`` sub-command (not yet)."""

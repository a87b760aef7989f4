"""Batch simulator of a differential-drive robot swarm, standing in for the overhead tracker."""

from ld_flocking.jit_cache import configure as _configure_jit_cache

_configure_jit_cache()

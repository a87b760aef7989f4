"""Trial manager: failures, end condition, cost, the flock CLI and the off-line optimiser."""

from ld_flocking.jit_cache import configure as _configure_jit_cache

_configure_jit_cache()

"""Leaderless distributed (LD) flocking controller: parameters, control law and ROS node."""

from .jit_cache import configure as _configure_jit_cache

_configure_jit_cache()

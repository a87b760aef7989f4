"""ROS-free cores of the LD flocking stack; nothing here imports rclpy.

The LD law and robot model (``ld``), the world, geometry and sensing emulation (``world``), physics
backends (``physics``), the task rules, cost and the one trial loop (``trial``) and the off-line
optimiser (``optimize``).
"""

from .jit_cache import configure as _configure_jit_cache

_configure_jit_cache()

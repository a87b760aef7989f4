"""Physics backends of the simulator, chosen by name (``make_backend("batch" | "pybullet", ...)``).

Every backend has the same small interface (see ``base.PhysicsBackend``): reset to poses, mark
robots failed (failed robots are immovable), advance one sensory cycle at given wheel speeds,
report ground-truth poses and IR readings. Range/bearing and goal bearing are emulated from the
poses by ``flocking_core.world.sensing`` for every backend, exactly as the overhead tracker does.
"""
from __future__ import annotations

from .base import PhysicsBackend

BACKENDS = ("batch", "pybullet")


def make_backend(name: str, world, robot, dt: float, **options) -> PhysicsBackend:
    """Build the backend called ``name`` for a world and robot model.

    ``options`` go to its constructor (pybullet: physics_hz, contact_friction, ir_cast_range).
    """
    if name == "batch":
        from .batch import BatchBackend

        if options:
            raise ValueError(f"the batch backend takes no options, got {', '.join(sorted(options))}")
        return BatchBackend(world, robot, dt)
    if name == "pybullet":
        from .pybullet_backend import PybulletBackend

        return PybulletBackend(world, robot, dt, **options)
    raise ValueError(f"unknown physics backend '{name}' (known: {', '.join(BACKENDS)})")

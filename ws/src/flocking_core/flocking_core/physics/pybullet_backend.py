"""The ``pybullet`` backend: robots as rigid cylinders in Bullet, driven by wheel speeds.

Model (see docs/FIDELITY.md for the study that checks it against the batch backend):

- One Bullet physics client per backend instance, in DIRECT mode (no GUI, several instances coexist).
- No gravity and no floor: the world is planar. Each robot is a dynamic rigid cylinder (the model's
  radius, ``height`` m tall, the model's mass) whose base velocity is set from the differential-drive
  equations ``v = (l + r) / 2``, ``w = (r - l) / wheel_base`` at every physics substep, along the
  heading at the middle of that substep. Bullet then resolves the contacts: the contact impulses of
  the substep change the velocity that is integrated, so a robot slides along a wall (frictionless
  contacts by default, ``contact_friction`` otherwise) and a robot that drives into a working one
  pushes it (equal masses: both move at about half the speed, as in the batch core).
- Planar constraint: linear z and angular x/y velocity are zeroed every substep; after each cycle any
  drift of z, roll or pitch (from slightly non-horizontal contact normals) is removed by resetting
  the pose to (x, y, z0, yaw).
- Walls are static boxes outside the arena edges (their inner faces on x = 0, y = 0, x = L, y = L),
  cylinders are static cylinders, barrier segments static oriented boxes; all taller than a robot.
- A failed robot gets mass 0 (a static body in Bullet): it does not move, however hard it is pushed,
  and is still an obstacle. Releasing it restores its mass.
- IR: one ``rayTestBatch`` per cycle, a ray per robot and sensor from the robot's rim (at mid height)
  along the sensor direction, ``ir_cast_range`` long (default ``ir_max_range``); a hit on the casting
  robot itself is ignored; distance from the rim clamped to [ir_min_range, ir_max_range],
  ``ir_max_range`` when nothing is hit. Robots with no obstacle or robot within reach cast no rays.
  The LD law only reacts to readings below ``ir_trigger``, so ``ir_cast_range=robot.ir_trigger``
  (what the batch engine casts) changes no control decision and is much cheaper (a Bullet ray
  that hits a cylinder costs ~10 us).
- ``physics_hz`` substeps per second (default 240: 24 substeps per 0.1 s cycle). Results are
  deterministic: ``reset`` rebuilds the whole Bullet world, so a trial never sees the contact cache
  of an earlier one, and the ray test runs single-threaded.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p

from flocking_core.world.geometry import build_proximity_grid, grid_mask, segments_to_boxes
from flocking_core.world.layout import RobotModel, World

ROBOT_HEIGHT = 0.10  # m
OBSTACLE_HEIGHT = 0.30  # m: walls, cylinders and barriers (taller than a robot)
WALL_THICKNESS = 0.20  # m
PLANAR_TOLERANCE = 1e-6  # m or (quaternion x/y components): drift beyond this is reset


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


class PybulletBackend:
    """Embodied physics in Bullet: rigid cylinders, Bullet contacts, Bullet ray casts for IR."""

    name = "pybullet"

    def __init__(self, world: World, robot: RobotModel, dt: float, *, physics_hz: float = 240.0,
                 contact_friction: float = 0.0, height: float = ROBOT_HEIGHT, solver_iterations: int = 50,
                 ir_cast_range: float | None = None) -> None:
        if not (math.isfinite(physics_hz) and physics_hz > 0.0):
            raise ValueError(f"physics_hz must be positive, got {physics_hz!r}")
        if not (math.isfinite(contact_friction) and contact_friction >= 0.0):
            raise ValueError(f"contact_friction must be >= 0, got {contact_friction!r}")
        self.world = world
        self.robot = robot
        self.dt = float(dt)
        self.n = world.robots
        self.substeps = max(1, int(round(self.dt * physics_hz)))
        self.h = self.dt / self.substeps
        self.contact_friction = float(contact_friction)
        self.height = float(height)
        self.solver_iterations = int(solver_iterations)
        self._z = 0.5 * self.height
        self._boxes = segments_to_boxes(world.segments)
        cast = robot.ir_max_range if ir_cast_range is None else float(ir_cast_range)
        if not (math.isfinite(cast) and 0.0 < cast <= robot.ir_max_range):
            raise ValueError(f"ir_cast_range must be in (0, {robot.ir_max_range}], got {ir_cast_range!r}")
        self.ir_cast_range = cast
        # Culling only (which robots cast rays at all): static obstacles near each grid cell.
        self._ir_grid = build_proximity_grid(world.arena_side, world.cylinders, self._boxes, robot.radius + cast)
        angles = robot.ir_angle_array()
        self._ir_cos = np.cos(angles)
        self._ir_sin = np.sin(angles)
        self._poses = np.zeros((self.n, 3))
        self._failed = np.zeros(self.n, dtype=np.bool_)
        self._ir_cache: np.ndarray | None = None
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise RuntimeError("cannot start a pybullet physics client")
        self._bodies: list[int] = []
        self._build(self._poses)

    # -- world construction -------------------------------------------------------------------

    def _build(self, poses: np.ndarray) -> None:
        c = self._client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, 0.0, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=self.h, numSubSteps=0, numSolverIterations=self.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        side = self.world.arena_side
        half_h = 0.5 * OBSTACLE_HEIGHT
        t = 0.5 * WALL_THICKNESS
        statics = []
        wall = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.5 * side + WALL_THICKNESS, t, half_h],
                                      physicsClientId=c)
        for x, y, yaw in ((0.5 * side, -t, 0.0), (0.5 * side, side + t, 0.0),
                          (-t, 0.5 * side, 0.5 * math.pi), (side + t, 0.5 * side, 0.5 * math.pi)):
            statics.append((wall, (x, y, half_h), yaw))
        for x, y, radius in self.world.cylinders:
            shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=float(radius), height=OBSTACLE_HEIGHT,
                                           physicsClientId=c)
            statics.append((shape, (float(x), float(y), half_h), 0.0))
        for cx, cy, ux, uy, half_len, half_thick in self._boxes:
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[float(half_len), float(half_thick), half_h],
                                           physicsClientId=c)
            statics.append((shape, (float(cx), float(cy), half_h), math.atan2(uy, ux)))
        for shape, position, yaw in statics:
            body = p.createMultiBody(0.0, shape, -1, position, _yaw_quaternion(yaw), useMaximalCoordinates=True,
                                     physicsClientId=c)
            p.changeDynamics(body, -1, lateralFriction=self.contact_friction, restitution=0.0, physicsClientId=c)
        robot_shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=self.robot.radius, height=self.height,
                                             physicsClientId=c)
        self._bodies = []
        for i in range(self.n):
            position = (float(poses[i, 0]), float(poses[i, 1]), self._z)
            body = p.createMultiBody(self.robot.mass, robot_shape, -1, position, _yaw_quaternion(float(poses[i, 2])),
                                     useMaximalCoordinates=True, physicsClientId=c)
            p.changeDynamics(body, -1, lateralFriction=self.contact_friction, spinningFriction=0.0, rollingFriction=0.0,
                             restitution=0.0, linearDamping=0.0, angularDamping=0.0,
                             activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=c)
            self._bodies.append(body)
        self._body_index = {body: i for i, body in enumerate(self._bodies)}
        self._poses[:] = poses
        self._ir_cache = None

    # -- the backend interface ----------------------------------------------------------------

    def reset(self, poses: np.ndarray) -> None:
        """Rebuild the Bullet world with the robots at poses (n, 3); every failure cleared."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.n, 3):
            raise ValueError(f"poses must have shape ({self.n}, 3), got {poses.shape}")
        self._failed[:] = False
        self._build(poses)

    def set_failed(self, robot: int, failed: bool = True) -> None:
        """Freeze (mass 0) or release one robot."""
        if not 0 <= robot < self.n:
            raise IndexError(f"robot {robot} does not exist (robots 0..{self.n - 1})")
        if bool(self._failed[robot]) == bool(failed):
            return
        self._failed[robot] = failed
        body = self._bodies[robot]
        p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=self._client)
        p.changeDynamics(body, -1, mass=0.0 if failed else self.robot.mass, physicsClientId=self._client)

    def step(self, wheels: np.ndarray) -> None:
        """Advance one sensory cycle with wheel speeds (n, 2) in m/s, in ``substeps`` Bullet steps."""
        wheels = np.asarray(wheels, dtype=np.float64)
        if wheels.shape != (self.n, 2):
            raise ValueError(f"wheels must have shape ({self.n}, 2), got {wheels.shape}")
        c = self._client
        v = 0.5 * (wheels[:, 0] + wheels[:, 1])
        w = (wheels[:, 1] - wheels[:, 0]) / self.robot.wheel_base
        v[self._failed] = 0.0
        w[self._failed] = 0.0
        # Heading along the cycle: the yaw at the start of the cycle advanced at the commanded rate
        # (frictionless contacts exert no torque about a cylinder's axis; the pose is read back after
        # the cycle). Velocity along the heading at the middle of each substep.
        t_mid = (np.arange(self.substeps) + 0.5) * self.h
        heading = self._poses[:, 2][None, :] + w[None, :] * t_mid[:, None]
        linear = np.stack([v * np.cos(heading), v * np.sin(heading), np.zeros_like(heading)], axis=2)
        moving = [i for i in range(self.n) if not self._failed[i]]
        bodies = [self._bodies[i] for i in moving]
        angular = [(0.0, 0.0, float(w[i])) for i in moving]
        linear = linear[:, moving].tolist()
        reset_velocity = p.resetBaseVelocity
        step_simulation = p.stepSimulation
        for k in range(self.substeps):
            for body, lin, ang in zip(bodies, linear[k], angular):
                reset_velocity(body, lin, ang, physicsClientId=c)
            step_simulation(physicsClientId=c)
        self._read_poses(correct=True)
        self._ir_cache = None

    def poses(self) -> np.ndarray:
        """Return the poses (n, 3) = (x, y, heading)."""
        return self._poses.copy()

    def ir_readings(self) -> np.ndarray:
        """Return the IR readings (n, sensors), m from each robot's rim (one ray batch per cycle)."""
        if self._ir_cache is not None:
            return self._ir_cache.copy()
        r = self.robot
        cast = self.ir_cast_range
        n_sensors = len(self._ir_cos)
        out = np.full((self.n, n_sensors), r.ir_max_range)
        px = self._poses[:, 0]
        py = self._poses[:, 1]
        # Cast only for robots that have a static obstacle or another robot within reach of a ray.
        d2 = (px[:, None] - px[None, :]) ** 2 + (py[:, None] - py[None, :]) ** 2
        np.fill_diagonal(d2, np.inf)
        near_robot = d2.min(axis=1) < (2.0 * r.radius + cast) ** 2
        casting = [i for i in range(self.n) if near_robot[i] or grid_mask(self._ir_grid, px[i], py[i]) != 0]
        if not casting:
            return out
        rows = np.asarray(casting)
        heading = self._poses[rows, 2]
        cos_h = np.cos(heading)[:, None]
        sin_h = np.sin(heading)[:, None]
        dx = cos_h * self._ir_cos[None, :] - sin_h * self._ir_sin[None, :]
        dy = sin_h * self._ir_cos[None, :] + cos_h * self._ir_sin[None, :]
        ox = px[rows, None] + r.radius * dx
        oy = py[rows, None] + r.radius * dy
        z = np.full(ox.size, self._z)
        starts = np.stack([ox.ravel(), oy.ravel(), z], axis=1)
        ends = np.stack([(ox + cast * dx).ravel(), (oy + cast * dy).ravel(), z], axis=1)
        hits = p.rayTestBatch(starts.tolist(), ends.tolist(), numThreads=1, physicsClientId=self._client)
        for index, hit in enumerate(hits):
            body = hit[0]
            if body < 0:
                continue
            i = casting[index // n_sensors]
            if self._body_index.get(body) == i:
                continue  # the casting robot's own rim
            out[i, index % n_sensors] = min(max(hit[2] * cast, r.ir_min_range), r.ir_max_range)
        self._ir_cache = out
        return out.copy()

    def close(self) -> None:
        """Disconnect the Bullet client (also done when the backend is garbage-collected)."""
        if self._client is not None and self._client >= 0:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:
                pass
            self._client = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    # -- helpers ------------------------------------------------------------------------------

    def _read_poses(self, correct: bool) -> None:
        c = self._client
        for i, body in enumerate(self._bodies):
            (x, y, z), (qx, qy, qz, qw) = p.getBasePositionAndOrientation(body, physicsClientId=c)
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            self._poses[i] = (x, y, yaw)
            if correct and not self._failed[i] and (abs(z - self._z) > PLANAR_TOLERANCE or abs(qx) > PLANAR_TOLERANCE
                                                     or abs(qy) > PLANAR_TOLERANCE):
                p.resetBasePositionAndOrientation(body, (x, y, self._z), _yaw_quaternion(yaw), physicsClientId=c)

"""A synthetic overhead camera: renders robots' top markers from ground-truth poses, as a lab camera sees them.

Frames: poses are world REP-103 (x, y m; heading rad CCW from world x); the image is BGR uint8
(H, W, 3), pixel (u, v) = (column, row). The scene is a dark floor (obstacles mid-grey) under uneven
lighting; each robot is a dark disc (its body) carrying a marker in the plane ``marker_height`` m:

* ``position``: a bright disc of ``marker_radius`` with a dark ring around a smaller bright heading
  dot, ``heading_dot_offset`` m ahead of the centre (so the dot is a separate bright blob inside the
  body blob); identical for all robots.
* ``aruco``: robot k carries ArUco id k of ``aruco_dictionary``, ``aruco_side`` m wide (black border
  included), on a white square one cell wider each side; the tag's "up" is the robot's forward.

Then perspective and lens distortion (every pixel is mapped to the world exactly through the camera
model), motion blur along the velocity over ``exposure_s``, an occluder, sensor noise, and dropped
frames. Everything is deterministic given ``seed`` and the frame index.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from flocking_core.checks import ModelError
from flocking_core.ld.robot import RobotModel
from flocking_core.rng import uniform
from flocking_core.vision.camera import CameraModel
from flocking_core.vision.effects import NoiseBank, floor_levels, lighting_gain, plane_map, rect_polygon
from flocking_core.world.layout import World

MARKER_MODES = ("position", "aruco")
STREAM_DROP = 901  # flocking_core.rng stream of the dropped-frame draws
TEXELS_PER_CELL = 8
MAX_BLUR_SAMPLES = 9


@dataclass(frozen=True)
class Occlusion:
    """An opaque object (an arm, a cable) over the world rectangle (x_min, y_min, x_max, y_max) m.

    It hangs ``height`` m above the floor and is present for frame times in [start_s, end_s) s.
    """

    rect: tuple[float, float, float, float]
    start_s: float = 0.0
    end_s: float = math.inf
    height: float = 0.5
    level: int = 90


@dataclass
class RenderConfig:
    """How the synthetic camera draws a frame; lengths in m, levels in grey levels (0..255), times in s."""

    marker_mode: str = "position"
    marker_radius: float = 0.10
    heading_dot_radius: float = 0.022
    heading_dot_offset: float = 0.045
    heading_dot_gap: float = 0.018
    aruco_dictionary: str = "DICT_4X4_50"
    aruco_side: float = 0.16
    marker_height: float = 0.0
    floor_level: float = 40.0
    outside_level: float = 60.0
    obstacle_level: float = 80.0
    robot_level: float = 25.0
    marker_level: float = 235.0
    lighting: float = 0.35
    noise_sigma: float = 3.0
    motion_blur: bool = True
    exposure_s: float = 0.02
    drop_probability: float = 0.0
    occlusion: Occlusion | None = None
    fps: float = 30.0
    hide_failed: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        """Check the values; ModelError naming the field."""
        if self.marker_mode not in MARKER_MODES:
            raise ModelError(f"render config: marker_mode: expected one of {MARKER_MODES}, got {self.marker_mode!r}")
        if not hasattr(cv2.aruco, self.aruco_dictionary):
            raise ModelError(f"render config: aruco_dictionary: unknown OpenCV dictionary {self.aruco_dictionary!r}")
        checks = {"marker_radius": (self.marker_radius, 0.01, 1.0), "aruco_side": (self.aruco_side, 0.01, 1.0),
                  "heading_dot_radius": (self.heading_dot_radius, 0.0, self.marker_radius),
                  "lighting": (self.lighting, 0.0, 0.95), "noise_sigma": (self.noise_sigma, 0.0, 100.0),
                  "exposure_s": (self.exposure_s, 0.0, 1.0), "drop_probability": (self.drop_probability, 0.0, 1.0),
                  "fps": (self.fps, 0.1, 1000.0), "marker_height": (self.marker_height, 0.0, 2.0)}
        for name, (value, low, high) in checks.items():
            if not (math.isfinite(value) and low <= value <= high):
                raise ModelError(f"render config: {name}: {value} is outside [{low}, {high}]")


def _soft(inside: np.ndarray, px: float) -> np.ndarray:
    """Return the pixel coverage (0..1) of a shape from the signed distance ``inside`` (m, > 0 inside)."""
    return np.clip(inside * (1.0 / px) + 0.5, 0.0, 1.0)


class _Layers:
    """Premultiplied grey colour and coverage of a robot, painted layer over layer."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        """Start transparent."""
        self.colour: np.ndarray = np.zeros(shape, dtype=np.float32)
        self.alpha: np.ndarray = np.zeros(shape, dtype=np.float32)

    def paint(self, coverage: np.ndarray, level: float) -> None:
        """Paint ``level`` over what is there with ``coverage`` (0..1)."""
        keep = 1.0 - coverage
        self.colour = self.colour * keep + coverage * level
        self.alpha = self.alpha * keep + coverage


class Renderer:
    """Render frames of ``world`` as seen by ``camera``; the static background is computed once."""

    def __init__(self, world: World, robot: RobotModel, camera: CameraModel, config: RenderConfig | None = None):
        """Precompute the pixel -> world map, the lit background, the noise bank and the tag textures."""
        self.world, self.robot, self.camera = world, robot, camera
        self.config = config = config or RenderConfig()
        fx, fy = plane_map(camera, 0.0)
        self._gain = lighting_gain(camera.width, camera.height, config.lighting)
        levels = floor_levels(world, fx, fy, config.floor_level, config.outside_level, config.obstacle_level)
        grey = np.clip(np.rint(levels * self._gain), 0, 255).astype(np.uint8)
        self._background = np.ascontiguousarray(np.repeat(grey[:, :, None], 3, axis=2))
        self._mx, self._my = (fx, fy) if config.marker_height == 0.0 else plane_map(camera, config.marker_height)
        self._noise = NoiseBank(camera.width, camera.height, config.noise_sigma, config.seed) \
            if config.noise_sigma > 0 else None
        quiet = 0.5 * config.aruco_side * (1.0 + 2.0 / 6.0) * math.sqrt(2.0)
        self._extent = max(robot.radius, quiet if config.marker_mode == "aruco" else config.marker_radius)
        self._occluder = None if config.occlusion is None else \
            rect_polygon(camera, config.occlusion.rect, config.occlusion.height)
        self._dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, config.aruco_dictionary))
        self._tags: dict[int, np.ndarray] = {}

    def metres_per_pixel(self, u: float, v: float) -> float:
        """Return the size (m) on the marker plane of the pixel nearest (u, v)."""
        c = int(min(max(round(u), 0), self.camera.width - 2))
        r = int(min(max(round(v), 0), self.camera.height - 2))
        return float(max(math.hypot(self._mx[r, c + 1] - self._mx[r, c], self._my[r, c + 1] - self._my[r, c]), 1e-6))

    def render(self, poses: np.ndarray, velocities: np.ndarray | None = None, frame: int = 0,
               failed: np.ndarray | None = None) -> np.ndarray | None:
        """Render one frame: BGR uint8 (H, W, 3), or None when the frame is dropped.

        ``poses`` (n, 3) world (x, y, heading); ``velocities`` (n, 3) (vx, vy m/s, omega rad/s) for motion
        blur; ``frame`` the camera frame index (time = frame / fps); ``failed`` (n,) robots not drawn when
        ``hide_failed`` (otherwise a failed robot stays visible where it stopped, as in a lab).
        """
        cfg = self.config
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"render: poses must have shape (n, 3), got {poses.shape}")
        if velocities is not None and np.shape(velocities) != poses.shape:
            raise ValueError(f"render: velocities must have shape {poses.shape}, got {np.shape(velocities)}")
        if cfg.marker_mode == "aruco" and len(poses) > len(self._dictionary.bytesList):
            raise ValueError(f"render: {len(poses)} robots but {cfg.aruco_dictionary} has only "
                             f"{len(self._dictionary.bytesList)} ids")
        if cfg.drop_probability > 0.0 and uniform(cfg.seed, STREAM_DROP, frame) < cfg.drop_probability:
            return None
        image = self._background.copy()
        for k in range(len(poses)):
            if failed is not None and cfg.hide_failed and bool(failed[k]):
                continue
            self._draw_robot(image, k, poses[k], None if velocities is None else np.asarray(velocities[k], float))
        occ = cfg.occlusion
        if occ is not None and self._occluder is not None and occ.start_s <= frame / cfg.fps < occ.end_s:
            cv2.fillPoly(image, [self._occluder], (occ.level, occ.level, occ.level))
        if self._noise is not None:
            self._noise.apply(image, frame)
        return image

    def _sub_poses(self, pose: np.ndarray, velocity: np.ndarray | None, px: float) -> np.ndarray:
        """Return the poses (m, 3) over the exposure whose mean image is the motion-blurred robot."""
        cfg = self.config
        if velocity is None or not cfg.motion_blur or cfg.exposure_s == 0.0:
            return pose[None, :]
        travel = (math.hypot(velocity[0], velocity[1]) + abs(velocity[2]) * self._extent) * cfg.exposure_s / px
        count = int(min(max(math.ceil(travel / 0.5) + 1, 1), MAX_BLUR_SAMPLES))
        if count == 1:
            return pose[None, :]
        t = np.linspace(-0.5 * cfg.exposure_s, 0.5 * cfg.exposure_s, count)
        return np.asarray(pose[None, :] + t[:, None] * velocity[None, :])

    def _draw_robot(self, image: np.ndarray, k: int, pose: np.ndarray, velocity: np.ndarray | None) -> None:
        """Composite robot ``k`` (motion blurred) into ``image`` in place."""
        cam = self.camera
        centre = cam.project(np.array([[pose[0], pose[1], self.config.marker_height]]))[0]
        px = self.metres_per_pixel(centre[0], centre[1])
        subs = self._sub_poses(pose, velocity, px)
        reach = self._extent + float(np.max(np.hypot(subs[:, 0] - pose[0], subs[:, 1] - pose[1])))
        half = reach / px * 1.3 + 3.0
        c0, c1 = max(int(centre[0] - half), 0), min(int(centre[0] + half) + 1, cam.width)
        r0, r1 = max(int(centre[1] - half), 0), min(int(centre[1] + half) + 1, cam.height)
        if c0 >= c1 or r0 >= r1:
            return
        X, Y = self._mx[r0:r1, c0:c1], self._my[r0:r1, c0:c1]
        colour = np.zeros(X.shape, dtype=np.float32)
        alpha = np.zeros(X.shape, dtype=np.float32)
        for sub in subs:
            layers = self._robot_layers(k, X, Y, sub, px)
            colour += layers.colour
            alpha += layers.alpha
        colour *= 1.0 / len(subs)
        alpha *= 1.0 / len(subs)
        roi = image[r0:r1, c0:c1]
        lit = (colour * self._gain[r0:r1, c0:c1])[:, :, None]
        roi[...] = np.clip(np.rint(roi * (1.0 - alpha)[:, :, None] + lit), 0, 255).astype(np.uint8)

    def _robot_layers(self, k: int, X: np.ndarray, Y: np.ndarray, pose: np.ndarray, px: float) -> _Layers:
        """Return robot ``k`` at ``pose`` over the world points (X, Y) (m) of a region of pixels ``px`` m wide."""
        cfg = self.config
        dx, dy = X - np.float32(pose[0]), Y - np.float32(pose[1])
        c, s = np.float32(math.cos(pose[2])), np.float32(math.sin(pose[2]))
        lx, ly = c * dx + s * dy, c * dy - s * dx  # robot frame: x forward, y left
        dist = np.hypot(lx, ly)
        layers = _Layers(X.shape)
        layers.paint(_soft(self.robot.radius - dist, px), cfg.robot_level)
        if cfg.marker_mode == "position":
            layers.paint(_soft(cfg.marker_radius - dist, px), cfg.marker_level)
            dot = np.hypot(lx - cfg.heading_dot_offset, ly)
            layers.paint(_soft(cfg.heading_dot_radius + cfg.heading_dot_gap - dot, px), cfg.robot_level)
            layers.paint(_soft(cfg.heading_dot_radius - dot, px), cfg.marker_level)
            return layers
        side = cfg.aruco_side
        quiet = 0.5 * side * (1.0 + 2.0 / 6.0)
        layers.paint(_soft(quiet - np.maximum(np.abs(lx), np.abs(ly)), px), cfg.marker_level)
        texture = self._tag(k, px)
        n = texture.shape[0]
        col = ((0.5 * side - ly) * (n / side) - 0.5).astype(np.float32)  # tag right = robot's right (-y)
        row = ((0.5 * side - lx) * (n / side) - 0.5).astype(np.float32)  # tag up = robot forward (+x)
        white = cv2.remap(texture, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
        layers.paint(1.0 - white, cfg.robot_level)
        return layers

    def _tag(self, marker_id: int, px: float) -> np.ndarray:
        """Return the ArUco tag ``marker_id`` as a float32 texture (1 = white), pre-blurred to the pixel size."""
        if marker_id not in self._tags:
            side_texels = 6 * TEXELS_PER_CELL
            tag = cv2.aruco.generateImageMarker(self._dictionary, marker_id, side_texels, borderBits=1)
            texture = tag.astype(np.float32) / 255.0
            box = max(int(round(side_texels * px / self.config.aruco_side)), 1)
            self._tags[marker_id] = cv2.blur(texture, (box, box), borderType=cv2.BORDER_REPLICATE) \
                if box > 1 else texture
        return self._tags[marker_id]

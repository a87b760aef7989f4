"""A synthetic overhead camera: renders robots' top markers from ground-truth poses, as a lab camera sees them.

Frames: poses are world REP-103 (x, y m; heading rad CCW from world x); the image is BGR uint8
(H, W, 3), pixel (u, v) = (column, row). The scene is a dark floor (obstacles mid-grey), maybe tiled
and scuffed, under uneven light (gradient, lamps, slow changes, dim); each robot is a dark disc (its
body) carrying, in the plane ``marker_height`` m, the marker of ``geometry`` (``vision.markers``, the
one statement of the markers' sizes): a bright disc with a heading dot in a dark ring (``position``)
or ArUco id k on robot k. Then perspective and lens distortion (every pixel mapped to the world
exactly through the camera model), motion blur over ``exposure_s``, an occluder (an arm may sweep
across), defocus, sensor noise (grey, or a Bayer mosaic with shot noise), JPEG and dropped frames.
Everything is deterministic given ``seed`` and the frame index.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from flocking_core.checks import ModelError
from flocking_core.ld.robot import RobotModel
from flocking_core.rng import uniform
from flocking_core.vision import effects
from flocking_core.vision.camera import CameraModel
from flocking_core.vision.markers import MarkerGeometry
from flocking_core.world.layout import World

MARKER_MODES = ("position", "aruco")
STREAM_DROP = 901  # flocking_core.rng stream of the dropped-frame draws
TEXELS_PER_CELL = 8
MAX_BLUR_SAMPLES = 9


@dataclass(frozen=True)
class Occlusion:
    """An opaque object (an arm, a cable) over the world rectangle (x_min, y_min, x_max, y_max) m.

    It hangs ``height`` m above the floor and is present for frame times in [start_s, end_s) s, moving
    at ``velocity`` (vx, vy) m/s from where it is at ``start_s`` (an arm sweeping across).
    """

    rect: tuple[float, float, float, float]
    start_s: float = 0.0
    end_s: float = math.inf
    height: float = 0.5
    level: int = 90
    velocity: tuple[float, float] = (0.0, 0.0)

    def at(self, t: float) -> tuple[float, float, float, float]:
        """Return the rectangle (m) at frame time ``t`` (s)."""
        dx, dy = self.velocity[0] * (t - self.start_s), self.velocity[1] * (t - self.start_s)
        x0, y0, x1, y1 = self.rect
        return (x0 + dx, y0 + dy, x1 + dx, y1 + dy)


@dataclass
class RenderConfig:
    """How the synthetic camera draws a frame; lengths in m, levels in grey levels (0..255), times in s.

    ``light`` scales every level (0.35: a dim lab, markers about 80, floor 14); ``lighting`` is the
    gradient, ``light_spots`` lamps add up to ``spot_gain``; ``light_change``: the frame's light swells
    over ``light_period_s``. Floor: ``tile_m`` (0: plain), ``grout_level``, ``tile_jitter``, ``scuffs``,
    ``scuff_level`` (fractions of the floor level). ``defocus_px``: Gaussian blur (px); ``bayer``: a
    mosaic with ``shot_noise`` (variance per grey level) and ``noise_sigma``; ``jpeg_quality`` 0 = none.
    """

    marker_mode: str = "position"
    geometry: MarkerGeometry = field(default_factory=MarkerGeometry)
    marker_height: float = 0.0
    floor_level: float = 40.0
    outside_level: float = 60.0
    obstacle_level: float = 80.0
    robot_level: float = 25.0
    marker_level: float = 235.0
    lighting: float = 0.35
    light: float = 1.0
    light_spots: int = 0
    spot_gain: float = 0.0
    light_change: float = 0.0
    light_period_s: float = 6.0
    tile_m: float = 0.0
    grout_level: float = 0.0
    tile_jitter: float = 0.0
    scuffs: int = 0
    scuff_level: float = 0.0
    defocus_px: float = 0.0
    bayer: bool = False
    shot_noise: float = 0.0
    jpeg_quality: int = 0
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
        if not hasattr(cv2.aruco, self.geometry.aruco_dictionary):
            raise ModelError(f"render config: geometry.aruco_dictionary: unknown OpenCV dictionary "
                             f"{self.geometry.aruco_dictionary!r}")
        checks = {"lighting": (self.lighting, 0.0, 0.95), "noise_sigma": (self.noise_sigma, 0.0, 100.0),
                  "light": (self.light, 0.01, 4.0), "light_spots": (self.light_spots, 0, 20),
                  "spot_gain": (self.spot_gain, 0.0, 10.0), "light_change": (self.light_change, 0.0, 0.9),
                  "light_period_s": (self.light_period_s, 0.1, 1e4), "tile_m": (self.tile_m, 0.0, 5.0),
                  "grout_level": (self.grout_level, -1.0, 3.0), "tile_jitter": (self.tile_jitter, 0.0, 0.9),
                  "scuffs": (self.scuffs, 0, 1000), "scuff_level": (self.scuff_level, 0.0, 3.0),
                  "defocus_px": (self.defocus_px, 0.0, 20.0), "shot_noise": (self.shot_noise, 0.0, 10.0),
                  "jpeg_quality": (self.jpeg_quality, 0, 100),
                  "exposure_s": (self.exposure_s, 0.0, 1.0), "drop_probability": (self.drop_probability, 0.0, 1.0),
                  "fps": (self.fps, 0.1, 1000.0), "marker_height": (self.marker_height, 0.0, 2.0)}
        for name, (value, low, high) in checks.items():
            if isinstance(value, bool) or not (math.isfinite(value) and low <= value <= high):
                raise ModelError(f"render config: {name}: {value} is outside [{low}, {high}]")
            if isinstance(low, int) and isinstance(high, int) and not isinstance(value, int):
                raise ModelError(f"render config: {name}: expected an integer, got {value!r}")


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
        fx, fy = effects.plane_map(camera, 0.0)
        self._gain = config.light * effects.lighting_gain(camera.width, camera.height, config.lighting,
                                                          config.light_spots, config.spot_gain, config.seed)
        levels = effects.floor_levels(world, fx, fy, config.floor_level, config.outside_level, config.obstacle_level)
        if config.tile_m > 0.0 or config.scuffs > 0:
            levels *= effects.floor_texture(fx, fy, config.tile_m, config.grout_level, config.tile_jitter,
                                            config.scuffs, config.scuff_level, config.seed)
        grey = np.clip(np.rint(levels * self._gain), 0, 255).astype(np.uint8)
        self._background = np.ascontiguousarray(np.repeat(grey[:, :, None], 3, axis=2))
        z = config.marker_height
        self._mx, self._my = (fx, fy) if z == 0.0 else effects.plane_map(camera, z)
        self._noise = effects.NoiseBank(camera.width, camera.height, config.noise_sigma, config.seed) \
            if config.noise_sigma > 0 and not config.bayer else None
        geometry = config.geometry
        quiet = 0.5 * geometry.aruco_quiet_side * math.sqrt(2.0)
        self._extent = max(robot.radius, quiet if config.marker_mode == "aruco" else geometry.disc_radius)
        self._dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, geometry.aruco_dictionary))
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
            raise ValueError(f"render: {len(poses)} robots but {cfg.geometry.aruco_dictionary} has only "
                             f"{len(self._dictionary.bytesList)} ids")
        if cfg.drop_probability > 0.0 and uniform(cfg.seed, STREAM_DROP, frame) < cfg.drop_probability:
            return None
        image = self._background.copy()
        for k in range(len(poses)):
            if failed is not None and cfg.hide_failed and bool(failed[k]):
                continue
            self._draw_robot(image, k, poses[k], None if velocities is None else np.asarray(velocities[k], float))
        occluder = self.occluder(frame)
        if occluder is not None and cfg.occlusion is not None:
            level = float(np.clip(cfg.occlusion.level * cfg.light, 0, 255))
            cv2.fillPoly(image, [occluder], (level, level, level))
        return self._sensor(image, frame)

    def occluder(self, frame: int) -> np.ndarray | None:
        """Return the occluder's image polygon (int32 (M, 2) px) at ``frame``, or None when there is none."""
        occ, t = self.config.occlusion, frame / self.config.fps
        if occ is None or not occ.start_s <= t < occ.end_s:
            return None
        return effects.rect_polygon(self.camera, occ.at(t), occ.height)

    def _sensor(self, image: np.ndarray, frame: int) -> np.ndarray:
        """Apply the frame's light change, defocus, sensor noise and JPEG to ``image``; return the frame."""
        cfg = self.config
        factor = effects.light_factor(frame, cfg.fps, cfg.light_change, cfg.light_period_s)
        if factor != 1.0:
            image = cv2.convertScaleAbs(image, alpha=factor)
        if cfg.defocus_px > 0.0:
            image = cv2.GaussianBlur(image, (0, 0), cfg.defocus_px)
        if cfg.bayer:
            image = effects.bayer_sensor(image, cfg.noise_sigma, cfg.shot_noise, cfg.seed, frame)
        elif self._noise is not None:
            self._noise.apply(image, frame)
        return effects.jpeg(image, cfg.jpeg_quality) if cfg.jpeg_quality > 0 else image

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
        geo = cfg.geometry
        if cfg.marker_mode == "position":
            layers.paint(_soft(geo.disc_radius - dist, px), cfg.marker_level)
            dot = np.hypot(lx - geo.dot_offset, ly)
            layers.paint(_soft(geo.dot_radius + geo.dot_gap - dot, px), cfg.robot_level)
            layers.paint(_soft(geo.dot_radius - dot, px), cfg.marker_level)
            return layers
        side = geo.aruco_side
        quiet = 0.5 * geo.aruco_quiet_side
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
            box = max(int(round(side_texels * px / self.config.geometry.aruco_side)), 1)
            self._tags[marker_id] = cv2.blur(texture, (box, box), borderType=cv2.BORDER_REPLICATE) \
                if box > 1 else texture
        return self._tags[marker_id]

"""The Foxglove view: a foxglove-sdk WebSocket server with the lab's scene, TF, camera and trial channels.

Channels (Foxglove app: open connection ``ws://HOST:PORT``; every scene is in frame ``world``, m):

| topic | schema | what |
| --- | --- | --- |
| ``/lab/arena`` | foxglove.SceneUpdate | outline, A, B, cylinders, walls (re-sent every ``ARENA_PERIOD`` s) |
| ``/lab/robots`` | foxglove.SceneUpdate | entity ``robot_<k>``: disc, X if failed, label |
| ``/tf`` | foxglove.FrameTransforms | ``world`` -> ``robot_<k>/base_link`` of every seen robot |
| ``/lab/camera`` | foxglove.CompressedImage | the tracker's annotated image, JPEG |
| ``/trial/status`` | JSON | sim_time (s), robots_in_goal, failures, working, running |
| ``/tracker/tracks`` | JSON | the tracker's tracks document as received |

The server has its own ``foxglove.Context``, so several views (or tests) in one process do not mix.
"""
from __future__ import annotations

from typing import Any

import foxglove
from foxglove.channels import CompressedImageChannel, FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CompressedImage,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from .layout import (
    AREA_COLOURS,
    LINE_WIDTH,
    OBSTACLE_COLOUR,
    OBSTACLE_HEIGHT,
    OUTLINE_COLOUR,
    ROBOT_HEIGHT,
    Arena,
    Box,
    cross_points,
)
from .state import LabState, heading_quaternion, robot_frame

FRAME = "world"
ARENA_PERIOD = 1.0  # s: the arena scene is re-sent this often, for clients that connect later
TEXT_SIZE = 0.15  # m


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _colour(rgba: tuple[float, float, float, float]) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> Pose:
    qx, qy, qz, qw = heading_quaternion(yaw)
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def _cube(box: Box, height: float, rgba: tuple[float, float, float, float]) -> CubePrimitive:
    return CubePrimitive(pose=_pose(box.x, box.y, 0.5 * height, box.yaw),
                         size=Vector3(x=box.length, y=box.width, z=height), color=_colour(rgba))


def arena_scene(arena: Arena, ns: int) -> SceneUpdate:
    """Return the static scene of ``arena`` as one entity ``arena``, stamped ``ns`` (ns)."""
    outline = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose(0.0, 0.0, 0.0), thickness=LINE_WIDTH,
                            points=[Point3(x=x, y=y, z=0.0) for x, y in arena.outline], color=_colour(OUTLINE_COLOUR))
    cubes = [_cube(arena.areas[which], 0.005, AREA_COLOURS[which]) for which in ("start", "goal")]
    cubes += [_cube(wall, wall.height, OBSTACLE_COLOUR) for wall in arena.walls]
    cylinders = [CylinderPrimitive(pose=_pose(x, y, 0.5 * OBSTACLE_HEIGHT),
                                   size=Vector3(x=2 * r, y=2 * r, z=OBSTACLE_HEIGHT), bottom_scale=1.0, top_scale=1.0,
                                   color=_colour(OBSTACLE_COLOUR)) for x, y, r in arena.cylinders]
    entity = SceneEntity(timestamp=_stamp(ns), frame_id=FRAME, id="arena", lines=[outline], cubes=cubes,
                         cylinders=cylinders)
    return SceneUpdate(entities=[entity])


def robots_scene(state: LabState, radius: float, ns: int) -> SceneUpdate:
    """Every drawn robot as entity ``robot_<k>`` (disc of ``radius`` m, X if failed, label); others deleted."""
    entities, deletions = [], []
    drawn = set(state.drawn())
    for k in range(state.robots):
        if k not in drawn:
            deletions.append(SceneEntityDeletion(timestamp=_stamp(ns), id=f"robot_{k}"))
            continue
        x, y, heading = state.poses[k].tolist()
        disc = CylinderPrimitive(pose=_pose(x, y, 0.5 * ROBOT_HEIGHT, heading),
                                 size=Vector3(x=2 * radius, y=2 * radius, z=ROBOT_HEIGHT), bottom_scale=1.0,
                                 top_scale=1.0, color=_colour(state.colour(k)))
        lines = []
        if state.failed[k]:
            lines.append(LinePrimitive(type=LinePrimitiveLineType.LineList, pose=_pose(0.0, 0.0, 0.0),
                                       thickness=LINE_WIDTH, color=_colour((0.0, 0.0, 0.0, 1.0)),
                                       points=[Point3(x=px, y=py, z=ROBOT_HEIGHT + 0.01)
                                               for px, py in cross_points(x, y, radius)]))
        label = TextPrimitive(pose=_pose(x, y, ROBOT_HEIGHT + TEXT_SIZE), billboard=True, font_size=TEXT_SIZE,
                              color=_colour((1.0, 1.0, 1.0, 1.0)), text=state.label(k))
        entities.append(SceneEntity(timestamp=_stamp(ns), frame_id=FRAME, id=f"robot_{k}", cylinders=[disc],
                                    lines=lines, texts=[label]))
    return SceneUpdate(entities=entities, deletions=deletions)


class FoxgloveView:
    """A running foxglove-sdk WebSocket server and the view's channels; ``stop()`` closes it."""

    def __init__(self, host: str, port: int, name: str = "lab_view") -> None:
        """Start the server on ``host``:``port`` (0 = a free port); OSError naming the port if it cannot bind."""
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        except RuntimeError as error:
            raise OSError(f"cannot start the Foxglove server on {host}:{port}: {error}") from None
        self.port = int(self.server.port)
        self.arena = SceneUpdateChannel("/lab/arena", context=self.context)
        self.robots = SceneUpdateChannel("/lab/robots", context=self.context)
        self.tf = FrameTransformsChannel("/tf", context=self.context)
        self.camera = CompressedImageChannel("/lab/camera", context=self.context)
        self.status = foxglove.Channel("/trial/status", context=self.context)
        self.tracks = foxglove.Channel("/tracker/tracks", context=self.context)

    def log_transforms(self, state: LabState, seen: list[int], ns: int) -> None:
        """Log ``world`` -> ``robot_<k>/base_link`` for the robots in ``seen``, stamped ``ns`` (ns)."""
        transforms = []
        for k in seen:
            x, y, heading = state.poses[k].tolist()
            qx, qy, qz, qw = heading_quaternion(heading)
            transforms.append(FrameTransform(timestamp=_stamp(ns), parent_frame_id=FRAME, child_frame_id=robot_frame(k),
                                             translation=Vector3(x=x, y=y, z=0.0),
                                             rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
        self.tf.log(FrameTransforms(transforms=transforms), log_time=ns or None)

    def log_scene(self, arena: Arena | None, state: LabState, radius: float, ns: int) -> None:
        """Log the robots' scene and, when ``arena`` is given, the arena's."""
        if arena is not None:
            self.arena.log(arena_scene(arena, ns))
        self.robots.log(robots_scene(state, radius, ns))

    def log_jpeg(self, jpeg: bytes, ns: int, frame_id: str) -> None:
        """Log one JPEG frame of the annotated camera image, captured at ``ns`` (ns)."""
        self.camera.log(CompressedImage(timestamp=_stamp(ns), frame_id=frame_id, data=jpeg, format="jpeg"),
                        log_time=ns or None)

    def log_json(self, channel: str, doc: dict[str, Any]) -> None:
        """Log ``doc`` on the JSON channel ``status`` or ``tracks``."""
        (self.status if channel == "status" else self.tracks).log(doc)

    def camera_wanted(self) -> bool:
        """Return True while some client subscribes to the camera channel."""
        return bool(self.camera.has_sinks())

    def stop(self) -> None:
        """Stop the server (clients are disconnected); idempotent."""
        self.server.stop()

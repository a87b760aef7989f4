"""RViz markers of the lab (visualization_msgs/MarkerArray), frame ``world``, units m.

Static layer (namespaces ``arena``, ``start_area``, ``goal_area``, ``cylinders``, ``walls``): the
arena outline, A and B as flat translucent boxes, obstacles. Dynamic layer (``robots``, ``failed``,
``labels``): per robot k (marker id k) a disc of the robot's radius coloured by state, an X on a
failed robot and a text label; a robot never seen gets DELETE actions.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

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
from .state import LabState, heading_quaternion

FRAME = "world"
TEXT_HEIGHT = 0.15  # m: height of a robot's label letters
AREA_THICKNESS = 0.005  # m: drawn thickness of the flat A and B boxes


def _marker(ns: str, ident: int, kind: int, colour: tuple[float, float, float, float], stamp: Time) -> Marker:
    marker = Marker(ns=ns, id=ident, type=kind, action=Marker.ADD)
    marker.header.frame_id = FRAME
    marker.header.stamp = stamp
    marker.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=colour[3])
    marker.pose.orientation.w = 1.0
    return marker


def _box(ns: str, ident: int, box: Box, colour: tuple[float, float, float, float], stamp: Time,
         height: float) -> Marker:
    marker = _marker(ns, ident, Marker.CUBE, colour, stamp)
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = box.x, box.y, 0.5 * height
    _, _, marker.pose.orientation.z, marker.pose.orientation.w = heading_quaternion(box.yaw)
    marker.scale.x, marker.scale.y, marker.scale.z = box.length, box.width, height
    return marker


def static_markers(arena: Arena, stamp: Time) -> MarkerArray:
    """Return the static layer of ``arena``: outline, A, B, cylinders and walls."""
    outline = _marker("arena", 0, Marker.LINE_STRIP, OUTLINE_COLOUR, stamp)
    outline.scale.x = LINE_WIDTH
    outline.points = [Point(x=x, y=y) for x, y in arena.outline]
    out = [outline]
    for which, ns in (("start", "start_area"), ("goal", "goal_area")):
        out.append(_box(ns, 0, arena.areas[which], AREA_COLOURS[which], stamp, AREA_THICKNESS))
    for k, (x, y, radius) in enumerate(arena.cylinders):
        cylinder = _marker("cylinders", k, Marker.CYLINDER, OBSTACLE_COLOUR, stamp)
        cylinder.pose.position.x, cylinder.pose.position.y = x, y
        cylinder.pose.position.z = 0.5 * OBSTACLE_HEIGHT
        cylinder.scale.x = cylinder.scale.y = 2.0 * radius
        cylinder.scale.z = OBSTACLE_HEIGHT
        out.append(cylinder)
    out += [_box("walls", k, wall, OBSTACLE_COLOUR, stamp, wall.height) for k, wall in enumerate(arena.walls)]
    return MarkerArray(markers=out)


def robot_markers(state: LabState, radius: float, stamp: Time) -> MarkerArray:
    """Return the dynamic layer: each robot's disc (``radius`` m), X if failed, label; DELETE if unseen."""
    out = []
    drawn = set(state.drawn())
    for k in range(state.robots):
        if k not in drawn:
            out += [_deleted(ns, k, stamp) for ns in ("robots", "failed", "labels")]
            continue
        x, y, heading = state.poses[k].tolist()
        colour = state.colour(k)
        disc = _marker("robots", k, Marker.CYLINDER, colour, stamp)
        disc.pose.position.x, disc.pose.position.y, disc.pose.position.z = x, y, 0.5 * ROBOT_HEIGHT
        _, _, disc.pose.orientation.z, disc.pose.orientation.w = heading_quaternion(heading)
        disc.scale.x = disc.scale.y = 2.0 * radius
        disc.scale.z = ROBOT_HEIGHT
        out.append(disc)
        if state.failed[k]:
            cross = _marker("failed", k, Marker.LINE_LIST, (0.0, 0.0, 0.0, 1.0), stamp)
            cross.scale.x = LINE_WIDTH
            cross.points = [Point(x=px, y=py, z=ROBOT_HEIGHT + 0.01) for px, py in cross_points(x, y, radius)]
            out.append(cross)
        else:
            out.append(_deleted("failed", k, stamp))
        label = _marker("labels", k, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0, 1.0), stamp)
        label.pose.position.x, label.pose.position.y = x, y
        label.pose.position.z = ROBOT_HEIGHT + TEXT_HEIGHT
        label.scale.z = TEXT_HEIGHT
        label.text = state.label(k)
        out.append(label)
    return MarkerArray(markers=out)


def _deleted(ns: str, ident: int, stamp: Time) -> Marker:
    marker = Marker(ns=ns, id=ident, action=Marker.DELETE)
    marker.header.frame_id = FRAME
    marker.header.stamp = stamp
    return marker

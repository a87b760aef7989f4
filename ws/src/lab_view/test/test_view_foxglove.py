"""The lab view's Foxglove server, through a real WebSocket client (subprotocol ``foxglove.sdk.v1``).

The node runs in process with ``foxglove:=true`` on a free port. The client reads ``serverInfo`` and
the channel advertisements, subscribes to the robots' scene, ``/tf`` and the camera, and must get a
binary message frame (opcode 1, subscription id, log time, payload) for each once a PoseArray, a
FailureEvent and an annotated Image are published. The server stops with the node. A Foxglove port
already in use ends start-up with exit status 2 and a message naming the port. Every wait is bounded.
"""
from __future__ import annotations

import contextlib
import json
import socket
import struct
import time
from typing import Any, Callable, ContextManager, Iterator

import numpy as np
import pytest

ROBOTS = 3
WAIT_S = 10.0  # bounded wait for any expected message or frame
SUBPROTOCOL = "foxglove.sdk.v1"
TOPICS = ("/lab/arena", "/lab/robots", "/tf", "/lab/camera", "/trial/status", "/tracker/tracks")

pytestmark = pytest.mark.timeout(120)


class Rig:
    """The view node with Foxglove, a test node with its inputs, and a WebSocket client of the server."""

    def __init__(self, ctx: Any) -> None:
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Image
        from websockets.sync.client import connect
        from websockets.typing import Subprotocol

        from flocking_interfaces.msg import FailureEvent
        from flocking_ros.adapter import RELIABLE, SENSOR
        from lab_view.view_node import LabViewNode

        params = [Parameter("robots", value=ROBOTS), Parameter("rate", value=20.0),
                  Parameter("foxglove", value=True), Parameter("foxglove_port", value=0)]
        self.view = LabViewNode(context=ctx, parameter_overrides=params)
        assert self.view.foxglove is not None
        self.port = self.view.foxglove.port
        self.host = Node("lab_view_fox_test", context=ctx)
        self.poses_pub = self.host.create_publisher(PoseArray, "/robot_poses", RELIABLE)
        self.failure_pub = self.host.create_publisher(FailureEvent, "/trial/failures", RELIABLE)
        self.image_pub = self.host.create_publisher(Image, "/tracker/image_annotated", SENSOR)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.view)
        self.executor.add_node(self.host)
        self.closing = contextlib.ExitStack()
        url = f"ws://127.0.0.1:{self.port}"
        self.ws = self.closing.enter_context(connect(url, subprotocols=[Subprotocol(SUBPROTOCOL)], open_timeout=WAIT_S))
        self.text: list[dict[str, Any]] = []  # JSON control messages from the server
        self.frames: list[tuple[int, int, bytes]] = []  # message data: (subscription id, log time ns, payload)

    def pump(self, done: Callable[[], bool], timeout: float = WAIT_S) -> bool:
        """Spin the nodes and read the socket until ``done()`` or ``timeout`` s (wall)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.01)
            try:
                data = self.ws.recv(timeout=0.01)
            except TimeoutError:
                continue
            if isinstance(data, str):
                self.text.append(json.loads(data))
            elif data[0] == 1:  # opcode 1: message data
                sub, log_time = struct.unpack_from("<IQ", data, 1)
                self.frames.append((sub, log_time, bytes(data[13:])))
        return done()

    def channels(self) -> dict[str, dict[str, Any]]:
        """Advertised channels by topic."""
        return {c["topic"]: c for m in self.text if m.get("op") == "advertise" for c in m["channels"]}

    def payloads(self, sub: int) -> list[bytes]:
        """Payloads received for subscription ``sub``."""
        return [p for s, _, p in self.frames if s == sub]

    def close(self) -> None:
        """Close the client, then destroy both nodes (which stops the server)."""
        self.closing.close()
        self.executor.shutdown()
        self.view.destroy_node()
        self.host.destroy_node()


@pytest.fixture()
def rig(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Rig]:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(121):
        ctx = Context()
        rclpy.init(context=ctx)
        harness = Rig(ctx)
        try:
            yield harness
        finally:
            harness.close()
            rclpy.try_shutdown(context=ctx)


def test_foxglove_client_gets_scene_tf_and_camera_frames(rig: Rig) -> None:
    from geometry_msgs.msg import PoseArray

    from flocking_interfaces.msg import FailureEvent
    from flocking_ros.adapter import fill_pose_array
    from flocking_ros.image_io import image_to_msg

    assert rig.ws.subprotocol == SUBPROTOCOL
    assert rig.pump(lambda: set(TOPICS) <= set(rig.channels()))
    info = next(m for m in rig.text if m.get("op") == "serverInfo")
    assert info["name"] == "lab_view"
    channels = rig.channels()
    assert channels["/lab/robots"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/lab/camera"]["schemaName"] == "foxglove.CompressedImage"
    assert channels["/trial/status"]["encoding"] == "json"
    rig.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": 1, "channelId": channels["/lab/robots"]["id"]}, {"id": 2, "channelId": channels["/lab/camera"]["id"]},
        {"id": 3, "channelId": channels["/tf"]["id"]}]}))
    assert rig.pump(lambda: rig.poses_pub.get_subscription_count() > 0 and rig.view.image_sub is not None)
    rig.failure_pub.publish(FailureEvent(robot_id=2, cause="injected"))
    msg = PoseArray()
    msg.header.frame_id = "world"
    fill_pose_array(msg, np.array([[1.0, 2.0, 0.5], [np.nan] * 3, [3.0, 1.5, -1.0]]), 2_000_000_000)
    rig.poses_pub.publish(msg)
    assert rig.pump(lambda: any(b"2 failed" in p for p in rig.payloads(1)) and
                    any(b"robot_0/base_link" in p for p in rig.payloads(3)))
    assert not any(b"robot_1/base_link" in p for p in rig.payloads(3))  # robot 1 not seen
    image = np.zeros((24, 32, 3), dtype=np.uint8)
    image[:, :16] = (0, 0, 255)
    # The camera subscription is best effort and was just made: re-send until a frame comes through.
    deadline = time.monotonic() + WAIT_S
    while not rig.payloads(2) and time.monotonic() < deadline:
        rig.image_pub.publish(image_to_msg(image, 3_000_000_000))
        rig.pump(lambda: bool(rig.payloads(2)), timeout=0.2)
    jpeg = rig.payloads(2)
    assert jpeg and b"jpeg" in jpeg[0] and b"\xff\xd8\xff" in jpeg[0]
    assert any(s == 2 and t == 3_000_000_000 for s, t, _ in rig.frames)  # log time = the image's stamp
    rig.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [2]}))
    assert rig.pump(lambda: rig.view.image_sub is None)  # no watcher: the tracker need not annotate


def test_server_stops_with_the_node(ros_env_factory: Callable[[int], ContextManager[None]]) -> None:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(122):
        ctx = Context()
        rclpy.init(context=ctx)
        try:
            rig = Rig(ctx)
            port = rig.port
            rig.close()
        finally:
            rclpy.try_shutdown(context=ctx)
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2.0):
        pass


def test_a_port_in_use_is_a_clear_start_up_error(ros_env_factory: Callable[[int], ContextManager[None]],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from lab_view.view_node import main

    with ros_env_factory(123), socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        status = main(["--ros-args", "-p", "foxglove:=true", "-p", f"foxglove_port:={port}"])
    assert status == 2
    assert f"127.0.0.1:{port}" in capsys.readouterr().err

"""Frames read in the tracker's own process: a camera device, a stream URL or a video file (``cv2.VideoCapture``).

A reader thread reads the source at its own rate and hands each frame to the node's executor through a
guard condition, so tracking stays on the executor thread and in capture order.

- **A device or a stream** paces itself: each frame is stamped with the node's clock when it is read
  (the capture time plus the driver's queue, about a frame). ``rate`` > 0 asks the device for that frame
  rate. When the executor is behind, only the newest frame is kept and the rest are counted as skipped.
  A device that stops giving frames is reopened every ``REOPEN_S`` s.
- **A file** plays at its own frame rate (``CAP_PROP_FPS``; ``rate`` > 0 plays it at that rate instead)
  and is stamped with its own timestamps (``CAP_PROP_POS_MSEC``) from the node's clock at its first
  frame; no frame is skipped (the reader waits for the tracker). At the end (``at_end`` = ``stop``) it
  says so once (``on_end``) and reads nothing more; ``loop`` plays it again, stamps still increasing.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np
from rclpy.node import Node

AT_END = ("stop", "loop")
REOPEN_S = 1.0  # s between attempts to (re)open a device that gives no frame
FAILED_READS = 10  # consecutive failed reads of a device before it is reopened


@dataclass(frozen=True)
class VideoEnd:
    """A file that has ended: frames read and the span of its timestamps (s)."""

    source: str
    frames: int
    seconds: float

    def describe(self) -> str:
        """Return the one line the node logs and the diagnostics show."""
        return f"video source {self.source} ended after {self.frames} frames ({self.seconds:.1f} s)"


class VideoSource:
    """``cv2.VideoCapture`` frames of ``source`` into ``on_frame(image, stamp_ns)`` on the executor (module doc)."""

    def __init__(self, node: Node, source: str, rate: float, on_frame: Callable[[np.ndarray, int], object],
                 on_refuse: Callable[[str], None], on_end: Callable[[VideoEnd], None], at_end: str = "stop") -> None:
        if at_end not in AT_END:
            raise ValueError(f"at_end must be one of {', '.join(AT_END)}, got '{at_end}'")
        self.node, self.source, self.rate, self.at_end = node, source, rate, at_end
        self.on_frame, self.on_refuse, self.on_end = on_frame, on_refuse, on_end
        self.is_file = os.path.isfile(source)
        self.frames = 0  # frames handed to the tracker
        self.skipped = 0  # frames of a device replaced by a newer one before the tracker took them
        self._slot: tuple[np.ndarray, int] | None = None
        self._events: list[str | VideoEnd] = []
        self._lock = threading.Lock()
        self._taken = threading.Event()
        self._taken.set()
        self._stop = threading.Event()
        self._wake = node.create_guard_condition(self._deliver)
        self._thread = threading.Thread(target=self._read_loop, name="video_source", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader thread (within one frame) and release the source."""
        self._stop.set()
        self._taken.set()
        self._thread.join(timeout=5.0)

    # ------------------------------------------------------------------ executor side
    def _deliver(self) -> None:
        with self._lock:
            frame, self._slot = self._slot, None
            events, self._events = self._events, []
        self._taken.set()
        for event in events:
            if isinstance(event, VideoEnd):
                self.on_end(event)
            else:
                self.on_refuse(event)
        if frame is not None:
            self.frames += 1
            self.on_frame(*frame)

    def _post(self, frame: tuple[np.ndarray, int] | None = None, event: str | VideoEnd | None = None) -> None:
        with self._lock:
            if frame is not None:
                if self._slot is not None:
                    self.skipped += 1
                self._slot = frame
                self._taken.clear()
            if event is not None:
                self._events.append(event)
        self._wake.trigger()

    # ------------------------------------------------------------------ reader thread
    def _open(self) -> cv2.VideoCapture | None:
        capture = cv2.VideoCapture(int(self.source) if self.source.isdigit() else self.source)
        if not capture.isOpened():
            capture.release()
            return None
        if self.rate > 0 and not self.is_file:
            capture.set(cv2.CAP_PROP_FPS, self.rate)
        return capture

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            capture = self._open()
            if capture is None:
                self._post(event=f"cannot open video source '{self.source}' (retrying every {REOPEN_S:g} s)")
                self._stop.wait(REOPEN_S)
                continue
            try:
                finished = self._play_file(capture) if self.is_file else self._read_device(capture)
            finally:
                capture.release()
            if finished:
                return

    def _read_device(self, capture: cv2.VideoCapture) -> bool:
        """Read a device until it fails ``FAILED_READS`` times in a row (False: reopen) or the node stops (True)."""
        failures = 0
        while not self._stop.is_set():
            ok, image = capture.read()
            if ok and image is not None:
                failures = 0
                self._post((image, self.node.get_clock().now().nanoseconds))
                continue
            failures += 1
            self._post(event="video source gave no frame")
            if failures >= FAILED_READS:
                self._stop.wait(REOPEN_S)
                return False
        return True

    def _play_file(self, capture: cv2.VideoCapture) -> bool:
        """Play a file at its frame rate with its timestamps; True when done (ended, or the node stops)."""
        fps = self.rate if self.rate > 0 else float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        fps = fps if 0.1 <= fps <= 1000.0 else 30.0
        speed = 1.0 if self.rate <= 0 else self.rate / max(float(capture.get(cv2.CAP_PROP_FPS) or fps), 1e-3)
        start_ns = self.node.get_clock().now().nanoseconds
        start_wall, offset_s, frames, total, last_s = time.monotonic(), 0.0, 0, 0, 0.0
        while not self._stop.is_set():
            ok, image = capture.read()
            if not ok or image is None:
                if self.at_end == "stop" or frames == 0:
                    self._post(event=VideoEnd(self.source, total, last_s))
                    return True
                capture.set(cv2.CAP_PROP_POS_FRAMES, 0)  # loop: the next pass goes on from the last stamp
                offset_s, frames = last_s + 1.0 / fps, 0
                continue
            position = float(capture.get(cv2.CAP_PROP_POS_MSEC)) / 1e3
            file_s = position if position > 0 or frames == 0 else frames / fps
            last_s = offset_s + file_s / speed
            self._stop.wait(max(0.0, start_wall + last_s - time.monotonic()))
            self._taken.wait()  # a file loses no frame: wait until the tracker took the previous one
            frames, total = frames + 1, total + 1
            self._post((image, start_ns + int(round(last_s * 1e9))))
        return True

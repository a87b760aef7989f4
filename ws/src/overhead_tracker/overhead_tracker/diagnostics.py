"""The tracker's running statistics (ROS-free): frame rate, latency, refused frames and lost tracks.

Latency is measured from a frame's capture stamp to the moment its sensing went out (s, on the
clock the stamps use). ``status`` gives a diagnostic level (OK 0, WARN 1, ERROR 2), a message and
key/value pairs for ``diagnostic_msgs/DiagnosticStatus``. A video file that has ended is STALE (3) with
its ending as the message, from then on: the source has nothing more to give, which is not a fault.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from flocking_core.vision.track import COASTING, LOST

OK, WARN, ERROR, STALE = 0, 1, 2, 3  # diagnostic_msgs/DiagnosticStatus levels
WINDOW = 300  # frames kept for the rate and latency statistics


class TrackerStats:
    """Counters and recent timings of the tracker node; ``camera_timeout`` (s) without a frame is an error."""

    def __init__(self, camera_timeout: float = 1.0) -> None:
        self.camera_timeout = camera_timeout
        self.arrivals: deque[float] = deque(maxlen=WINDOW)  # s: wall time each frame arrived
        self.latencies: deque[float] = deque(maxlen=WINDOW)  # s: capture stamp -> sensing out
        self.frames = 0
        self.refused = 0
        self.extra = 0  # detections ignored (more markers than robots, false blobs), all frames
        self.last_error = ""
        self.coasting = 0
        self.lost = 0
        self.detections = 0
        self.ended = ""  # why the source will give no more frames (a video file at its end), '' while it may

    def frame(self, now: float, error: str = "", state: np.ndarray | None = None, detections: int = 0,
              extra: int = 0) -> None:
        """Count one frame that arrived at ``now`` (s): refused with ``error``, or tracked with ``state`` (n,)."""
        self.frames += 1
        self.arrivals.append(now)
        if error:
            self.refused += 1
            self.last_error = error
            return
        self.last_error = ""
        if state is not None:
            self.coasting = int(np.count_nonzero(state == COASTING))
            self.lost = int(np.count_nonzero(state == LOST))
        self.detections = detections
        self.extra += extra

    def end(self, message: str) -> None:
        """Record that the source has ended (``message`` says how); diagnostics are STALE from now on."""
        self.ended = message

    def latency(self, seconds: float) -> None:
        """Record one frame's capture-to-sensing latency (s)."""
        self.latencies.append(seconds)

    def fps(self) -> float:
        """Return the recent frame rate (frames/s); 0 with fewer than two frames."""
        if len(self.arrivals) < 2 or self.arrivals[-1] <= self.arrivals[0]:
            return 0.0
        return (len(self.arrivals) - 1) / (self.arrivals[-1] - self.arrivals[0])

    def status(self, now: float) -> tuple[int, str, dict[str, str]]:
        """Return (level, message, values) at wall time ``now`` (s)."""
        lat = np.asarray(self.latencies, dtype=float) * 1e3
        values = {
            "frames": str(self.frames), "refused_frames": str(self.refused), "fps": f"{self.fps():.1f}",
            "latency_p50_ms": f"{np.percentile(lat, 50):.1f}" if lat.size else "nan",
            "latency_p99_ms": f"{np.percentile(lat, 99):.1f}" if lat.size else "nan",
            "detections": str(self.detections), "extra_detections": str(self.extra),
            "coasting_tracks": str(self.coasting), "lost_tracks": str(self.lost), "last_error": self.last_error,
        }
        if self.ended:
            return STALE, self.ended, values
        if not self.arrivals or now - self.arrivals[-1] > self.camera_timeout:
            return ERROR, f"no frame for more than {self.camera_timeout:g} s (camera stopped?)", values
        if self.last_error:
            return ERROR, f"bad frame: {self.last_error}", values
        if self.lost or self.coasting:
            return WARN, f"{self.lost} tracks lost, {self.coasting} coasting", values
        return OK, "tracking", values

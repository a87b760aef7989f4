"""The tracker's ROS-free pipeline: frame -> detections (world) -> tracks -> the inputs of every robot's sensing.

World frame REP-103 (m, rad). A ``WorldDetector`` (``flocking_core.vision.detect.make_detector``)
turns an image into world detections (m, 3) = (x, y, heading NaN if unknown) and marker ids (or None
in position mode). The pipeline owns one
``PositionTracker`` of ``robots`` tracks, created by ``reset`` from the trial's start poses.

Sensing rule (no sensing from a guess): only a robot whose track is TRACKED and took a detection in
this frame gets sensing (a track without one is reported COASTING, even at age 0);
a COASTING robot (no detection, predicted pose) gets none but still appears, at its prediction, in the
others' range/bearing and IR (for at most the tracker's ``coast_s``); a LOST robot gets none and is left
out of the others' sensing (parked far outside every sensor's reach). A bad frame (wrong dtype, shape
or size, a detector error) gives no sensing at all and leaves the tracks untouched.

Initialisation from detections (``reset_from_detections``, for a real lab; rule in ``initial_order``):
- ArUco mode: robot k is the marker with id k. Ids outside 0..robots-1 (a calibration target left on the
  floor, another lab's robot) are ignored and reported; a robot whose id is not in view starts LOST and is
  picked up as soon as its id shows. No reset is needed: the first frame with an id of a robot initialises
  the tracks by itself.
- Position mode (identical markers): exactly ``robots`` detections are needed, and the robots are numbered
  in order of increasing world x: the operator lines robots 0..n-1 up along +x before the first trial, at
  least ``ORDER_GAP`` apart in x, so that no two can be confused; otherwise the reset fails and says which.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking_core.vision.detect import WorldDetector, check_image
from flocking_core.vision.track import COASTING, LOST, TRACKED, PositionTracker, TrackerConfig

PARK_X = -1.0e6  # m: where a LOST robot is put for the others' sensing (outside every sensor's reach)
PARK_STEP = 100.0  # m: spacing of parked robots, so that they never sense each other either


@dataclass(frozen=True)
class FrameResult:
    """One processed frame at time ``t`` (s).

    ``poses`` (n, 3) world (NaN when LOST), ``state`` (n,) TRACKED/COASTING/LOST, ``sensed`` (n,) the
    robots that get sensing; ``detections`` and ``extra`` counts; ``error`` '' or why the frame was refused.
    """

    t: float
    poses: np.ndarray
    state: np.ndarray
    sensed: np.ndarray
    detections: int
    extra: int
    error: str = ""


def check_frame(image: object, width: int = 0, height: int = 0) -> np.ndarray:
    """Return ``image`` if it is an 8-bit frame (``detect.check_image``) of the calibration's size.

    ``width`` and ``height`` (pixels, 0 = any) are the calibration's image size; FrameError (a
    ValueError) otherwise.
    """
    image = check_image(image)
    if (width and image.shape[1] != width) or (height and image.shape[0] != height):
        raise ValueError(f"frame is {image.shape[1]}x{image.shape[0]}, the calibration is {width}x{height}")
    return image


def sensing_poses(frame: FrameResult) -> np.ndarray:
    """Return the poses (n, 3) the sensing is emulated from: LOST robots parked out of reach (see module doc)."""
    poses = np.array(frame.poses, dtype=np.float64)
    lost = np.flatnonzero(frame.state == LOST)
    poses[lost, 0] = PARK_X - PARK_STEP * np.arange(lost.size)
    poses[lost, 1] = PARK_X
    poses[lost, 2] = 0.0
    return poses


ORDER_GAP = 0.05  # m: the least x gap between neighbours when position markers are numbered by x


@dataclass(frozen=True)
class Initialisation:
    """The outcome of initialising the tracks from one frame (world m, rad; NaN rows: robots not in view)."""

    poses: np.ndarray
    detections: int
    ignored_ids: tuple[int, ...] = ()
    missing: tuple[int, ...] = ()

    def describe(self) -> str:
        """Return a few lines for the operator: the numbering, the ignored markers and the robots not seen."""
        lines = [f"tracks initialised from {self.detections} detections:"]
        for k, (x, y, heading) in enumerate(self.poses):
            where = f"x {x:.3f} m, y {y:.3f} m, heading " + \
                (f"{np.degrees(heading):.1f} deg" if np.isfinite(heading) else "not seen (no heading mark)")
            lines.append(f"  robot {k}: " + ("not in view (LOST until its marker shows)" if np.isnan(x) else where))
        if self.ignored_ids:
            lines.append(f"  ignored marker ids (not robots 0..{len(self.poses) - 1}): "
                         f"{', '.join(map(str, self.ignored_ids))}")
        return "\n".join(lines)


def initial_order(detections: np.ndarray, ids: np.ndarray | None, robots: int) -> Initialisation:
    """Return the start poses (robots, 3) from one frame's detections (module doc's rule); ValueError if unclear."""
    detections = np.asarray(detections, dtype=np.float64).reshape(-1, 3)
    if ids is not None:
        return _order_by_id(detections, np.asarray(ids, dtype=np.int64).reshape(-1), robots)
    if detections.shape[0] != robots:
        raise ValueError(f"need exactly {robots} detections to number identical markers, got {detections.shape[0]}")
    order = np.argsort(detections[:, 0], kind="stable")
    poses = detections[order].copy()
    gaps = np.diff(poses[:, 0])
    if gaps.size and gaps.min() < ORDER_GAP:
        k = int(np.argmin(gaps))
        raise ValueError(f"robots at x {poses[k, 0]:.3f} m and {poses[k + 1, 0]:.3f} m are less than {ORDER_GAP} m "
                         "apart in x: line robots 0..n-1 up along +x so that the numbering by x is clear")
    return Initialisation(poses, robots)


def _order_by_id(detections: np.ndarray, ids: np.ndarray, robots: int) -> Initialisation:
    """Robot k = the marker with id k; ids outside 0..robots-1 ignored; robots not seen get a NaN row."""
    inside = (ids >= 0) & (ids < robots)
    ignored = tuple(sorted(set(ids[~inside].tolist())))
    seen = ids[inside]
    if not seen.size:
        raise ValueError(f"no marker of robots 0..{robots - 1} in view (ids seen: {sorted(ids.tolist())})")
    values, counts = np.unique(seen, return_counts=True)
    if counts.max() > 1:
        raise ValueError(f"marker id(s) {values[counts > 1].tolist()} seen more than once: one tag per robot")
    poses = np.full((robots, 3), np.nan)
    poses[seen] = detections[inside]
    missing = tuple(int(k) for k in np.setdiff1d(np.arange(robots), seen))
    return Initialisation(poses, int(detections.shape[0]), ignored, missing)


class TrackingPipeline:
    """Frame -> detections -> tracks for ``robots`` robots (see the module doc); ROS-free."""

    def __init__(self, robots: int, detector: WorldDetector, config: TrackerConfig | None = None,
                 width: int = 0, height: int = 0) -> None:
        self.robots = robots
        self.detector = detector
        self.config = config or TrackerConfig()
        self.width = width  # pixels: the calibration's image size (0 = not checked)
        self.height = height
        self.tracker: PositionTracker | None = None
        self.initialisation: Initialisation | None = None  # set when a frame initialised the tracks itself
        self.last_error = ""

    @property
    def initialised(self) -> bool:
        """Whether the tracks exist (after a reset)."""
        return self.tracker is not None

    def reset(self, poses: np.ndarray, t: float) -> None:
        """Start the tracks at ``poses`` (robots, 3) world, time ``t`` (s); a NaN row starts that track LOST."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (self.robots, 3) or not np.isfinite(poses[:, :2]).all(axis=1).any():
            raise ValueError(f"start poses must have shape ({self.robots}, 3) with a finite row, got {poses.shape}")
        self.tracker = PositionTracker(poses, self.config, t0=t)

    def reset_from_detections(self, image: np.ndarray, t: float) -> Initialisation:
        """Start the tracks from the detections in ``image`` (module doc); return the outcome or raise ValueError."""
        detections, ids = self.detector(check_frame(image, self.width, self.height))
        start = initial_order(detections, ids, self.robots)
        self.reset(start.poses, t)
        return start

    def process(self, image: object, t: float) -> FrameResult:
        """Track one frame captured at ``t`` (s); a refused frame gives ``error`` and no sensing.

        In ArUco mode the first frame showing a robot's id initialises the tracks (``initialisation``).
        """
        self.initialisation = None
        try:
            detections, ids = self.detector(check_frame(image, self.width, self.height))
            detections = np.asarray(detections, dtype=np.float64).reshape(-1, 3)
            if self.tracker is None:
                if ids is None:
                    return self._refused(t, "not initialised: no start poses yet (reposition or ~/reset)")
                self.initialisation = initial_order(detections, ids, self.robots)
                self.reset(self.initialisation.poses, t)
            assert self.tracker is not None
            frame = self.tracker.update(t, detections, ids)  # ValueError on a frame older than the last
        except ValueError as error:
            return self._refused(t, str(error))
        # a track that took no detection in this frame is not TRACKED here, even at age 0 (the start frame)
        state = np.where((frame.state == TRACKED) & (frame.detection < 0), COASTING, frame.state)
        self.last_error = ""
        return FrameResult(t, np.asarray(frame.poses), state, state == TRACKED, detections.shape[0], int(frame.extra))

    def _refused(self, t: float, error: str) -> FrameResult:
        self.last_error = error
        n = self.robots
        state = np.full(n, LOST if self.tracker is None else COASTING, dtype=np.int64)
        return FrameResult(t, np.full((n, 3), np.nan), state, np.zeros(n, dtype=bool), 0, 0, error)

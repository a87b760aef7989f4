"""The operator's view (ROS-free): ids, headings and track states drawn on a camera frame.

Tracked robots are green, coasting ones yellow (at their predicted pose), lost ones are listed in
red in the top-left corner (they have no pose). Colours are BGR; a mono8 frame is drawn on as BGR.
"""
from __future__ import annotations

import cv2
import numpy as np

from flocking_core.vision.camera import Calibration
from flocking_core.vision.track import COASTING, LOST, TRACKED

COLOURS = {TRACKED: (0, 200, 0), COASTING: (0, 220, 220)}  # BGR per track state
LOST_COLOUR = (0, 0, 255)
HEADING_M = 0.15  # m: length of the drawn heading line


def annotate(image: np.ndarray, calibration: Calibration, poses: np.ndarray, state: np.ndarray,
             radius_m: float = 0.12) -> np.ndarray:
    """Return a BGR copy of ``image`` with the tracks (poses (n, 3) world, state (n,)) drawn on it."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    shown = np.flatnonzero(state != LOST)
    if shown.size:
        p = poses[shown]
        ahead = p[:, :2] + HEADING_M * np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2])])
        rim = p[:, :2] + np.array([radius_m, 0.0])
        uv = calibration.world_to_pixels(np.vstack([p[:, :2], ahead, rim]))
        m = shown.size
        for index, k in enumerate(shown.tolist()):
            colour = COLOURS[int(state[k])]
            centre = (int(round(uv[index, 0])), int(round(uv[index, 1])))
            radius = max(int(round(float(np.hypot(*(uv[2 * m + index] - uv[index]))))), 3)
            cv2.circle(out, centre, radius, colour, 2)
            if np.isfinite(p[index, 2]):
                tip = (int(round(uv[m + index, 0])), int(round(uv[m + index, 1])))
                cv2.line(out, centre, tip, colour, 2)
            cv2.putText(out, str(k), (centre[0] + radius, centre[1] - radius), cv2.FONT_HERSHEY_SIMPLEX, 0.8,
                        colour, 2)
    lost = np.flatnonzero(state == LOST).tolist()
    if lost:
        cv2.putText(out, "LOST: " + " ".join(map(str, lost)), (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9,
                    LOST_COLOUR, 2)
    return out

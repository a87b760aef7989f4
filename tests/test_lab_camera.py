"""``flock lab --camera-source`` as a lab runs it: a video file, a settings file, ``flock tracker`` against it.

The workstation (tracker on the video + trial manager, a subprocess ``flock lab``) plays a rendered
ArUco video at the file's own 15 frames/s; the tracker initialises its tracks from the ids (no reset),
a calibration target's tags in view are ignored, and at the file's end ``flock lab`` prints the
tracker's STALE diagnostics once. ``flock tracker status`` and ``flock tracker reset`` (subprocesses)
answer against it; ``flock tracker params --check`` refuses a bad settings file naming the key.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import Calibration, CameraModel, save_calibration
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.world.layout import with_robot_count

ROBOTS = 4
FRAMES = 45  # 3 s at 15 frames/s
# robots 0..3 and two tags of a calibration target (ids 4 and 5) left on the floor
POSES = np.array([[1.0, 1.2, 0.0], [1.8, 2.0, 1.0], [2.6, 1.0, -2.0], [3.4, 2.2, 2.5], [5.0, 5.0, 0.0],
                  [5.6, 5.0, 0.0]])


def _flock(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flock_cli", *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def _video(tmp_path: Path) -> tuple[Path, Path]:
    world = with_robot_count("obs1", len(POSES))
    camera = CameraModel.default(world.arena_side)
    renderer = Renderer(world, load_robot("moorebot"), camera, RenderConfig(marker_mode="aruco", seed=2))
    video = tmp_path / "overhead.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 15.0, (camera.width, camera.height))
    for k in range(FRAMES):
        frame = renderer.render(POSES, frame=k)
        assert frame is not None
        writer.write(frame)
    writer.release()
    calibration = tmp_path / "calibration.yaml"
    save_calibration(Calibration.from_camera(camera), calibration)
    return video, calibration


LINES = threading.Condition()  # notified by _collect at every stderr line of a process under test


def _collect(proc: subprocess.Popen, lines: list[str]) -> None:
    assert proc.stderr is not None
    for line in proc.stderr:
        with LINES:
            lines.append(line)
            LINES.notify_all()


def _wait(predicate: Any, timeout: float) -> bool:
    """Wait until ``predicate()`` (of the collected lines) holds, or ``timeout`` s; return whether it does."""
    with LINES:
        return bool(LINES.wait_for(predicate, timeout))


def test_flock_tracker_params_checks_a_settings_file(tmp_path: Path) -> None:
    import dataclasses

    from flocking_core.vision.detect import PositionConfig

    threshold = dataclasses.fields(PositionConfig)[0].name
    full = _flock("tracker", "params")
    assert full.returncode == 0 and "overhead_tracker:" in full.stdout and f"      {threshold}:" in full.stdout
    good = tmp_path / "tracker.yaml"
    good.write_text(full.stdout)
    assert _flock("tracker", "params", "--check", str(good)).returncode == 0
    bad = tmp_path / "bad.yaml"
    typo = threshold + "_typo"
    bad.write_text(f"overhead_tracker:\n  ros__parameters:\n    detector: {{{typo}: 30.0}}\n")
    answer = _flock("tracker", "params", "--check", str(bad))
    assert answer.returncode == 2 and f"detector.{typo}: not a tracker parameter" in answer.stderr
    assert f"detector.{threshold}" in answer.stderr  # the closest name is suggested


def test_flock_lab_plays_a_video_file_and_flock_tracker_answers(ros_env_factory: Any, tmp_path: Path) -> None:
    video, calibration = _video(tmp_path)
    settings = tmp_path / "tracker.yaml"
    settings.write_text("camera_timeout: 600.0\ngate_m: 0.2\n")  # the last frame stays good for a reset
    with ros_env_factory(61):
        lab = subprocess.Popen([sys.executable, "-m", "flock_cli", "lab", "--world", "obs1", "--robots", str(ROBOTS),
                                "--discovery", "multicast", "--camera-source", str(video), "--calibration",
                                str(calibration), "--marker-mode", "aruco", "--tracker-config", str(settings),
                                "--log-dir", str(tmp_path / "logs")],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            lines: list[str] = []
            threading.Thread(target=_collect, args=(lab, lines), daemon=True).start()
            assert _wait(lambda: any("on each robot K" in line for line in lines), 120), lines
            assert _wait(lambda: any("STALE" in line for line in lines), 60), lines
            ended = [line for line in lines if "STALE" in line]
            assert len(ended) == 1 and f"ended after {FRAMES} frames (2.9 s)" in ended[0], lines
            status = _flock("tracker", "status")
            assert status.returncode == 0 and "STALE" in status.stdout, status
            assert f"frames {FRAMES}" in status.stdout and "TRACKED" in status.stdout, status.stdout
            reset = _flock("tracker", "reset")
            assert reset.returncode == 0, reset
            assert "robot 0: x 1.0" in reset.stdout and "ignored marker ids (not robots 0..3): 4, 5" in reset.stdout
            lab.send_signal(signal.SIGTERM)
            lab.wait(timeout=30)
        finally:
            if lab.poll() is None:
                lab.kill()
                lab.wait()
    log = (tmp_path / "logs" / "overhead_tracker.log").read_text()
    assert log.count("ended after") == 1 and "marker ids: tracks initialised" in log


def test_flock_tracker_run_tracks_a_looping_video_alone(ros_env_factory: Any, tmp_path: Path) -> None:
    video, calibration = _video(tmp_path)
    with ros_env_factory(62):
        run = subprocess.Popen([sys.executable, "-m", "flock_cli", "tracker", "run", "--camera-source", str(video),
                                "--calibration", str(calibration), "--robots", str(ROBOTS), "--marker-mode", "aruco",
                                "--at-end", "loop"],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            lines: list[str] = []
            threading.Thread(target=_collect, args=(run, lines), daemon=True).start()
            assert _wait(lambda: any("overhead_tracker OK" in line for line in lines), 60), lines
            status = _flock("tracker", "status")
            assert status.returncode == 0 and "overhead_tracker: OK: tracking" in status.stdout, status
            assert "tracks: 0 TRACKED, 1 TRACKED, 2 TRACKED, 3 TRACKED" in status.stdout, status.stdout
            run.send_signal(signal.SIGTERM)
            assert run.wait(timeout=30) == 128 + signal.SIGTERM
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
    assert not any("STALE" in line for line in lines)  # a looping file never ends


def test_flock_tracker_snapshot_saves_a_frame_of_the_camera(tmp_path: Path) -> None:
    video, _ = _video(tmp_path)
    answer = _flock("tracker", "snapshot", "--camera-source", str(video), "--out", str(tmp_path / "floor.png"))
    assert answer.returncode == 0 and "1920x1080 px" in answer.stdout, answer
    image = cv2.imread(str(tmp_path / "floor.png"))
    assert image is not None and image.shape == (1080, 1920, 3)
    missing = _flock("tracker", "snapshot", "--camera-source", str(tmp_path / "none.avi"), "--out", "x.png")
    assert missing.returncode == 2 and "cannot open camera source" in missing.stderr


def test_flock_tracker_run_takes_a_camera_drivers_compressed_frames(ros_env_factory: Any, tmp_path: Path) -> None:
    from flocking_ros.camera_dds import camera_dds_env

    calibration = tmp_path / "calibration.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default(with_robot_count("obs1", 10).arena_side)),
                     calibration)
    with ros_env_factory(63):
        run = subprocess.Popen([sys.executable, "-m", "flock_cli", "tracker", "run", "--camera-source", "ros",
                                "--camera-transport", "compressed", "--calibration", str(calibration)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        driver = subprocess.Popen([sys.executable, "-m", "flock_bench.camera", "--encoding", "jpeg", "--fps", "15",
                                   "--seconds", "120", "--warmup", "0", "--loop", "8"],
                                  env=dict(os.environ, **camera_dds_env()), stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            lines: list[str] = []
            threading.Thread(target=_collect, args=(run, lines), daemon=True).start()
            assert _wait(lambda: any("overhead_tracker OK" in line for line in lines), 150), lines
            status = _flock("tracker", "status")
            assert status.returncode == 0 and "tracks: 0 TRACKED" in status.stdout, status
        finally:
            for proc in (driver, run):
                proc.terminate()
            for proc in (driver, run):
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()

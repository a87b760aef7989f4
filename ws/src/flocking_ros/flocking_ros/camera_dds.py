"""Camera frames of megabytes through Fast DDS on one machine: the driver's DDS profile and the receiver's memory.

Two costs were measured with 1080p bgr8 frames (6.2 MB) at 30 Hz between two processes (docs/TRACKER.md,
"Frames from a camera driver"):

- **The writer's shared-memory segment.** Fast DDS sends a sample to a process on the same host through the
  *writer's* shared-memory segment, 512 KiB by default; a 6 MB frame goes out in 64 KB fragments, and once
  the segment is full the rest of a best-effort frame is dropped: 2 frames in 3 were lost with nothing else
  running. ``camera_profile()`` is a Fast DDS XML profile whose default participant has a ``SEGMENT_BYTES``
  segment (and UDPv4, as usual, for other hosts). The process that *publishes* the frames (the camera driver)
  needs it: ``FASTRTPS_DEFAULT_PROFILES_FILE=<file>`` in its environment before it starts
  (``camera_dds_env()``; ``python -m flocking_ros.camera_dds PATH`` writes the file and prints the line).
- **glibc giving every frame's buffers back to the kernel.** A receiving process allocates several
  frame-sized buffers per message (Fast DDS's reassembly, the C message, the Python array); glibc's
  dynamic thresholds hand each one back to the kernel when it is freed, so every frame page-faults ~4,500
  fresh zeroed pages (1.3 million faults in 10 s): 8-10 ms of CPU and latency per frame.
  ``retain_frame_buffers()`` (``mallopt``) keeps freed frame buffers in the process instead (up to
  ``TRIM_BYTES`` of free heap kept); a C++ driver can do the same with
  ``GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=134217728``.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys
import tempfile
from pathlib import Path

SEGMENT_BYTES = 32 * 1024 * 1024  # five 1080p bgr8 frames in flight; a 4K bgr8 frame (25 MB) needs 128 MiB
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's largest: frames up to 32 MB come from the heap, not mmap
TRIM_BYTES = 128 * 1024 * 1024  # free heap kept before glibc gives memory back to the kernel
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters (glibc malloc.h)


def camera_profile(segment_bytes: int = SEGMENT_BYTES) -> str:
    """Return the Fast DDS XML profile: default participant with a ``segment_bytes`` shared-memory segment + UDPv4."""
    if not 1024 * 1024 <= segment_bytes <= 4 * 1024**3:
        raise ValueError(f"shared-memory segment must be 1 MiB .. 4 GiB, got {segment_bytes} bytes")
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>flock_camera_shm</transport_id>
        <type>SHM</type>
        <segment_size>{int(segment_bytes)}</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>flock_camera_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="flock_camera" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>flock_camera_shm</transport_id>
          <transport_id>flock_camera_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def write_camera_profile(path: str = "", segment_bytes: int = SEGMENT_BYTES) -> str:
    """Write ``camera_profile(segment_bytes)`` to ``path`` (default: the temporary folder); return the path."""
    text = camera_profile(segment_bytes)
    target = Path(path) if path else Path(tempfile.gettempdir()) / f"flock_camera_dds_{segment_bytes}.xml"
    if not target.exists() or target.read_text(encoding="utf-8") != text:
        partial = target.with_name(f"{target.name}.partial")
        partial.write_text(text, encoding="utf-8")
        partial.replace(target)  # processes started side by side write the same file
    return str(target)


def camera_dds_env(segment_bytes: int = SEGMENT_BYTES) -> dict[str, str]:
    """Return the environment that gives a process the camera profile (``FASTRTPS_DEFAULT_PROFILES_FILE``)."""
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": write_camera_profile(segment_bytes=segment_bytes)}


def retain_frame_buffers() -> bool:
    """Keep freed buffers of up to ``MMAP_THRESHOLD_BYTES`` in this process (glibc ``mallopt``); False elsewhere."""
    name = ctypes.util.find_library("c")
    if not sys.platform.startswith("linux") or not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
            bool(libc.mallopt(_M_TRIM_THRESHOLD, TRIM_BYTES))
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False


def main(argv: list[str] | None = None) -> int:
    """``python -m flocking_ros.camera_dds [PATH]``: write the camera profile, print the driver's environment line."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1 or (args and args[0].startswith("-")):
        print("usage: python -m flocking_ros.camera_dds [PATH]  (writes the camera DDS profile)", file=sys.stderr)
        return 2
    print(f"export FASTRTPS_DEFAULT_PROFILES_FILE={write_camera_profile(args[0] if args else '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

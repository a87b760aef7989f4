"""Fast DDS shared-memory files that no living process uses, found and removed (ROS-free).

Fast DDS's shared-memory transport keeps, in ``/dev/shm``, segments ``fastrtps_<16 characters>`` (one
per participant, ``fastdds_`` in Fast DDS 3) and ports ``fastrtps_port<N>`` (with the named semaphore
``sem.fastrtps_port<N>_mutex`` that serialises opening the port). Next to each there is a lock file,
``<name>_el`` or ``<name>_sl``: every process that uses the segment or listens on the port holds a
``flock`` on it (exclusive for ``_el``, shared for ``_sl``) for as long as it does, and the kernel drops
the lock when the process dies. A process killed with SIGKILL leaves its files behind; they are stale.

The rule (the one Fast DDS's own ``fastdds shm clean`` applies): a name is stale when an exclusive
``flock`` on each of its lock files can be taken without waiting, i.e. nobody holds any of them. This
module takes the port's semaphore (``sem_trywait``: a port being opened is left alone; Fast DDS opens
ports only under it), then those locks, and keeps them while it removes the files, so no process can
start using a name in between (Fast DDS re-checks that a lock file still exists after it locks one).
A lock file younger than ``MIN_AGE_S`` is left alone as well: its process may not have locked it yet.
Locks are per open file, so a process's own live participants are safe from a cleaner it runs itself.

Orphaned ports: a port whose every user was killed after its listener had closed (taking its lock
file along) has no lock file left, and Fast DDS's own cleaner never removes it. Such a port (segment
and semaphore, no lock file, older than ``ORPHAN_MIN_AGE_S``) is removed while its semaphore is held
here, when no process maps it (``/proc/<pid>/maps``). Processes whose maps this user may not read are
not seen: another user's could not open the port for writing anyway, a non-dumpable one could. A
random-named segment without a lock file is never touched.
"""
from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import re
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

SHM_DIR = Path("/dev/shm")
MIN_AGE_S = 3.0  # s: a younger lock file may belong to a process that is still setting up
LOCK_FILE = re.compile(r"^(?P<name>(?:fastrtps|fastdds)_(?:[0-9a-z]{16}|port\d{1,5}))_(?P<kind>el|sl)$")
LOCK_KINDS = ("_el", "_sl")
PORT_FILE = re.compile(r"^(?:sem\.)?(?P<name>(?:fastrtps|fastdds)_port\d{1,5})(?:_mutex)?$")
ORPHAN_MIN_AGE_S = 30.0  # s: an orphaned port younger than this is left alone


@dataclass
class ShmReport:
    """What one cleaning found: the files removed, and the names in use, too young or busy (left alone)."""

    removed: list[str] = field(default_factory=list)
    in_use: list[str] = field(default_factory=list)
    young: list[str] = field(default_factory=list)
    busy: list[str] = field(default_factory=list)
    orphans: list[str] = field(default_factory=list)  # orphaned ports removed (their files are in ``removed``)

    def summary(self) -> str:
        """Return one line: how many stale names were removed and how many were left alone, and why."""
        names = len({LOCK_FILE.sub(r"\g<name>", f) for f in self.removed if LOCK_FILE.match(f)})
        return (f"{names} stale Fast DDS shared-memory name(s) and {len(self.orphans)} orphaned port(s) removed "
                f"({len(self.removed)} files); {len(self.in_use)} in use, {len(self.young)} too new to judge, "
                f"{len(self.busy)} busy")


def shm_names(shm_dir: Path = SHM_DIR) -> list[str]:
    """Return the Fast DDS names in ``shm_dir`` that have a lock file (segments and ports), sorted."""
    try:
        entries = os.listdir(shm_dir)
    except OSError:
        return []
    return sorted({m.group("name") for m in map(LOCK_FILE.match, entries) if m})


def name_files(name: str, shm_dir: Path = SHM_DIR) -> list[Path]:
    """Return the files of ``name`` that exist now: the segment, its lock files and (a port) its semaphore."""
    candidates = [name, *(name + kind for kind in LOCK_KINDS), f"sem.{name}_mutex"]
    return [shm_dir / c for c in candidates if (shm_dir / c).exists()]


def _lock_files(name: str, shm_dir: Path) -> list[Path]:
    return [shm_dir / (name + kind) for kind in LOCK_KINDS if (shm_dir / (name + kind)).exists()]


def _take_lock(stack: ExitStack, path: Path) -> bool:
    """Open ``path`` and take an exclusive flock on it without waiting (kept until ``stack`` closes).

    False when somebody holds a lock on it, or the file went away or was replaced meanwhile.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return False
    stack.callback(os.close, fd)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return os.stat(path).st_ino == os.fstat(fd).st_ino
    except OSError:
        return False


@contextmanager
def _port_mutex(name: str, shm_dir: Path) -> Iterator[bool]:
    """Hold the port ``name``'s semaphore (``sem.<name>_mutex``) if it is free; yield False when it is taken."""
    if "_port" not in name or shm_dir != SHM_DIR or not (shm_dir / f"sem.{name}_mutex").exists():
        yield True  # not a port, a test folder (no POSIX semaphores there), or no semaphore: the locks suffice
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.sem_open.restype = ctypes.c_void_p
    libc.sem_open.argtypes = [ctypes.c_char_p, ctypes.c_int]
    sem = libc.sem_open(f"/{name}_mutex".encode(), 0)
    if not sem:
        yield ctypes.get_errno() == errno.ENOENT  # gone meanwhile: nobody opens the port under it now
        return
    try:
        taken = libc.sem_trywait(ctypes.c_void_p(sem)) == 0
        try:
            yield taken
        finally:
            if taken:
                libc.sem_post(ctypes.c_void_p(sem))
    finally:
        libc.sem_close(ctypes.c_void_p(sem))


def _too_young(name: str, shm_dir: Path, min_age: float) -> bool:
    """Whether a lock file of ``name`` is younger than ``min_age`` s (or none can be read)."""
    now = time.time()
    ages = []
    for path in _lock_files(name, shm_dir):
        try:
            ages.append(now - path.stat().st_mtime)
        except OSError:
            continue
    return not ages or min(ages) < min_age


def clean_name(name: str, shm_dir: Path, report: ShmReport, min_age: float = MIN_AGE_S) -> None:
    """Remove the files of ``name`` if it is stale (see the module docstring); record what was done in ``report``."""
    if _too_young(name, shm_dir, min_age):
        report.young.append(name)
        return
    with ExitStack() as stack:
        # The port's semaphore first: a process opening the port holds it while it locks the lock file.
        if not stack.enter_context(_port_mutex(name, shm_dir)):
            report.busy.append(name)
            return
        locks = _lock_files(name, shm_dir)
        if not locks or not all(_take_lock(stack, path) for path in locks):
            report.in_use.append(name)
            return
        # The lock files go last, while their locks are still held.
        for path in sorted(name_files(name, shm_dir), key=lambda p: p in locks):
            try:
                path.unlink()
                report.removed.append(path.name)
            except FileNotFoundError:
                continue


def orphan_ports(shm_dir: Path = SHM_DIR, min_age: float = ORPHAN_MIN_AGE_S) -> list[str]:
    """Return the ports in ``shm_dir`` without a lock file whose files are all at least ``min_age`` s old."""
    try:
        entries = os.listdir(shm_dir)
    except OSError:
        return []
    now, found = time.time(), []
    for name in sorted({m.group("name") for m in map(PORT_FILE.match, entries) if m}):
        if _lock_files(name, shm_dir):
            continue
        try:
            ages = [now - path.stat().st_mtime for path in name_files(name, shm_dir)]
        except OSError:
            continue
        if ages and min(ages) >= min_age:
            found.append(name)
    return found


def mapped_files() -> set[str]:
    """Return the paths of the files that the processes this user may inspect map (``/proc/<pid>/maps``)."""
    mapped = set()
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/maps", encoding="utf-8", errors="replace") as maps:
                for line in maps:
                    parts = line.split(maxsplit=5)
                    if len(parts) == 6 and parts[5].startswith("/"):
                        mapped.add(parts[5].rstrip("\n").removesuffix(" (deleted)"))
        except OSError:  # gone, or not ours to read
            continue
    return mapped


def clean_orphan_ports(shm_dir: Path, report: ShmReport, min_age: float = ORPHAN_MIN_AGE_S) -> None:
    """Remove the orphaned ports of ``shm_dir`` that no process maps (see the module docstring)."""
    names = orphan_ports(shm_dir, min_age)
    if not names:
        return
    with ExitStack() as stack:
        held = [name for name in names if stack.enter_context(_port_mutex(name, shm_dir))]
        report.busy += [name for name in names if name not in held]
        mapped = mapped_files()  # after the semaphores: nobody maps one of these meanwhile
        for name in held:
            if str(shm_dir / name) in mapped or _lock_files(name, shm_dir):
                report.in_use.append(name)
                continue
            for path in name_files(name, shm_dir):
                try:
                    path.unlink()
                    report.removed.append(path.name)
                except FileNotFoundError:
                    continue
            report.orphans.append(name)


def clean_stale_shm(shm_dir: Path | str = SHM_DIR, min_age: float = MIN_AGE_S,
                    orphan_min_age: float = ORPHAN_MIN_AGE_S) -> ShmReport:
    """Remove every stale Fast DDS shared-memory name and orphaned port in ``shm_dir``; return what was done."""
    folder = Path(shm_dir)
    report = ShmReport()
    for name in shm_names(folder):
        try:
            clean_name(name, folder, report, min_age)
        except OSError:
            report.busy.append(name)
    try:
        clean_orphan_ports(folder, report, orphan_min_age)
    except OSError:
        pass  # whatever is left waits for the next cleaning
    return report


def stale_names(shm_dir: Path | str = SHM_DIR) -> list[str]:
    """Return the names in ``shm_dir`` nobody holds a lock on (whatever their age), without removing anything."""
    folder = Path(shm_dir)
    stale = []
    for name in shm_names(folder):
        with ExitStack() as stack:
            locks = _lock_files(name, folder)
            if locks and all(_take_lock(stack, path) for path in locks):
                stale.append(name)
    return stale


def clean_until_settled(shm_dir: Path | str = SHM_DIR, min_age: float = MIN_AGE_S,
                        timeout: float = MIN_AGE_S + 2.0) -> ShmReport:
    """Clean, and again while some names are too new to judge, until none is or ``timeout`` s pass.

    Returns the last pass's report with every pass's removals: for the end of a test session, when the
    last processes it killed died moments ago.
    """
    deadline = time.monotonic() + timeout
    removed: list[str] = []
    while True:
        report = clean_stale_shm(shm_dir, min_age)
        removed += report.removed
        if not report.young or time.monotonic() >= deadline:
            report.removed = removed
            return report
        time.sleep(0.25)

"""Fast DDS's shared-memory files in ``/dev/shm`` that dead participants leave behind.

With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps always adds the shared-memory
transport (an XML profile cannot take it away), and each participant then owns files there: a
data segment (``fastrtps_<16 hex digits>``), one port per locator it listens on
(``fastrtps_port<N>`` with its ``sem.fastrtps_port<N>_mutex``: ``N`` is a port of the run's
domain, ``7400 + 250 d + ...``, or of the pool below 7400 that all domains share), and a lock
file (``_el``, ``_sl``) beside each, which it holds (``flock``) while alive.  A participant
that exits cleanly removes its files; one ended by SIGKILL cannot, and every port it had opened
keeps a reference it never drops, so the port files of all its peers stay as well.

:func:`clean_stale_shm` removes such leftovers: the bringup after each run, and a node whose
bringup died on its way out (:class:`OrphanCleanup`).  Linux only; elsewhere nothing is done.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import re
import time
from pathlib import Path

#: Where Fast DDS keeps its shared-memory segments, ports and their locks on Linux.
SHM_DIR = Path("/dev/shm")
#: A lock file younger than this may belong to a participant being created right now (it makes
#: the lock file, then takes the lock): such a file and its segment are left alone.
SHM_CREATION_GRACE_S = 0.5
# RTPS port numbers of domain d: 7400 + 250 d + 0..249 (DDSI-RTPS 2.x, 9.6.1.1); the
# shared-memory ports below 7400 (7000 + participant index) are one pool for every domain.
_RTPS_BASE, _RTPS_GAIN = 7400, 250
_PORT_FILE = re.compile(r"^(?:sem\.)?fastrtps_port(\d+)(_el|_sl|_mutex)?$")
_SEGMENT_FILE = re.compile(r"^fastrtps_([0-9a-f]{16})(_el|_sl)?$")


def _lock_is_free(path: Path) -> bool:
    """Whether nobody holds the ``flock`` of a Fast DDS lock file (its owner is dead)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        return exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES)
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return True
    finally:
        os.close(fd)


def _stale(files: list[Path], since: float, now: float) -> bool:
    """A group of files (one segment or port with its locks) that no live process uses.

    With lock files: all free and old enough (the owner died: a zombie, whoever made it).
    Without: no listener is left, and the group is the run's, made at or after ``since``
    (``-inf`` for a port of the run's own domain).
    """
    try:
        stats = {path: path.stat() for path in files}
    except OSError:  # vanished meanwhile: its owner is cleaning it
        return False
    locks = [path for path in files if path.name.endswith(("_el", "_sl"))]
    if not locks:
        return min(st.st_ctime for st in stats.values()) >= since
    if any(now - stats[path].st_ctime < SHM_CREATION_GRACE_S for path in locks):
        return False
    return all(_lock_is_free(path) for path in locks)


def clean_stale_shm(domain_id: int, since: float, shm_dir: Path = SHM_DIR,
                    settle: bool = False) -> list[str]:
    """Remove the Fast DDS shared-memory files left by dead participants.

    What ``fastdds shm clean`` removes: segments and ports whose lock files (``_el``, ``_sl``)
    nobody holds, their owner having died; a live participant holds a lock on each of its
    segments and listening ports, so nothing in use is touched.  And what a killed peer's
    reference keeps after its owner closed it cleanly (a port without lock files): every
    such port of ``domain_id``, and those of the port pool below 7400 (common to all domains)
    made at or after ``since`` (a Unix time: the bringup's start).  Ports of other domains
    are left to their runs.

    Parameters
    ----------
    domain_id : int
        The run's ``ROS_DOMAIN_ID``.
    since : float
        When the run's first participant could have been created (Unix time, s).
    shm_dir : path
        Where the files are (Linux: ``/dev/shm``).
    settle : bool
        Once every process of the run is gone: a group whose locks are free but younger than
        ``SHM_CREATION_GRACE_S`` is then waited for (at most that long) and judged again,
        instead of being left.  A participant killed while it was being created leaves such
        a group; one of another run, being created right now, holds its locks by then.

    Returns
    -------
    list of str
        The names of the files removed.
    """
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return []
    groups: dict[tuple[str, str], list[Path]] = {}
    for name in names:
        port, segment = _PORT_FILE.match(name), _SEGMENT_FILE.match(name)
        key = ("port", port.group(1)) if port else ("segment", segment.group(1)) if segment \
            else None
        if key is not None:
            groups.setdefault(key, []).append(shm_dir / name)
    low = _RTPS_BASE + _RTPS_GAIN * domain_id
    now = time.time()
    removed: list[str] = []
    young = 0.0  # the longest a group with free locks has to age before it can be judged
    for (kind, ident), files in groups.items():
        own_domain = kind == "port" and low <= int(ident) < low + _RTPS_GAIN
        if not own_domain and (kind == "port" and int(ident) >= _RTPS_BASE):
            continue  # another domain's port: its run cleans it
        if kind == "segment" and not any(f.name.endswith("_el") for f in files):
            continue  # a segment without its lock file is not Fast DDS's to judge here
        if settle:
            young = max(young, _settling(files, now))
        if _stale(files, -math.inf if own_domain else since - 1.0, now):
            # The locks go last, so a participant never finds a segment without them.
            for path in sorted(files, key=lambda f: f.name.endswith(("_el", "_sl"))):
                try:
                    path.unlink()
                    removed.append(path.name)
                except FileNotFoundError:
                    pass
    if young > 0.0:
        time.sleep(young)
        removed += clean_stale_shm(domain_id, since, shm_dir)
    return removed


def _settling(files: list[Path], now: float) -> float:
    """How long until the youngest lock file of a group whose locks are all free is
    ``SHM_CREATION_GRACE_S`` old (0 if none is that young, or a lock is held)."""
    locks = [path for path in files if path.name.endswith(("_el", "_sl"))]
    try:
        ages = [now - path.stat().st_ctime for path in locks]
    except OSError:
        return 0.0
    if not ages or min(ages) >= SHM_CREATION_GRACE_S or not all(map(_lock_is_free, locks)):
        return 0.0
    return SHM_CREATION_GRACE_S - min(ages) + 0.01


def process_start_time(pid: int) -> float:
    """When process ``pid`` started (Unix time, s, to the second); 0.0 if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        return boot + float(stat[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError, StopIteration):
        return 0.0


def _process_state(pid: int) -> str:
    """The state letter of process ``pid`` (``R``, ``S``, ``Z``...), ``''`` if it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return ""


class OrphanCleanup:
    """In a node: remember the parent (the bringup); if it is gone when the node exits, remove
    the run's stale shared-memory files, since the dead bringup cannot (it left its own too).

    Each node does it after its own shutdown, so the last one to stop finds every other
    participant of the run dead and leaves nothing behind.
    """

    #: How long to wait for a dying bringup to be gone entirely (its participant's locks with
    #: it) before cleaning.
    PARENT_GONE_S = 2.0

    def __init__(self) -> None:
        self.parent = os.getppid()
        self.since = process_start_time(self.parent)

    def orphaned(self) -> bool:
        """The bringup is gone, or going: the parent-death signal comes when its main thread
        exits, while its other threads (and its DDS participant) may still be there."""
        return os.getppid() != self.parent or _process_state(self.parent) in ("", "Z", "X")

    def clean(self) -> list[str]:
        domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not self.orphaned() or not domain.isdigit():
            return []
        deadline = time.monotonic() + self.PARENT_GONE_S
        while os.getppid() == self.parent and time.monotonic() < deadline:
            time.sleep(0.02)
        return clean_stale_shm(int(domain), self.since)

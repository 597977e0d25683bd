"""Process environments that keep every gra-sil ROS graph on its own DDS domain.

Each run (and each test that starts nodes) gets one ``ROS_DOMAIN_ID`` that no other run on this
machine uses, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` so that discovery never leaves the
loopback interface, and the Fast DDS middleware named explicitly.

Domain ids are leased with an exclusive ``flock`` on one file per id under
:data:`DEFAULT_LOCK_DIR`; the lock lives as long as the open file descriptor, so a crashed run
frees its id automatically. Ids whose DDS port block already has a bound UDP port are skipped as
well, which also avoids graphs started by hand outside this module.  An id the user chose
(``ROS_DOMAIN_ID``, ``--domain``) takes the same lock (:func:`claim_domain_id`), so two runs on
one explicit id cannot both start; the lock file names its holder (pid, and what it runs).

Limits worth knowing:

* Valid ids are 1..232. Id 0 is everybody's default and is refused; above 232 the RTPS port
  formula ``7400 + 250 * id`` leaves the 16-bit port space.
* With ``LOCALHOST`` discovery Fast DDS probes a fixed list of participant ports, so only about
  32 participants (one per ROS context, i.e. per process here) per domain see each other.

This module does not import rclpy: it only prepares environments for processes that will.
"""

from __future__ import annotations

import errno
import fcntl
import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path

DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 232
#: Default range searched by :func:`pick_domain_id`; ids below it are left for people's own use.
DEFAULT_DOMAIN_RANGE: tuple[int, int] = (100, 232)
DEFAULT_LOCK_DIR = Path("/tmp/gra-sil-domains")
RMW_IMPLEMENTATION = "rmw_fastrtps_cpp"
#: Fast DDS profile file of gra-sil processes (a 50 ms reliable-writer heartbeat; see the file).
FASTDDS_PROFILES = Path(__file__).resolve().parent / "data" / "fastdds_profiles.xml"
#: The variable Fast DDS 2.x reads its default profile file from.
FASTDDS_PROFILES_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: One BLAS (and OpenMP) thread, unless the user's environment says otherwise: the solves are
#: small (threads only contend), and results then do not depend on the thread count, so the
#: loop, the graph and replays agree to the last bit.
BLAS_THREADS: dict[str, str] = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def default_blas_threads(env: MutableMapping[str, str]) -> None:
    """Set :data:`BLAS_THREADS` in ``env`` (``os.environ`` or a child's environment) where it
    does not set them already; before numpy is imported, for ``os.environ``."""
    for name, value in BLAS_THREADS.items():
        env.setdefault(name, value)
DISCOVERY_RANGES: tuple[str, ...] = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")

# RTPS well-known ports (DDSI-RTPS 2.x, 9.6.1.1): port base PB=7400 and domain gain DG=250.
_RTPS_PORT_BASE = 7400
_RTPS_DOMAIN_GAIN = 250

# Leases taken by isolated_env() on behalf of the whole process; kept referenced so the locks
# stay held until the interpreter exits.
_PROCESS_LEASES: list[DomainLease] = []


class DomainError(ValueError):
    """A ROS domain id is out of range, or no free id could be leased."""


def validate_domain_id(domain_id: object) -> int:
    """Return ``domain_id`` as an int after checking it lies in 1..232.

    Parameters
    ----------
    domain_id : object
        An int or a decimal string (as found in ``ROS_DOMAIN_ID``).

    Raises
    ------
    DomainError
        If it is not an integer, is 0, or exceeds 232 (``7400 + 250 * id + 249 > 65535``).
    """
    if isinstance(domain_id, bool):
        raise DomainError(f"ROS domain id must be an integer, got {domain_id!r}")
    try:
        value = int(str(domain_id).strip()) if isinstance(domain_id, str) else int(domain_id)
    except (TypeError, ValueError):
        raise DomainError(f"ROS domain id must be an integer, got {domain_id!r}") from None
    if isinstance(domain_id, float) and domain_id != value:
        raise DomainError(f"ROS domain id must be an integer, got {domain_id!r}")
    if value == 0:
        raise DomainError(
            "ROS domain id 0 is the shared default; gra-sil runs need an id in "
            f"{DOMAIN_ID_MIN}..{DOMAIN_ID_MAX}"
        )
    if not DOMAIN_ID_MIN <= value <= DOMAIN_ID_MAX:
        raise DomainError(
            f"ROS domain id {value} is outside {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX} "
            "(higher ids map to UDP ports above 65535)"
        )
    return value


def domain_ports(domain_id: int) -> range:
    """UDP ports the RTPS port mapping reserves for one domain.

    ``[PB + DG * d, PB + DG * (d + 1))`` with ``PB = 7400`` and ``DG = 250`` (DDSI-RTPS 9.6.1.1);
    every participant of the domain binds its discovery and user ports inside this block.
    """
    d = validate_domain_id(domain_id)
    start = _RTPS_PORT_BASE + _RTPS_DOMAIN_GAIN * d
    return range(start, min(start + _RTPS_DOMAIN_GAIN, 65536))


def _bound_udp_ports() -> set[int]:
    """Local UDP ports bound on this machine, from ``/proc/net/udp{,6}`` (empty if unreadable)."""
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table, encoding="ascii") as fh:
                next(fh, None)
                for line in fh:
                    parts = line.split()
                    if len(parts) > 1 and ":" in parts[1]:
                        ports.add(int(parts[1].rsplit(":", 1)[1], 16))
        except OSError:
            continue
    return ports


class DomainLease(int):
    """A leased ROS domain id: an ``int`` that also holds the lock reserving it.

    Use it wherever the id is needed (``isolated_env(lease)``); call :meth:`release` or use it
    as a context manager to give the id back. Dropping the last reference or exiting the process
    also frees it, because the lock belongs to the open file descriptor.
    """

    def __new__(cls, domain_id: int, fd: int, path: Path) -> DomainLease:
        lease = super().__new__(cls, domain_id)
        lease._fd = fd
        lease.path = path
        return lease

    @property
    def domain_id(self) -> int:
        """The id as a plain int."""
        return int(self)

    @property
    def held(self) -> bool:
        """True until :meth:`release` is called."""
        return self._fd is not None

    def release(self) -> None:
        """Unlock the id (idempotent). The lock file stays: unlinking it would race new lessees."""
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()

    def __repr__(self) -> str:
        state = "held" if self.held else "released"
        return f"DomainLease({int(self)}, {state})"

    def __str__(self) -> str:
        # The plain number, so str(lease) and f"{lease}" work as environment values.
        return int.__repr__(self)


def _lock_path(domain_id: int, lock_dir: Path) -> Path:
    return lock_dir / f"domain-{domain_id:03d}.lock"


def _try_lock(domain_id: int, lock_dir: Path, note: str = "") -> DomainLease | None:
    path = _lock_path(domain_id, lock_dir)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except PermissionError:  # another user's lock file: that id is not ours to use
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return None
        raise
    # The holder's pid and what it runs, for the message of a refused claim and for people
    # inspecting the directory; the lock is the truth.
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()} {' '.join(note.split())}".rstrip().encode() + b"\n")
    return DomainLease(domain_id, fd, path)


def lock_holder(domain_id: int, lock_dir: str | os.PathLike[str] | None = None
                ) -> tuple[int | None, str]:
    """``(pid, note)`` written by the last holder of an id's lock (``(None, '')`` if unknown)."""
    directory = Path(lock_dir) if lock_dir is not None else DEFAULT_LOCK_DIR
    try:
        text = _lock_path(validate_domain_id(domain_id), directory).read_text(errors="replace")
    except OSError:
        return None, ""
    pid, _, note = text.strip().partition(" ")
    return (int(pid) if pid.isdigit() else None), note.strip()


def claim_domain_id(
    domain_id: object, *, note: str = "", lock_dir: str | os.PathLike[str] | None = None,
) -> DomainLease | None:
    """Take the lock of an id the user chose, as :func:`pick_domain_id` does for a free one.

    Parameters
    ----------
    domain_id : int or str
        The id, checked by :func:`validate_domain_id`.
    note : str
        What the caller runs (e.g. the bag), written into the lock file after its pid.
    lock_dir : path, optional
        Directory of the lock files; default :data:`DEFAULT_LOCK_DIR`.

    Returns
    -------
    DomainLease or None
        The lease; ``None`` when this process or its parent already holds the lock (a parent
        that leased the id for this process, as ``gra-sil reproduce`` and the tests do).

    Raises
    ------
    DomainError
        If the id is invalid, or another process holds it (named by pid and note).
    """
    d = validate_domain_id(domain_id)
    directory = Path(lock_dir) if lock_dir is not None else DEFAULT_LOCK_DIR
    directory.mkdir(mode=0o777, parents=True, exist_ok=True)
    lease = _try_lock(d, directory, note)
    if lease is not None:
        return lease
    pid, what = lock_holder(d, directory)
    if pid is not None and pid in (os.getpid(), os.getppid()):
        return None
    holder = f"process {pid}" if pid is not None else "another process"
    detail = f" ({what})" if what else ""
    raise DomainError(
        f"ROS_DOMAIN_ID={d} is in use by {holder}{detail}, which holds "
        f"{_lock_path(d, directory)}; wait for it to end or choose another id"
    )


def domain_has_participants(domain_id: int) -> bool:
    """Whether a UDP port of the domain's RTPS block is bound here (some participant is on it)."""
    ports = _bound_udp_ports()
    return any(p in ports for p in domain_ports(domain_id))


def pick_domain_id(
    low: int = DEFAULT_DOMAIN_RANGE[0],
    high: int = DEFAULT_DOMAIN_RANGE[1],
    *,
    lock_dir: str | os.PathLike[str] | None = None,
    check_ports: bool = True,
    note: str = "",
) -> DomainLease:
    """Lease a domain id in ``low..high`` (inclusive) that no other process here is using.

    The search starts at an offset derived from the pid so that concurrent runs rarely contend
    for the same lock, and takes the first id whose lock file can be locked exclusively (and,
    with ``check_ports``, whose RTPS port block has no bound UDP port).

    Parameters
    ----------
    low, high : int
        Inclusive bounds, each in 1..232, ``low <= high``.
    lock_dir : path, optional
        Directory of the lock files; default :data:`DEFAULT_LOCK_DIR`. Every cooperating
        process must use the same one.
    check_ports : bool
        Also skip ids whose ports are bound by processes that do not use these locks.
    note : str
        What the caller runs, written into the lock file after its pid.

    Returns
    -------
    DomainLease
        The id (an int) holding its lock until released.

    Raises
    ------
    DomainError
        If the bounds are invalid or every id in the range is taken.
    """
    lo = validate_domain_id(low)
    hi = validate_domain_id(high)
    if lo > hi:
        raise DomainError(f"empty domain id range {lo}..{hi}")
    directory = Path(lock_dir) if lock_dir is not None else DEFAULT_LOCK_DIR
    directory.mkdir(mode=0o777, parents=True, exist_ok=True)
    busy_ports = _bound_udp_ports() if check_ports else set()
    span = hi - lo + 1
    start = os.getpid() % span
    for i in range(span):
        candidate = lo + (start + i) % span
        if busy_ports and any(p in busy_ports for p in domain_ports(candidate)):
            continue
        lease = _try_lock(candidate, directory, note)
        if lease is not None:
            return lease
    raise DomainError(f"no free ROS domain id in {lo}..{hi} (locks under {directory})")


def isolated_env(
    domain_id: int | None = None,
    base: Mapping[str, str] | None = None,
    *,
    discovery_range: str = "LOCALHOST",
) -> dict[str, str]:
    """A copy of an environment set up for one isolated gra-sil ROS graph.

    The domain id is, in order: ``domain_id`` if given; else the base environment's
    ``ROS_DOMAIN_ID`` if it is set and non-zero; else a free id leased with
    :func:`pick_domain_id` and held until this process exits. Pass every process of a run the
    same returned mapping.

    Parameters
    ----------
    domain_id : int, optional
        Explicit id in 1..232 (a :class:`DomainLease` works too).
    base : mapping, optional
        Environment to copy; default ``os.environ``.
    discovery_range : str
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``; keep ``LOCALHOST`` unless the graph must span hosts.

    Returns
    -------
    dict
        With ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and ``RMW_IMPLEMENTATION`` set,
        the deprecated ``ROS_LOCALHOST_ONLY`` removed (it would override the range), and
        ``FASTRTPS_DEFAULT_PROFILES_FILE`` pointing at :data:`FASTDDS_PROFILES` unless the base
        environment names a profile file of its own.

    Raises
    ------
    DomainError
        If the id (given or inherited) is invalid, or the discovery range is unknown.
    """
    env = dict(os.environ if base is None else base)
    if discovery_range not in DISCOVERY_RANGES:
        raise DomainError(
            f"unknown discovery range {discovery_range!r}; expected one of {DISCOVERY_RANGES}"
        )
    if domain_id is not None:
        chosen = validate_domain_id(domain_id)
    else:
        inherited = env.get("ROS_DOMAIN_ID", "").strip()
        if inherited.lstrip("0"):
            chosen = validate_domain_id(inherited)
        else:
            lease = pick_domain_id()
            _PROCESS_LEASES.append(lease)
            chosen = int(lease)
    env["ROS_DOMAIN_ID"] = str(chosen)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    env["RMW_IMPLEMENTATION"] = RMW_IMPLEMENTATION
    env.pop("ROS_LOCALHOST_ONLY", None)
    if not env.get(FASTDDS_PROFILES_VAR):
        env[FASTDDS_PROFILES_VAR] = str(FASTDDS_PROFILES)
    return env

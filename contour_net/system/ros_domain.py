"""ROS domains of their own: systems on one machine that cannot hear each other by accident.

Nodes on one ROS domain hear each other, so two demos (or two test runs) side by side would
drive each other's antennas. ``DomainLease`` takes a domain id no other lease on this machine
holds: an exclusive ``flock`` on ``<runtime dir>/contour_net-domains/<id>.lock``, held for as long
as the lease is open and released by the kernel when its process dies, however it dies — so a
killed supervisor leaves no stale claim. The ids come from 1-101: the ones ROS documents as safe
on Linux with the default ephemeral ports, without the default 0 that every other ROS program
uses.

``contour-net demo`` and ``up`` (with ``domain_id: own`` in the system file) and every test that
starts processes take a lease unless the user set ``ROS_DOMAIN_ID``; what they chose is printed
first, so a user can join with their own tools.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
import time
from pathlib import Path

DOMAIN_IDS = range(1, 102)
VARIABLE = 'ROS_DOMAIN_ID'


def lock_dir() -> Path:
    base = os.environ.get('XDG_RUNTIME_DIR') or tempfile.gettempdir()
    path = Path(base) / f'contour_net-domains-{os.getuid()}'
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    return path


class DomainLease:
    """An exclusive claim on one domain id among the leases of this machine (see the module)."""

    _next_start = None              # where the next lease of this process starts looking

    def __init__(self, ids=DOMAIN_IDS):
        ids = list(ids)
        if DomainLease._next_start is None:
            DomainLease._next_start = os.getpid() % len(ids)   # processes started together look apart
        start = DomainLease._next_start
        directory = lock_dir()
        for k in range(len(ids)):
            candidate = ids[(start + k) % len(ids)]
            handle = open(directory / f'{candidate}.lock', 'a+')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            if system_on(candidate) is not None:       # a system runs there on a domain it chose
                handle.close()
                continue
            handle.seek(0)
            handle.truncate()
            handle.write(f'{os.getpid()}\n')
            handle.flush()
            self.domain_id, self._handle = candidate, handle
            # the next lease moves on, so a domain a test just used (its killed participants may
            # linger in discovery for seconds) is not the next test's
            DomainLease._next_start = (start + k + 1) % len(ids)
            return
        raise RuntimeError(f'every ROS domain id {ids[0]}-{ids[-1]} is leased on this machine '
                           f'({directory}); set {VARIABLE} yourself')

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()          # closing the file releases the lock
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def user_domain() -> int | None:
    """The domain the user chose with ROS_DOMAIN_ID, or None; a value that is not an id is refused."""
    text = os.environ.get(VARIABLE, '').strip()
    if not text:
        return None
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise ValueError(f'{VARIABLE}={text!r} is not a ROS domain id (0-232)')
    return int(text)


class DomainTaken(RuntimeError):
    """Another system of this machine runs on the domain; the message names it."""


def _system_lock(domain_id: int) -> Path:
    return lock_dir() / f'{domain_id}.system.lock'


def system_on(domain_id: int) -> str | None:
    """Who holds the system claim on a domain of this machine ('pid system'), or None."""
    try:
        handle = open(_system_lock(domain_id), 'a+')
    except OSError:
        return None
    with handle:
        if not _locked(handle):
            return _holder(handle)
        fcntl.flock(handle, fcntl.LOCK_UN)
        return None


def _locked(handle, within_s: float = 0.0) -> bool:
    """Take the exclusive lock on ``handle``'s file, trying for ``within_s``: a lease that looks
    whether a domain is claimed (system_on) holds the lock for a moment, which must not refuse a claim."""
    deadline = time.monotonic() + within_s
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)


def _holder(handle, within_s: float = 2.0) -> str:
    """What the holder of a claim wrote in its file ('pid system'). It writes just after it took the
    lock, so a claim refused at that moment waits for the line (within_s at most)."""
    deadline = time.monotonic() + within_s
    while True:
        handle.seek(0)
        text = handle.read().strip()
        if (text and _alive(text.split()[0])) or time.monotonic() >= deadline:
            return text or 'a process'
        time.sleep(0.01)               # not written yet, or a killed holder's line not yet replaced


def _alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:        # alive, another user's
        pass
    return True


class SystemClaim:
    """One supervised system a domain, on this machine: an exclusive ``flock`` on
    ``<id>.system.lock`` beside the leases' locks, taken before any node starts and held while the
    system runs, so of two systems started together on one domain the second is refused at once,
    naming the first (``DomainTaken``). The kernel drops it however the process ends.

    A file of its own, not the lease's: a test (or a user) that leased a domain for the systems it
    starts must not be refused by its own lease; a lease skips a domain with a claim on it."""

    def __init__(self, domain_id: int, owner: str):
        self.domain_id = domain_id
        handle = open(_system_lock(domain_id), 'a+')
        if not _locked(handle, within_s=0.2):
            holder = _holder(handle)
            handle.close()
            raise DomainTaken(f'ROS domain {domain_id} already runs a system of this machine (supervisor pid '
                              f'{holder}); its nodes and these would hear each other') from None
        handle.seek(0)
        handle.truncate()
        handle.write(f'{os.getpid()} {owner}\n')
        handle.flush()
        self._handle = handle

    def close(self) -> None:
        if self._handle is not None:
            self._handle.truncate(0)       # no holder named any more (a killed one's line is read as stale)
            self._handle.close()           # closing the file releases the lock
            self._handle = None

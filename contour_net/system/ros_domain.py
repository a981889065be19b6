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

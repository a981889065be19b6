"""Exec a node so that it dies with its supervisor:
``python -m contour_net.system.supervised_child PID [--keep-signals-held] -- CMD...``.

The supervisor starts every child through this shim. On Linux it asks the kernel for
SIGTERM when the parent dies (prctl PR_SET_PDEATHSIG), checks that the parent is still the
supervisor (it may have died before the request took effect), then replaces itself with
the node's command, which keeps the request. So even a supervisor killed with SIGKILL leaves
no orphan: each node gets SIGTERM, which rclpy turns into a clean shutdown (the node's main,
``node_shell.run``, stops on it).

The supervisor spawns this shim with SIGINT and SIGTERM blocked (``stop_signals``), so a stop
during its start-up waits. With ``--keep-signals-held`` (this package's own programs, which
unblock them once they can act on them) the mask is kept across the exec; otherwise they are
unblocked first and the program gets its signals as usual.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys

from contour_net.stop_signals import release_held_stop_signals

PR_SET_PDEATHSIG = 1


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    keep_held = len(argv) > 1 and argv[1] == '--keep-signals-held'
    if keep_held:
        argv = argv[:1] + argv[2:]
    if len(argv) < 3 or argv[1] != '--':
        print('usage: python -m contour_net.system.supervised_child SUPERVISOR_PID [--keep-signals-held] -- '
              'COMMAND [ARGS...]', file=sys.stderr)
        return 2
    supervisor, command = int(argv[0]), argv[2:]
    if sys.platform.startswith('linux'):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            print(f'supervised_child: prctl failed: {os.strerror(ctypes.get_errno())}', file=sys.stderr)
            return 1
    if os.getppid() != supervisor:
        return 1                       # the supervisor is already gone: do not start at all
    if not keep_held:
        release_held_stop_signals()
    try:
        os.execvp(command[0], command)
    except OSError as exc:
        print(f'supervised_child: cannot run {command[0]}: {exc.strerror}', file=sys.stderr)
        return 127


if __name__ == '__main__':
    raise SystemExit(main())

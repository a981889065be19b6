"""SIGINT and SIGTERM as a request to stop, never as an exception thrown into the middle of a call.

Why not Python's default: SIGINT raises KeyboardInterrupt wherever the main thread happens to
be (an import, a C++ executor converting a message for a callback, a file write), and rclpy's
own handler shuts the context down from its signal thread while the main thread may be using
it: both turn a requested stop into a traceback now and then (issue 11). With ``StopSignals``
a signal only sets a flag, and its owner stops where stopping is safe.

The handler takes no lock. Python runs a handler in the main thread between two bytecodes, so
it may run while that thread is inside ``threading.Event.wait`` holding the event's own
(non-reentrant) lock: a handler that called ``Event.set`` there waited for itself forever (the
supervisor hung so in CI's Ctrl-C soak: SIGINT at 1.95 s, its stack in ``Event.wait`` ->
``_handle`` -> ``Event.set``). So the handler writes a byte to a pipe, and a thread of the
``StopSignals`` sets the event and calls ``on_stop`` from there.

Held signals: the supervisor starts this package's processes with SIGINT and SIGTERM blocked
(``held_stop_signals`` around the spawn; a blocked mask survives fork and exec), so a stop that
arrives while Python starts and imports stays pending. Entering ``StopSignals`` unblocks them,
and a pending one is delivered to its handler at once. Stdlib only: the core may use it.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _install(handler) -> dict:
    """``handler`` for both stop signals; returns the previous ones, for ``restore_handlers``."""
    return {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}


def restore_handlers(previous: dict) -> None:
    """Put back the handlers an ``_install`` (e.g. ``leave_quietly_on_stop``) returned."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)



class StopSignals:
    """While entered, SIGINT/SIGTERM set ``requested`` (and call ``on_stop``) instead of raising.

    Must be entered in the main thread (Python's rule for handlers). The previous handlers come
    back on exit, so in-process callers (tests) keep their Ctrl-C. ``on_stop`` runs in this
    object's thread, soon after the signal, never inside the signal handler.
    """

    def __init__(self, on_stop=None):
        self._event = threading.Event()
        self._on_stop = on_stop
        self._previous = {}
        self._signalled = False         # set by the handler itself, for ``requested`` at once
        self._wake = None               # (read fd, write fd): the handler's only way to the thread
        self._thread = None
        self.received = None            # the first signal, as signal.Signals

    def _handle(self, signum, _frame) -> None:
        # No lock here (see the module docstring): attributes and one write to a pipe.
        if self.received is None:
            self.received = signal.Signals(signum)
        self._signalled = True
        try:
            os.write(self._wake[1], b's')
        except OSError:                 # the pipe is full: the thread has wake-ups enough
            pass

    def _relay(self) -> None:
        """The thread: each byte from the handler sets the event and calls ``on_stop``; an empty
        read (the write end closed on exit) ends it."""
        while os.read(self._wake[0], 1):
            self._event.set()
            if self._on_stop is not None:
                self._on_stop()

    def __enter__(self) -> 'StopSignals':
        self._wake = os.pipe()
        os.set_blocking(self._wake[1], False)
        self._thread = threading.Thread(target=self._relay, name='stop-signals', daemon=True)
        self._thread.start()
        self._previous = _install(self._handle)
        release_held_stop_signals()                # a held, pending stop arrives now
        return self

    def __exit__(self, *_exc) -> None:
        restore_handlers(self._previous)
        os.close(self._wake[1])                    # the relay reads what is left, then ends
        self._thread.join()
        os.close(self._wake[0])

    @property
    def requested(self) -> bool:
        return self._signalled or self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Sleep until a stop is requested or ``timeout`` passes; True if requested."""
        return self._event.wait(timeout) or self._signalled


@contextlib.contextmanager
def held_stop_signals():
    """Block SIGINT/SIGTERM in this thread for the block: a child spawned inside starts with them
    held. A signal to this process meanwhile stays pending and arrives when the block ends."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def release_held_stop_signals() -> None:
    """Unblock the stop signals: on entering StopSignals, and in a process about to exec a
    program that does not enter it, so the program gets them as usual."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


@contextlib.contextmanager
def signals_set(event: threading.Event):
    """For a job that also runs in-process (bag record, bag play): in the main thread, SIGINT and
    SIGTERM set ``event`` while the block runs; in another thread (a test's), nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    with StopSignals(on_stop=event.set) as signals:
        yield signals


def _leave(_signum, _frame):
    raise SystemExit(0)


def leave_quietly_on_stop() -> dict:
    """Until a StopSignals takes over: SIGINT/SIGTERM end the process at once, exit 0, no traceback.
    For a node process's start-up (its imports), which holds nothing a stop could lose."""
    return _install(_leave)


@contextlib.contextmanager
def leaving_quietly_on_stop():
    """``leave_quietly_on_stop`` for the block only (the command line's imports); the previous
    handlers come back after it, so a long job's Ctrl-C still ends it the way it expects."""
    previous = leave_quietly_on_stop()
    try:
        yield
    finally:
        restore_handlers(previous)

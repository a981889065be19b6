"""StopSignals: a stop signal sets a flag and never waits for a lock its own thread holds."""
import os
import subprocess
import sys
import textwrap

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The signal lands while the main thread holds each event's own lock, as it does for a moment
# inside Event.wait (the supervisor's poll): the handler runs there, between two bytecodes.
LANDS_INSIDE_THE_EVENTS_LOCK = textwrap.dedent('''
    import os, signal, threading
    from contour_net.stop_signals import StopSignals
    stopped = threading.Event()
    with StopSignals(on_stop=stopped.set) as stop:
        for lock in (stop._event._cond, stopped._cond):
            with lock:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(100000):
                    pass
        assert stop.requested and stop.wait(30) and stopped.wait(30)
        print('stopped by', stop.received.name)
''')


def test_a_stop_that_lands_while_the_main_thread_holds_the_events_lock_still_stops():
    proc = subprocess.run([sys.executable, '-c', LANDS_INSIDE_THE_EVENTS_LOCK], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == 'stopped by SIGINT'


def test_every_signal_calls_on_stop_and_the_previous_handler_comes_back():
    code = textwrap.dedent('''
        import os, signal, threading
        from contour_net.stop_signals import StopSignals
        calls = []
        before = signal.getsignal(signal.SIGTERM)
        third = threading.Event()
        def on_stop():
            calls.append(1)
            if len(calls) == 3:
                third.set()
        with StopSignals(on_stop=on_stop) as stop:
            assert not stop.requested and not stop.wait(0.01)
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGINT):
                os.kill(os.getpid(), sig)
            assert third.wait(30)
        assert signal.getsignal(signal.SIGTERM) is before
        print(stop.received.name, len(calls), threading.active_count())
    ''')
    proc = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.split() == ['SIGTERM', '3', '1']        # the first signal; its thread is gone

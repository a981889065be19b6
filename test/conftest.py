import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402


# -- the quick part of the suite (make test-quick) -------------------------------------------------
# Modules whose tests run whole systems, processes, hardware emulation or experiments: slow, so
# `make test-quick` (-m "not slow") leaves them out; `make test` runs everything. One in-process
# node test stays in the quick part (QUICK_ANYWAY).
SLOW_MODULES = ('test_bag_live', 'test_bag_storage', 'test_cli', 'test_colcon_build', 'test_composition',
                'test_dataset', 'test_determinism', 'test_dynamixel', 'test_dynamixel_pair', 'test_isolation',
                'test_nodes', 'test_nodes_processes', 'test_pair', 'test_pair_nodes', 'test_parallel', 'test_soak',
                'test_sensing', 'test_supervisor', 'test_world3d')
QUICK_ANYWAY = ('test_lockstep_ros_run_equals_offline_core_run[3-3-False-False]',)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__.rpartition('.')[2] in SLOW_MODULES and item.name not in QUICK_ANYWAY:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope='session')
def small_3d():
    """24 traced 3D scans (8 per class), shared by the classifier, dataset and evaluation tests."""
    from contour_net.experiments.dataset import generate_dataset
    from contour_net.model.params import default_params
    return generate_dataset(3, 8, default_params(3), seed=5, workers=2)


@pytest.fixture(scope='session')
def small_2d():
    from contour_net.experiments.dataset import generate_dataset
    from contour_net.model.params import default_params
    return generate_dataset(2, 5, default_params(2), seed=5, workers=1)


# -- a ROS domain of its own for every test, and no process left behind ------------------------------
TEST_MARK = 'CONTOUR_NET_TEST'          # in the environment of everything a test starts
LEFTOVER_WAIT_S = 10.0                  # a process a test stopped may still be on its way out


# Kept for the whole pytest session by design, whichever test started them first: joblib's
# reusable loky worker pool (with its resource tracker) and multiprocessing's resource tracker.
SESSION_HELPERS = (b'joblib.externals.loky', b'multiprocessing.resource_tracker')


def _pool_of_this_session(pid: str) -> bool:
    """Whether ``pid`` is one of SESSION_HELPERS: not a process a test left behind."""
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as handle:
            command = handle.read()
    except OSError:
        return False
    return any(helper in command for helper in SESSION_HELPERS)


def _environ_of(pid: str, tries: int = 50) -> bytes:
    """A process's environment block; one caught inside execve reads as empty for that moment
    (its memory is being replaced), so it is read again, a few milliseconds apart."""
    import time
    for _ in range(tries):
        with open(f'/proc/{pid}/environ', 'rb') as handle:
            environ = handle.read()
        if environ:
            return environ
        time.sleep(0.002)
    return environ


def _processes_marked(mark: str) -> list:
    """Pids whose environment (as exec'd) carries ``TEST_MARK=mark``: what this test started,
    and what that started in turn."""
    needle = f'{TEST_MARK}={mark}'.encode() + b'\0'
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            environ = _environ_of(entry) + b'\0'
            with open(f'/proc/{entry}/stat', 'rb') as handle:
                zombie = handle.read().rsplit(b')', 1)[1].split()[0] == b'Z'
        except OSError:
            continue                     # gone meanwhile, or not ours to read
        if not zombie and (b'\0' + needle in b'\0' + environ) and not _pool_of_this_session(entry):
            found.append(int(entry))
    return found


@pytest.fixture(autouse=True)
def ros_domain(request, monkeypatch):
    """Every test runs on a ROS domain no other test (of this run or another) holds, and fails if
    it leaves a process running."""
    import time

    from contour_net.system.ros_domain import DomainLease
    with DomainLease() as lease:
        mark = f'{os.getpid()}-{lease.domain_id}-{time.monotonic_ns()}'
        monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
        # discovery on this machine only, where the domain claim keeps two systems apart: a supervisor
        # then needs no 3.5 s look for another machine's nodes (docs/SUPERVISOR.md)
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        monkeypatch.setenv(TEST_MARK, mark)
        yield lease.domain_id
        deadline = time.monotonic() + LEFTOVER_WAIT_S
        left = _processes_marked(mark)
        while left and time.monotonic() < deadline:
            time.sleep(0.1)
            left = _processes_marked(mark)
        named = [f'{pid} ({_command_line(pid)})' for pid in left]
        for pid in left:
            try:
                os.kill(pid, 9)
            except OSError:
                pass
        if left:
            pytest.fail(f'{request.node.nodeid} left processes running (killed now): {", ".join(named)}',
                        pytrace=False)


def _command_line(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as handle:
            return handle.read().replace(b'\0', b' ').decode(errors='replace').strip()[:200]
    except OSError:
        return 'gone'

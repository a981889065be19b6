"""contour_net.experiments.parallel: the same results here, on local processes and on a Dask cluster."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from contour_net.experiments.parallel import capacity, compute_on, run_tasks, where

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.dirname(sys.executable)


def _square_and_pid(k):
    return k * k, os.getpid()


def test_tasks_come_back_in_task_order_from_other_processes():
    seen = []
    with compute_on(workers=2):
        assert capacity() == 2 and where() == '2 local processes'
        results = run_tasks(_square_and_pid, [(k,) for k in range(8)], progress=seen.append,
                            sizes=list(range(1, 9)))
    assert [r for r, _ in results] == [k * k for k in range(8)]
    assert os.getpid() not in {pid for _, pid in results}          # they ran elsewhere
    assert sorted(seen) == list(range(1, 9))                        # progress: each task's size once
    assert capacity() == 1 and run_tasks(_square_and_pid, [(3,)])[0] == (9, os.getpid())   # back to here


def _reporting(k, report):
    for _ in range(3):
        report(2)                 # 6 reported of a size of 5: the excess is dropped
    return os.getpid()


@pytest.mark.parametrize('workers', [1, 2])
def test_a_long_task_reports_progress_while_it_runs_and_never_more_than_its_size(workers):
    seen = []
    with compute_on(workers=workers):
        pids = run_tasks(_reporting, [(k,) for k in range(4)], progress=seen.append, sizes=[5] * 4, reports=True)
    assert sum(seen) == 20 and max(seen) <= 2          # in the task's own steps, not one lump at its end
    assert (os.getpid() in pids) == (workers == 1)


def test_a_refused_worker_count_is_named():
    with pytest.raises(ValueError, match='workers must be >= 1'):
        with compute_on(workers=0):
            pass


def _spawn(*args, log):
    return subprocess.Popen([os.path.join(BIN, 'dask'), *args], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(procs):
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _evaluate(tmp_path, *place):
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'evaluate', '--dims', '3', '--quick', '--json',
                           '--no-progress', '--out-dir', str(tmp_path), *place],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_evaluate_quick_on_a_dask_cluster_gives_the_local_accuracies(tmp_path):
    """A scheduler and two workers, each its own process as `dask scheduler` / `dask worker` start
    them; `contour-net evaluate --quick` sends its dataset chunks and its fits there and must get
    the accuracies of the run on local processes, to the last digit (and the local run reports
    the three algorithms of figure 11 and draws it)."""
    from distributed import Client
    address_file = tmp_path / 'scheduler.json'
    log = open(tmp_path / 'dask.log', 'w')
    procs = [_spawn('scheduler', '--scheduler-file', str(address_file), '--host', '127.0.0.1', '--port', '0',
                    '--no-dashboard', log=log)]
    try:
        deadline = time.monotonic() + 120
        while not (address_file.exists() and address_file.stat().st_size) and time.monotonic() < deadline:
            assert procs[0].poll() is None, (tmp_path / 'dask.log').read_text()
            time.sleep(0.1)
        address = json.loads(address_file.read_text())['address']
        for name in ('w1', 'w2'):
            procs.append(_spawn('worker', '--scheduler-file', str(address_file), '--nthreads', '1', '--name', name,
                                '--no-dashboard', log=log))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=180)
        on_cluster = _evaluate(tmp_path / 'cluster', '--scheduler', address)
        with Client(address, timeout=60) as client:
            executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
        assert len(executed) == 2 and all(count > 0 for count in executed.values()), executed   # both did work
    finally:
        _stop(procs)
        log.close()
    here = _evaluate(tmp_path / 'local', '--workers', '2')
    assert on_cluster['computed_on'] == f'dask cluster at {address}' and here['computed_on'] == '2 local processes'
    for name in ('noprop', 'svm', 'mlp'):
        for key in ('accuracy_mean', 'accuracy_min', 'accuracy_max', 'accuracy_median'):
            assert on_cluster[name][key] == here[name][key], (name, key)
    # and what `contour-net evaluate --quick` reports is sound: the three algorithms, the figure
    for name in ('noprop', 'svm', 'mlp'):
        r = here[name]
        assert 0.0 <= r['accuracy_min'] <= r['accuracy_mean'] <= r['accuracy_max'] <= 1.0 and r['train_s'] > 0
    assert np.isfinite(here['svm']['accuracy_mean']) and here['svm']['accuracy_mean'] > 0.4   # above chance (1/3)
    assert (tmp_path / 'local' / 'fig11_algorithms.png').is_file()


def test_the_engine_runs_where_the_enclosing_compute_on_says_unless_told_otherwise():
    """run_batch's default defers to compute_on (2 processes: the batch in 2 chunks, their progress
    reported apart), an explicit workers=1 runs it in one; the traces are the same either way."""
    from contour_net.experiments.tracing import planar_world_for, run_batch
    from contour_net.model.params import default_params
    from sim_bridge.planar_world import random_planar_start
    rng = np.random.default_rng(3)
    starts = [random_planar_start('circle', rng) for _ in range(4)]
    reports = {}
    with compute_on(workers=2):
        for workers in (None, 1):
            reports[workers] = []
            run, _ = run_batch(planar_world_for, starts, default_params(2), 200, workers=workers,
                               progress=reports[workers].append)
            reports[workers, 'contacts'] = run.contact.sum(axis=0).tolist()
    assert sorted(reports[None]) == [2, 2] and reports[1] == [4]
    assert reports[None, 'contacts'] == reports[1, 'contacts']

"""Independent pieces of work here, on local cores, or on a Dask cluster, through joblib.

Dataset chunks and cross-validation fits are independent and each is seeded by its own
index, so where they run changes nothing but the time: ``run_tasks`` gives the results in
task order, the same to the last digit wherever they ran. Where is set once around the
work (the CLI's ``--workers`` / ``--scheduler``) with ``compute_on``:

    with compute_on(workers=2):                        # both cores, joblib's process pool
    with compute_on(scheduler='tcp://10.0.0.5:8786'):  # the workers of that Dask cluster

Numerical work inside a task uses one BLAS thread, as on a Dask worker, so a fit gives the
same bits in every process.
"""
from __future__ import annotations

import contextlib
from typing import Callable, Iterable, Sequence

_where = {'workers': 1, 'scheduler': None}


@contextlib.contextmanager
def compute_on(workers: int = 1, scheduler: str | None = None):
    """Run the ``run_tasks`` inside on ``workers`` local processes, or, given ``scheduler``
    (a Dask scheduler's address, as ``dask scheduler`` prints it), on that cluster's workers."""
    if int(workers) < 1:
        raise ValueError(f'workers must be >= 1, got {workers!r}')
    saved = dict(_where)
    if scheduler is None:
        _where.update(workers=int(workers), scheduler=None)
        try:
            yield
        finally:
            _where.update(saved)
        return
    import joblib
    from distributed import Client
    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise ConnectionError(f'no Dask scheduler answers at {scheduler}: {exc}') from None
    _where.update(workers=sum(client.nthreads().values()) or 1, scheduler=scheduler)
    try:
        with joblib.parallel_config(backend='dask'):
            yield
    finally:
        _where.update(saved)
        client.close()


def on_workers(workers: int | None):
    """``compute_on(workers)`` where a number is given, else wherever the enclosing ``compute_on``
    says (one process outside any): how the engine's ``workers=None`` defaults defer to the caller."""
    return compute_on(workers) if workers is not None else contextlib.nullcontext()


def capacity() -> int:
    """How many tasks run at once where ``run_tasks`` runs now (local processes, or the
    cluster's worker threads when ``compute_on`` connected): for sizing the tasks."""
    return int(_where['workers'])


def where() -> str:
    """Where ``run_tasks`` runs now, for the record (a result's metadata, a log line)."""
    if _where['scheduler']:
        return f'dask cluster at {_where["scheduler"]}'
    return 'this process' if _where['workers'] == 1 else f'{_where["workers"]} local processes'


class _Queued:
    """A task's ``report`` on a local worker process: counts go back over a manager queue."""

    def __init__(self, queue, k: int):
        self.queue, self.k = queue, k

    def __call__(self, count: int) -> None:
        self.queue.put((self.k, count))


def _ignore(count: int) -> None:
    """A task's ``report`` where none can travel back (a Dask worker): the task's size counts when it ends."""


def _one_thread(k: int, fn: Callable, args: tuple, report=None):
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1):
        return k, (fn(*args) if report is None else fn(*args, report=report))


def run_tasks(fn: Callable, tasks: Iterable[tuple], progress: Callable | None = None,
              sizes: Sequence[int] | None = None, reports: bool = False) -> list:
    """``[fn(*task) for task in tasks]``, in task order, wherever ``compute_on`` says.

    progress: called with ``sizes[k]`` (default 1) as task k finishes, in the order they
    finish (so a progress bar moves while the work is out on other processes).
    reports: call ``fn(*task, report=r)``; a long task calls ``r(count)`` as it goes and the
    counts reach ``progress`` while it runs (here and on local processes; from a Dask
    cluster a task's size counts when it ends). A task reports at most its size.
    """
    tasks = list(tasks)
    sizes = list(sizes) if sizes is not None else [1] * len(tasks)
    results = [None] * len(tasks)
    reported = [0] * len(tasks)

    def note(k: int, count: int) -> None:
        count = min(count, sizes[k] - reported[k])
        reported[k] += count
        if progress is not None and count > 0:
            progress(count)

    drain = None
    if _where['scheduler'] is None and (_where['workers'] == 1 or len(tasks) <= 1):
        stream = (_one_thread(k, fn, task, (lambda c, k=k: note(k, c)) if reports else None)
                  for k, task in enumerate(tasks))
    else:
        from joblib import Parallel, delayed
        queue = None
        if reports and _where['scheduler'] is None and progress is not None:
            import multiprocessing
            import threading
            manager = multiprocessing.Manager()
            queue = manager.Queue()

            def forward():
                while True:
                    item = queue.get()
                    if item is None:
                        return
                    note(*item)
            drain = threading.Thread(target=forward, daemon=True, name='task-progress')
            drain.start()
        report_for = ((lambda k: _Queued(queue, k)) if queue is not None else
                      (lambda k: _ignore) if reports else (lambda k: None))
        jobs = {} if _where['scheduler'] else {'n_jobs': min(_where['workers'], len(tasks)), 'backend': 'loky'}
        stream = Parallel(return_as='generator_unordered', **jobs)(
            delayed(_one_thread)(k, fn, task, report_for(k)) for k, task in enumerate(tasks))
    try:
        for k, result in stream:
            results[k] = result
            if drain is not None:
                continue            # the rest of its count may still be in the queue: settled below
            note(k, sizes[k] - reported[k])
    finally:
        if drain is not None:
            queue.put(None)
            drain.join()
            manager.shutdown()
    if drain is not None:
        for k in range(len(tasks)):
            note(k, sizes[k] - reported[k])
    return results

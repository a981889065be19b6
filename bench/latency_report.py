"""How the latency benches (bench_ros_latency.py, bench_coupled_latency.py) time their nodes and
what they print: sends paced and interleaved, so the machine's noise falls on every node alike;
the machine and setting, each node's percentiles over the samples it answered, the ratio of two."""
from __future__ import annotations

import os
import platform
import time

import numpy as np


def time_interleaved(order, count: int, rate: float, send, spin, sent: dict) -> None:
    """``count`` sends, taking turns over the names in ``order``, each name ``rate`` times a second:
    ``send(name, i)`` sends one (and puts its time in ``sent[name]``), then ``spin(timeout)``
    spins until its answer's receiver has taken ``name`` out of ``sent``, or half a period has
    gone (an answer that late is not timed)."""
    period = 1.0 / rate
    next_t = time.perf_counter()
    for i in range(count):
        name = order[i % len(order)]
        next_t += period / len(order)
        while time.perf_counter() < next_t:
            spin(max(0.0, next_t - time.perf_counter()))
        send(name, i)
        t_end = time.perf_counter() + period / len(order)
        while name in sent and time.perf_counter() < t_end:
            spin(0.002)
        sent.pop(name, None)


def print_latencies(latency: dict, samples: int, setting: str, what: str, ratio: tuple) -> None:
    """``latency``: name -> seconds per answered sample; ``ratio``: (numerator, denominator) names."""
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cores, Python {platform.python_version()}; {setting}')
    width = max(len(name) for name in latency) + 1
    stats = {}
    for name, values in latency.items():
        ms = np.array(values) * 1e3
        stats[name] = (np.percentile(ms, 50), np.percentile(ms, 99), np.mean(ms))
        print(f'{name:{width}s}{what}: n={len(ms)}  p50 {stats[name][0]:.3f} ms  p99 {stats[name][1]:.3f} ms  '
              f'mean {stats[name][2]:.3f} ms  lost {samples - len(ms)}')
    top, bottom = (stats[name] for name in ratio)
    print(f'ratio {ratio[0]}/{ratio[1]}: p50 {top[0] / bottom[0]:.2f}  p99 {top[1] / bottom[1]:.2f}  '
          f'mean {top[2] / bottom[2]:.2f}')

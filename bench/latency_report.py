"""What the latency benches print (bench_ros_latency.py, bench_coupled_latency.py): the machine
and setting, each node's percentiles over the samples it answered, and the ratio of two nodes."""
from __future__ import annotations

import os
import platform
import time

import numpy as np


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

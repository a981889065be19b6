"""Ctrl-C at random moments: the short form of bench/soak_ctrl_c.py (docs/BENCHMARKS.md has the long one)."""
from __future__ import annotations

import importlib.util
import os
import sys

import pytest

pytest.importorskip('rclpy')

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_soak():
    spec = importlib.util.spec_from_file_location('soak_ctrl_c', os.path.join(ROOT, 'bench', 'soak_ctrl_c.py'))
    module = importlib.util.module_from_spec(spec)
    sys.modules['soak_ctrl_c'] = module              # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_ctrl_c_at_random_moments_of_the_3d_system_always_stops_it_cleanly():
    """Three cycles of `contour-net up config/system_3d.yaml` + SIGINT in the first 10 s or, every
    second cycle, in the first 3 s after the last node is up (bench/soak_ctrl_c.py runs hundreds), with two busy loops beside it: exit 0,
    every started node 'stopped: code 0', no traceback, every bag finished (read back by mcap's
    reader). Before issue 11's fix, 4 of 30 cycles failed so (a KeyboardInterrupt traceback or
    exit 1 from a node stopped while it started). The up phase is reached by its event: on a
    loaded machine the whole start can take longer than the 15 s window."""
    soak = load_soak()
    with soak.BusyLoops(2):
        cycles = soak.soak(cycles=3, window=10.0, seed=11, after_up_every=2, up_window=3.0)
    problems = [f'cycle {c.index} (SIGINT at {c.sigint_at:.2f} s, up: {c.up}): {c.problems}\n{c.output[-3000:]}'
                for c in cycles if not c.clean]
    assert not problems, '\n\n'.join(problems)
    assert all(len(c.up) == 4 for c in cycles if c.after_up)                  # the up phase was hit
    assert any(len(c.up) < 4 for c in cycles if not c.after_up)               # and the start phase

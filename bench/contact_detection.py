"""Contact detection from the antenna's own signals: latency and false positives against noise.

The synthetic signals of test/test_contact_sensing.py, whose contact times are known: the
motor currents of two joints sweeping like the searching CPG (a contact slows the pushing
joint and loads it by about 0.1 A), and a 1 kHz tip accelerometer (a damped 45 Hz ring of the
rod at each touch). For each noise level, 10 minutes of signal: every contact's detection
latency and the false detections per minute, for the current residual (calibrated on the
first 10 s) and the accelerometer's band energy (quiet level from the first 4 s).

    .venv/bin/python bench/contact_detection.py [--png docs/figures/contact_detection.png]

Results: docs/BENCHMARKS.md ("Contact detection").
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))

import test_contact_sensing as synthetic  # noqa: E402  (the signals with known contacts)

from contour_net.hardware.contact_sensing import (CurrentResidualDetector, FreeMotionModel, Hysteresis,  # noqa: E402
                                         VibrationDetector, detection_figures)

CURRENT_NOISE = (0.005, 0.01, 0.02, 0.03, 0.04)       # A
VIBRATION_NOISE = (0.01, 0.02, 0.05, 0.1, 0.2)        # m/s^2


def current_run(noise: float, seed: int) -> dict:
    synthetic.NOISE = noise
    velocity, acceleration, current, truth = synthetic.antenna_signals(seed, minutes=10.0, contacts=60)
    free = slice(0, int(10 * synthetic.RATE))
    detector = CurrentResidualDetector(FreeMotionModel.fit(velocity[free], acceleration[free], current[free]),
                                       Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3))
    return detection_figures(truth, detector.run(velocity, acceleration, current), synthetic.RATE)


def vibration_run(noise: float, seed: int) -> dict:
    rate, seconds = 1000.0, 600.0
    rng = np.random.default_rng(seed)
    truth = synthetic.contact_schedule(rng, seconds, rate, 200, 0.2, 0.8, free_start=5.0)
    signal = rng.normal(0, noise, len(truth))
    t = np.arange(len(truth)) / rate
    for start in np.flatnonzero(truth & ~np.r_[False, truth[:-1]]):
        ring = t[start:start + 500] - t[start]
        signal[start:start + 500] += 0.5 * np.exp(-ring / 0.08) * np.sin(2 * math.pi * 45 * ring)
    detector = VibrationDetector(rate, band=(20.0, 80.0), smoothing_s=0.01,
                                 rule=Hysteresis(on=8.0, off=3.0, min_on=3, min_off=40))
    detector.calibrate(signal[:int(4 * rate)])
    return detection_figures(truth, detector.run(signal), rate)


def summary(figures: dict, rate: float) -> dict:
    found = [x / rate for x in figures['latency_periods'] if x is not None]
    return {'contacts': figures['contacts'], 'missed': figures['missed'],
            'latency_median_ms': 1e3 * float(np.median(found)) if found else None,
            'latency_max_ms': 1e3 * max(found) if found else None,
            'false_per_minute': figures['false_per_minute']}


def _value(x):
    return np.nan if x is None else x


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--png', default=str(ROOT / 'docs' / 'figures' / 'contact_detection.png'))
    parser.add_argument('--seed', type=int, default=11)
    args = parser.parse_args()
    rows = {'motor current (50 Hz)': [(n, summary(current_run(n, args.seed), synthetic.RATE)) for n in CURRENT_NOISE],
            'tip accelerometer (1 kHz)': [(n, summary(vibration_run(n, args.seed), 1000.0)) for n in VIBRATION_NOISE]}
    for name, results in rows.items():
        unit = 'A' if 'current' in name else 'm/s^2'
        print(f'{name}: noise [{unit}]  contacts  missed  latency median / max [ms]  false per minute')
        for noise, r in results:
            latency = (f'{r["latency_median_ms"]:6.1f} / {r["latency_max_ms"]:6.1f}' if r['latency_max_ms'] is not None
                       else '     - /      -')
            print(f'  {noise:8.3f}  {r["contacts"]:8d}  {r["missed"]:6d}  {latency}          {r["false_per_minute"]:.2f}')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for column, (name, results) in enumerate(rows.items()):
        noise = [n for n, _ in results]
        axes[0, column].plot(noise, [_value(r['latency_median_ms']) for _, r in results], 'o-', label='median')
        axes[0, column].plot(noise, [_value(r['latency_max_ms']) for _, r in results], 's--', label='max')
        axes[0, column].set_ylabel('detection latency [ms]')
        axes[0, column].set_title(name, fontsize=10)
        axes[0, column].legend(fontsize=8)
        ax2 = axes[1, column]
        ax2.plot(noise, [r['false_per_minute'] for _, r in results], 'o-', color='tab:red', label='false per minute')
        ax2.plot(noise, [r['missed'] for _, r in results], 's--', color='tab:grey', label='missed contacts')
        ax2.set_xlabel('noise std [A]' if 'current' in name else 'noise std [m/s²]')
        ax2.set_ylabel('count')
        ax2.legend(fontsize=8)
        for ax in axes[:, column]:
            ax.grid(alpha=0.3)
    fig.suptitle('contact from the antenna\'s own signals, 10 min of synthetic signal per point: contact loads '
                 'of ~0.1 A (current), a 0.5 m/s² ring (accelerometer)',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print(f'figure: {args.png}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

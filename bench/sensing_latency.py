"""What a command's latency, or PushedAgain's settle, does to sensing from motor current and to
recognition: the batched sensed chain with each period's goal reaching the servos
``command_delay_ticks`` physics ticks (5 ms each) after the read it answers, side by side with the
goal at once (0); or with pushes reported ``settle`` periods after an event at the earliest. The
same unseen scenes, the robot's rule (config/real_antenna.yaml) and the packaged ``sensed`` model.

On the ROS path the goal comes a few ms after the read (dynamixel_node's exit line: "answered
p50 ... p99 ... after the read began"). The question is how much of that the chain can bear.

    .venv/bin/python bench/sensing_latency.py [--per-object 30] [--delays 0 1 2 3 4 6]
    .venv/bin/python bench/sensing_latency.py --delays 0 --settle 3 6 10 20 40
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from contour_net.experiments.decision_study import decision_points, probabilities_by_count  # noqa: E402
from contour_net.experiments.registry import robot_rule  # noqa: E402
from contour_net.experiments.sensing import (EMULATED_CALIBRATION, batches, scans_dataset,  # noqa: E402
                                             sensed_scenes, sensing_figures)
from contour_net.hardware.contact_distance import ShaftCalibration  # noqa: E402
from contour_net.model.shapes import RECOGNITION_SHAPES  # noqa: E402
from contour_net.recognition.classifier import ShapeModel  # noqa: E402
from contour_net.recognition.live import Recognizer  # noqa: E402
from contour_net.recognition.models import model_path  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--per-object', type=int, default=30)
    parser.add_argument('--seed', type=int, default=9100)
    parser.add_argument('--delays', type=int, nargs='+', default=[0, 1, 2, 3, 4, 6])
    parser.add_argument('--settle', type=int, nargs='+', default=[None],
                        help="PushedAgain's settle [periods] (default: its own, as contact_node runs it)")
    parser.add_argument('--workers', type=int, default=min(2, os.cpu_count() or 1))
    args = parser.parse_args(argv)
    calibration = ShaftCalibration.read(EMULATED_CALIBRATION)
    contacts, threshold, min_contacts = robot_rule()
    model = ShapeModel.load(model_path('sensed'))
    scenes = [(shape, args.seed + k) for k in range(args.per_object) for shape in RECOGNITION_SHAPES[3]]
    print(f'# {datetime.date.today()} {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; '
          f'{len(scenes)} scenes (seed {args.seed} on), rule {threshold:g} from contact {min_contacts}, at most '
          f'{contacts}; {args.workers} workers')
    print('settle  delay [ticks, ms]   right   median / mean contacts   traced to 70   false events / true   pushes'
          '   at the tip   time')
    for settle, delay in ((s, d) for s in args.settle for d in args.delays):
        t0 = time.perf_counter()
        chain = {'command_delay_ticks': delay, 'push_settle': settle}
        scores = sensed_scenes([(batch, contacts, calibration, chain) for batch in batches(scenes, args.workers)],
                               args.workers)
        figures = sensing_figures(scores, calibration.antenna_length)['events']
        scans = scans_dataset([[np.asarray(x) for x in s['scan']] for s in scores], [s['shape'] for s in scores],
                              contacts, {})
        probabilities = probabilities_by_count(model, scans, range(1, contacts + 1))
        at, guess = decision_points(probabilities, Recognizer(model, contacts, threshold, min_contacts))
        right = int((guess == scans.labels_in(model.class_names)).sum())
        distances = np.concatenate([np.asarray(s['scan'][1]) for s in scores])
        tip = float(np.mean(distances >= calibration.antenna_length - 1e-9))
        print(f'{settle if settle is not None else "-":>6}  {delay:5d} {5 * delay:4d}        {right:3d}/{len(scans.labels)}'
              f'   {np.median(at):6.1f} / {np.mean(at):5.1f}        {int(np.sum(at >= contacts)):6d}         '
              f'{figures["false"]:6d} / {figures["true"]:<6d}      {figures["pushes"]:5d}    {100 * tip:5.1f} %   '
              f'{time.perf_counter() - t0:5.0f} s', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

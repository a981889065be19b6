"""How fast and how reliably 3D traces collect 35 contacts, per object (docs/MODEL.md).

For each object, 100 seeded random scenes (section 3.3) are traced for the step budget;
prints the share reaching 35 contacts, the steps to the 35th contact, and how many turns
around the silhouette (polar angle of the contact poses about the object's direction in
joint space) the first 35 contacts make.

    .venv/bin/python bench/contacts_3d.py [--trials 100] [--budget 6000] [--seed 2024]
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.experiments.dataset import turns  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from contour_net.experiments.tracing import antenna_world_for, count_rising_edges, run_batch  # noqa: E402
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402
from sim_bridge.world3d import joints_towards, random_scene  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--budget', type=int, default=6000)
    parser.add_argument('--seed', type=int, default=2024)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    params = default_params(3)
    for shape in WORLD_SHAPES[3]:
        scenes = [random_scene(shape, np.random.default_rng([args.seed, t])) for t in range(args.trials)]
        run, _ = run_batch(antenna_world_for, scenes, params, args.budget, workers=args.workers,
                           record_path=True)
        contacts = count_rising_edges(run.contact[:-1])
        step35, turn_counts = [], []
        for i, scene in enumerate(scenes):
            steps = run.events.for_antenna(i)[0]
            if len(steps) < 35:
                continue
            step35.append(steps[34])
            joints = run.path[steps[:35], i]
            centre = joints_towards(scene.position)
            turn_counts.append(turns(np.arctan2(joints[:, 1] - centre[1], joints[:, 0] - centre[0])))
        print(f'{shape:12s} >= 35 contacts: {np.mean(contacts >= 35):5.0%}  (fewest {contacts.min()}), '
              f'35th contact at step median {np.median(step35):.0f} / max {np.max(step35)}, '
              f'turns in 35 contacts median {np.median(turn_counts):.1f} / min {np.min(turn_counts):.1f}')


if __name__ == '__main__':
    main()

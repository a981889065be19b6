"""The surface normal from the contact history against the simulator's, and what it costs in accuracy.

1. Angle error: 3D traces with the surface-normal phase driven by the simulator's J⁺n; at every
   contact event the estimator (contour_net.model.surface_normal, fed the same trace) gives its normal
   too; the angle between the two, over all events. The same in 2D against the ray's face normal.
2. Accuracy: datasets traced with the fixed 180° phase, with the simulator's normal and with the
   estimated one (`contour-net dataset --normal-phase --normal-from-contacts`), each
   cross-validated with No-Prop-fast over hidden layer sizes (figure 7C's protocol, 10-fold x
   --repeats), in 2D (figure 7C itself) and 3D.

    .venv/bin/python bench/normal_estimate.py [--per-shape 400] [--repeats 1] [--png docs/figures/normal_estimate.png]

Results: docs/REPRODUCTION.md ("Surface normal without a simulator").
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from contour_net.experiments.dataset import dataset_starts, generate_dataset
from contour_net.experiments.registry import hidden_size_curve
from contour_net.model.params import default_params
from contour_net.model.surface_normal import ContactNormalEstimator
from contour_net.experiments.tracing import start_controller

ROOT = Path(__file__).resolve().parent.parent
HIDDEN = (200, 600, 1000, 2000, 3000)


def angle_errors(dims: int, scenes_per_shape: int, steps: int, seed: int) -> np.ndarray:
    """Degrees between the estimated normal and the simulator's, at every contact event."""
    params = dataclasses.replace(default_params(dims), normal_phase=True)
    starts, _ = dataset_starts(dims, scenes_per_shape, seed)
    if dims == 2:
        from sim_bridge.planar_world import PlanarWorld
        world = PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt, normal_source='ray')
    else:
        from sim_bridge.world3d import AntennaWorld
        world = AntennaWorld(starts, dt=params.dt)
    controller = start_controller(params, starts)
    estimator = ContactNormalEstimator(world.n)
    contact, normal, before = np.zeros(world.n, bool), None, np.zeros(world.n, bool)
    errors = []
    try:
        for _ in range(steps):
            out = controller.step(contact, normal)
            result = world.step(out.velocity)
            estimator.observe(world.state(), result.contact, out.velocity)
            contact = result.contact
            normal = world.control_normals(result) if contact.any() else None
            onset = contact & ~before
            before = contact
            if onset.any():
                truth, estimate = normal[onset], estimator.normals()[onset]
                ok = np.all(np.isfinite(truth), axis=1) & np.all(np.isfinite(estimate), axis=1)
                truth = truth[ok] / np.linalg.norm(truth[ok], axis=1, keepdims=True)
                cosine = np.clip(np.einsum('ij,ij->i', truth, estimate[ok]), -1.0, 1.0)
                errors += np.degrees(np.arccos(cosine)).tolist()
    finally:
        world.close()
    return np.array(errors)


def accuracy_curves(dims: int, per_shape: int, repeats: int, seed: int) -> dict:
    base = default_params(dims)
    normal = dataclasses.replace(base, normal_phase=True)
    variants = {'fixed 180° phase': (base, False), 'simulator normal': (normal, False),
                'contact-history normal': (normal, True)}
    curves = {}
    for name, (params, from_contacts) in variants.items():
        t0 = time.perf_counter()
        data = generate_dataset(dims, per_shape, params, seed=seed, normal_from_contacts=from_contacts)
        traced = time.perf_counter() - t0
        curves[name] = hidden_size_curve(data, HIDDEN, repeats=repeats, seed=seed)
        best = max(p['accuracy_mean'] for p in curves[name])
        print(f'  {dims}D {name:24s}: traced {len(data.labels)} scans in {traced:.0f} s; accuracy by hidden size '
              + ', '.join(f'{p["n_hidden"]}: {100 * p["accuracy_mean"]:.1f} %' for p in curves[name])
              + f' (best {100 * best:.1f} %)', flush=True)
    return curves


def plot(path: Path, errors: dict, curves: dict) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for dims, values in errors.items():
        axes[0].hist(values, bins=36, range=(0, 180), histtype='step', lw=1.5, density=True,
                     label=f'{dims}D: median {np.median(values):.0f}°, {len(values)} contacts')
    axes[0].set_xlabel('angle between estimated and simulator normal [deg]')
    axes[0].set_ylabel('density')
    axes[0].legend(fontsize=8)
    axes[0].set_title('normal from the contact history vs the simulator', fontsize=9)
    for ax, dims in zip(axes[1:], sorted(curves)):
        for name, points in curves[dims].items():
            ax.plot([p['n_hidden'] for p in points], [100 * p['accuracy_mean'] for p in points], marker='o', ms=3,
                    label=name)
            ax.fill_between([p['n_hidden'] for p in points], [100 * p['accuracy_min'] for p in points],
                            [100 * p['accuracy_max'] for p in points], alpha=0.15)
        ax.set_xlabel('hidden layer size')
        ax.set_ylabel('accuracy [%]')
        ax.set_title(f'{dims}D: No-Prop-fast, 10-fold cross-validation', fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--per-shape', type=int, default=400)
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--seed', type=int, default=2)
    parser.add_argument('--png', default=str(ROOT / 'docs' / 'figures' / 'normal_estimate.png'))
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    errors = {}
    for dims in (2, 3):
        errors[dims] = angle_errors(dims, 20, 3000, args.seed)
        e = errors[dims]
        print(f'{dims}D angle error over {len(e)} contact events: median {np.median(e):.1f}°, mean {e.mean():.1f}°, '
              f'p90 {np.percentile(e, 90):.1f}°, beyond 90° {100 * (e > 90).mean():.1f} %', flush=True)
    curves = {dims: accuracy_curves(dims, args.per_shape, args.repeats, args.seed) for dims in (2, 3)}
    plot(Path(args.png), errors, curves)
    print(f'figure: {args.png}')
    if args.json:
        print(json.dumps({'angle_errors': {d: {'median': float(np.median(e)), 'p90': float(np.percentile(e, 90)),
                                               'n': len(e)} for d, e in errors.items()},
                          'curves': curves}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

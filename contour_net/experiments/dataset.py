"""Shape-recognition datasets traced with Contour-Net (paper sections 3.1 and 3.3).

2D: triangle, square, star, circle; size 100-200 %, rotation 0-360 degrees, random first
contact; per contact the oscillator's (x', y') and the object size.
3D: soccer ball, cube, tetrahedron; the scale, position and rotation of section 3.3; per
contact (x', y') and the contact distance along the antenna.

Every trace runs until its ``contacts``-th event, within a fixed step budget; a scan with
fewer keeps what it has (``n_contacts``) and is zero-padded later by the features. Each
sample's scene comes from its own seeded stream ([seed, class, index]), so the file for a
seed is the same whatever the number of workers or where they run. The data type, ``Dataset``, lives in
contour_net.recognition.scans (numpy only), so recognising a scan never loads the simulator.
"""
from __future__ import annotations

import functools

import numpy as np

from sim_bridge.planar_world import random_planar_start

from contour_net.experiments.parallel import capacity, on_workers, run_tasks
from contour_net.model.params import ContourNetParams
from contour_net.recognition.scans import COMPONENT_NAMES, SCAN_CONTACTS, Dataset
from contour_net.model.shapes import RECOGNITION_SHAPES, WORLD_SHAPES, check_dims
from contour_net.experiments.tracing import (SCAN_STEP_BUDGET, antenna_world_for, contact_history_normals, planar_world_for,
                                             run_closed_loop, start_controller)

STEP_BUDGET = SCAN_STEP_BUDGET        # a scan's step budget (its reason: experiments.tracing)


def turns(angles: np.ndarray) -> float:
    """How many times a sequence of polar angles goes round (unwrapped span / 2 pi)."""
    if len(angles) < 2:
        return 0.0
    unwrapped = np.unwrap(angles)
    return float(abs(unwrapped[-1] - unwrapped[0]) / (2 * np.pi))


def scan_shapes(dims: int, shapes=None) -> tuple:
    """The objects a dataset scans, as its classes in order: ``shapes`` (distinct objects of the
    world), or the recognition classes. ValueError names the objects a world has."""
    classes = tuple(shapes or RECOGNITION_SHAPES[dims])
    unknown = [name for name in classes if name not in WORLD_SHAPES[dims]]
    if unknown or len(set(classes)) != len(classes):
        raise ValueError(f'shapes must be distinct objects of the {dims}D world ({", ".join(WORLD_SHAPES[dims])}); '
                         f'got {", ".join(classes)}')
    return classes


def dataset_start(dims: int, seed: int, label: int, k: int, shapes=None, antenna=None):
    """Scene k of class ``label`` (of ``shapes``, default the recognition classes): drawn from
    its own stream [seed, label, k], so any subset of a dataset, traced anywhere, has the same scenes.
    antenna: 3D, an AntennaModel other than the default (e.g. another length)."""
    rng = np.random.default_rng([seed, label, k])
    shape = (shapes or RECOGNITION_SHAPES[dims])[label]
    if dims == 2:
        return random_planar_start(shape, rng)
    from sim_bridge.world3d import random_scene
    return random_scene(shape, rng, antenna)


def dataset_starts(dims: int, per_shape: int, seed: int) -> tuple[list, list]:
    """(starts, labels): ``per_shape`` random scenes of every recognition shape, class by class."""
    rows = [(label, k) for label in range(len(RECOGNITION_SHAPES[dims])) for k in range(per_shape)]
    return [dataset_start(dims, seed, label, k) for label, k in rows], [label for label, _ in rows]


# Scans a task. 2D: fixed, since the planar world's scenes sit side by side in PyBullet and a
# chunk of another size could round differently. 3D scans do not depend on their chunk, which
# is sized to the cores: big enough to share each step's fixed cost (~0.1 ms, paid until the
# chunk's slowest antenna is done), two or more per core so the cores finish together.
CHUNK_2D = 128
CHUNK_3D = (200, 1500)


def chunk_size(dims: int, total: int) -> int:
    if dims == 2:
        return CHUNK_2D
    return int(np.clip(-(-total // (2 * capacity())), *CHUNK_3D))


def trace_chunk(dims: int, per_shape: int, seed: int, rows: range, params: ContourNetParams,
                contacts: int, normal_from_contacts: bool, shapes=None, step_budget=None, antenna=None) -> dict:
    """Make, trace and reduce scans ``rows`` of a dataset (one task of ``generate_dataset``;
    it runs wherever the task goes and sends back arrays, not scenes or event lists)."""
    starts = [dataset_start(dims, seed, i // per_shape, i % per_shape, shapes, antenna) for i in rows]
    make_world = planar_world_for if dims == 2 else functools.partial(antenna_world_for, antenna=antenna)
    if normal_from_contacts:
        make_world = functools.partial(contact_history_normals, make_world)
    controller = start_controller(params, starts)
    world = make_world(starts, params)
    try:
        run = run_closed_loop(controller, world, step_budget or STEP_BUDGET[dims], record_path=False,
                              enough_events=contacts)
    finally:
        world.close()
    if dims == 3:
        from sim_bridge.world3d import joints_towards
    n = len(starts)
    out = {'samples': np.zeros((n, contacts, 3)), 'n_contacts': np.zeros(n, dtype=np.int64),
           'event_steps': np.full((n, contacts), -1, dtype=np.int64), 'points': np.zeros((n, contacts, 3)),
           'encircled': np.zeros(n, dtype=bool), 'scale': np.array([s.scale for s in starts])}
    for i, (start, (steps, points, derivative, distance)) in enumerate(zip(starts, run.events.per_antenna(n))):
        k = min(len(points), contacts)
        out['n_contacts'][i] = k
        out['samples'][i, :k, :2] = derivative[:k]
        out['event_steps'][i, :k] = steps[:k]
        out['points'][i, :k, :points.shape[1]] = points[:k]
        if dims == 2:
            out['samples'][i, :k, 2] = start.scale
            angles = np.arctan2(points[:k, 1], points[:k, 0])          # shapes are centred at 0
        else:
            out['samples'][i, :k, 2] = distance[:k]
            centre = joints_towards(start.position)
            poses = joints_towards(points[:k]).reshape(-1, 2)
            angles = np.arctan2(poses[:, 1] - centre[1], poses[:, 0] - centre[0])
        out['encircled'][i] = turns(angles) >= 1.0
    return out


def generate_dataset(dims: int, per_shape: int, params: ContourNetParams, contacts: int = SCAN_CONTACTS,
                     seed: int = 0, workers: int | None = None, progress=None,
                     normal_from_contacts: bool = False, shapes=None, step_budget: int | None = None,
                     antenna=None) -> Dataset:
    """Trace ``per_shape`` random scenes of every class and collect their contact samples.

    The scans go out in chunks (``trace_chunk``) to wherever contour_net.experiments.parallel says
    (``workers``: that many local processes instead); each antenna leaves its batch once it
    has its ``contacts`` contacts.
    normal_from_contacts: with ``params.normal_phase``, the surface normal comes from the
    contact history (contour_net.model.surface_normal, as on hardware) instead of the simulator.
    shapes: the objects to scan, as classes in this order (default: the recognition classes);
    any of the world's objects, e.g. ones a model never saw, to test its rejection of them.
    step_budget: steps a scan may take (default STEP_BUDGET: enough for 35 contacts).
    antenna: 3D, an AntennaModel other than the default (bench/figure11_gap.py: other lengths)."""
    check_dims(dims)
    if per_shape < 1 or contacts < 1:
        raise ValueError(f'per_shape and contacts must be >= 1, got {per_shape}, {contacts}')
    classes = scan_shapes(dims, shapes)
    total = per_shape * len(classes)
    with on_workers(workers):
        size = chunk_size(dims, total)
        chunks = [range(lo, min(lo + size, total)) for lo in range(0, total, size)]
        parts = run_tasks(trace_chunk, [(dims, per_shape, seed, rows, params, contacts, normal_from_contacts,
                                         classes, step_budget, antenna) for rows in chunks], progress=progress, sizes=[len(r) for r in chunks])
    merged = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    meta = {
        'dims': dims, 'per_shape': per_shape, 'contacts': contacts, 'seed': seed,
        'step_budget': step_budget or STEP_BUDGET[dims], 'params': params.as_dict(),
        'normal_source': 'contact history' if normal_from_contacts else 'simulator',
    }
    return Dataset(samples=merged['samples'], n_contacts=merged['n_contacts'],
                   labels=np.repeat(np.arange(len(classes), dtype=np.int64), per_shape),
                   class_names=tuple(classes), components=COMPONENT_NAMES[dims], encircled=merged['encircled'],
                   scale=merged['scale'], meta=meta, event_steps=merged['event_steps'], points=merged['points'])


def dataset_summary(dataset: Dataset, contacts: int, path, wall_s: float) -> dict:
    """What `contour-net dataset --json` reports of a dataset made and saved at ``path``."""
    return {'output': path, 'samples': int(len(dataset.labels)), 'dims': dataset.dims,
            'classes': list(dataset.class_names), 'full_scans': float((dataset.n_contacts >= contacts).mean()),
            'encircled': float(dataset.encircled.mean()), 'wall_s': wall_s}


def encircling_report(dataset: Dataset) -> list[str]:
    """Lines saying, per class, how many scans reached the contact count and went round."""
    lines = []
    full = dataset.n_contacts >= dataset.meta['contacts']
    for label, name in enumerate(dataset.class_names):
        rows = dataset.labels == label
        lines.append(f'  {name:12s} {rows.sum():5d} scans: {full[rows].mean():6.1%} with '
                     f'{dataset.meta["contacts"]} contacts, {dataset.encircled[rows].mean():6.1%} '
                     'encircled the object')
    lines.append(f'  all          {len(full):5d} scans: {full.mean():6.1%} full, '
                 f'{dataset.encircled.mean():6.1%} encircled')
    return lines

"""Shape-recognition datasets traced with Contour-Net (paper sections 3.1 and 3.3).

2D: triangle, square, star, circle; size 100-200 %, rotation 0-360 degrees, random first
contact; per contact the oscillator's (x', y') and the object size.
3D: soccer ball, cube, tetrahedron; the scale, position and rotation of section 3.3; per
contact (x', y') and the contact distance along the antenna.

Every trace runs for a fixed step budget and keeps its first ``contacts`` events; a scan
with fewer keeps what it has (``n_contacts``) and is zero-padded later by the features.
Each sample's scene comes from its own seeded stream ([seed, class, index]), so the file
for a seed is the same whatever the number of workers.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.shapes2d import SHAPES_2D
from sim_bridge.shapes3d import RECOGNITION_SHAPES_3D

from .npzio import NpzFileError, from_json_array, json_array, load_npz, save_npz
from .params import ContourNetParams
from .tracing import antenna_world_for, planar_world_for, random_planar_start, run_batch

DATASET_FORMAT = 1
STEP_BUDGET = {2: 6000, 3: 6000}     # 35 contacts take ~3000-3500 steps (docs/MODEL.md)
COMPONENT_NAMES = {2: ('xdot', 'ydot', 'size'), 3: ('xdot', 'ydot', 'distance')}
CLASSES = {2: SHAPES_2D, 3: RECOGNITION_SHAPES_3D}


@dataclass
class Dataset:
    """Raw contact samples with labels and everything needed to regenerate them."""

    samples: np.ndarray      # (N, contacts, 3) float: per contact the three raw components
    n_contacts: np.ndarray   # (N,) int: real contacts per sample (the rest is zero)
    labels: np.ndarray       # (N,) int index into class_names
    class_names: tuple
    components: tuple        # names of the three components
    encircled: np.ndarray    # (N,) bool: the kept contacts went once round the object
    scale: np.ndarray        # (N,) object scale
    meta: dict               # generation parameters (dims, per_shape, seed, ...)
    event_steps: np.ndarray = None   # (N, contacts) control step of each contact event, -1 padding
    points: np.ndarray = None        # (N, contacts, 3) contact points in the scene frame, 0 padding

    @property
    def dims(self) -> int:
        return int(self.meta['dims'])

    def save(self, path) -> str:
        return save_npz(path, {
            'format_version': np.array(DATASET_FORMAT),
            'samples': self.samples, 'n_contacts': self.n_contacts, 'labels': self.labels,
            'class_names': np.array(self.class_names), 'components': np.array(self.components),
            'encircled': self.encircled, 'scale': self.scale, 'meta': json_array(self.meta),
            'event_steps': self.event_steps, 'points': self.points,
        })

    @classmethod
    def load(cls, path) -> 'Dataset':
        data = load_npz(path, required=('format_version', 'samples', 'n_contacts', 'labels', 'class_names',
                                        'components', 'encircled', 'scale', 'meta', 'event_steps', 'points'),
                        kind='contour_net dataset')
        version = int(data['format_version'])
        if version != DATASET_FORMAT:
            raise NpzFileError(f'{path}: dataset format {version}, this version reads {DATASET_FORMAT}')
        samples = data['samples']
        if samples.ndim != 3 or samples.shape[2] != 3 or len(data['labels']) != len(samples):
            raise NpzFileError(f'{path}: samples of shape {samples.shape} do not fit '
                               f'{len(data["labels"])} labels of 3 components')
        return cls(samples=samples, n_contacts=data['n_contacts'], labels=data['labels'],
                   class_names=tuple(str(c) for c in data['class_names']),
                   components=tuple(str(c) for c in data['components']),
                   encircled=data['encircled'], scale=data['scale'], meta=from_json_array(data['meta']),
                   event_steps=data['event_steps'], points=data['points'])

    def subset(self, rows) -> 'Dataset':
        rows = np.asarray(rows)
        return Dataset(self.samples[rows], self.n_contacts[rows], self.labels[rows], self.class_names,
                       self.components, self.encircled[rows], self.scale[rows], dict(self.meta),
                       self.event_steps[rows], self.points[rows])


def turns(angles: np.ndarray) -> float:
    """How many times a sequence of polar angles goes round (unwrapped span / 2 pi)."""
    if len(angles) < 2:
        return 0.0
    unwrapped = np.unwrap(angles)
    return float(abs(unwrapped[-1] - unwrapped[0]) / (2 * np.pi))


def generate_dataset(dims: int, per_shape: int, params: ContourNetParams, contacts: int = 35,
                     seed: int = 0, workers: int = 2, progress=None) -> Dataset:
    """Trace ``per_shape`` random scenes of every class and collect their contact samples."""
    if dims not in (2, 3):
        raise ValueError(f'dims must be 2 or 3, got {dims!r}')
    if per_shape < 1 or contacts < 1:
        raise ValueError(f'per_shape and contacts must be >= 1, got {per_shape}, {contacts}')
    from sim_bridge.world3d import joints_towards, random_scene

    classes = CLASSES[dims]
    starts, labels = [], []
    for label, shape in enumerate(classes):
        for k in range(per_shape):
            rng = np.random.default_rng([seed, label, k])
            if dims == 2:
                starts.append(random_planar_start(shape, rng))
            else:
                starts.append(random_scene(shape, rng))
            labels.append(label)
    make_world = planar_world_for if dims == 2 else antenna_world_for
    run, _ = run_batch(make_world, starts, params, STEP_BUDGET[dims], workers=workers,
                       chunk_size=128 if dims == 2 else 512, progress=progress)
    n = len(starts)
    samples = np.zeros((n, contacts, 3))
    event_steps = np.full((n, contacts), -1, dtype=np.int64)
    contact_points = np.zeros((n, contacts, 3))
    n_contacts = np.zeros(n, dtype=np.int64)
    encircled = np.zeros(n, dtype=bool)
    for i, (start, (steps, points, derivative, distance)) in enumerate(zip(starts, run.events.per_antenna(n))):
        k = min(len(points), contacts)
        n_contacts[i] = k
        samples[i, :k, :2] = derivative[:k]
        event_steps[i, :k] = steps[:k]
        contact_points[i, :k, :points.shape[1]] = points[:k]
        if dims == 2:
            samples[i, :k, 2] = start.scale
            angles = np.arctan2(points[:k, 1], points[:k, 0])          # shapes are centred at 0
        else:
            samples[i, :k, 2] = distance[:k]
            centre = joints_towards(start.position)
            poses = np.array([joints_towards(p) for p in points[:k]]).reshape(-1, 2)
            angles = np.arctan2(poses[:, 1] - centre[1], poses[:, 0] - centre[0])
        encircled[i] = turns(angles) >= 1.0
    meta = {
        'dims': dims, 'per_shape': per_shape, 'contacts': contacts, 'seed': seed,
        'step_budget': STEP_BUDGET[dims], 'params': params.as_dict(),
    }
    return Dataset(samples=samples, n_contacts=n_contacts, labels=np.array(labels, dtype=np.int64),
                   class_names=tuple(classes), components=COMPONENT_NAMES[dims], encircled=encircled,
                   scale=np.array([s.scale for s in starts]), meta=meta, event_steps=event_steps,
                   points=contact_points)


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


def single_scan(dims: int, derivatives, third, event_steps, points, class_names, contacts: int = 35) -> Dataset:
    """One unlabelled scan as a 1-row Dataset, laid out exactly like generate_dataset's rows.

    derivatives (k, 2): oscillator (x', y') per event; third (k,): contact distance (3D) or
    object size (2D); event_steps (k,): control step of each event; points (k, 2 or 3).
    Only the first ``contacts`` events are kept, as in the datasets.
    """
    derivatives = np.asarray(derivatives, float).reshape(-1, 2)
    k = min(len(derivatives), contacts)
    samples = np.zeros((1, contacts, 3))
    steps = np.full((1, contacts), -1, dtype=np.int64)
    contact_points = np.zeros((1, contacts, 3))
    samples[0, :k, :2] = derivatives[:k]
    samples[0, :k, 2] = np.asarray(third, float)[:k]
    steps[0, :k] = np.asarray(event_steps, dtype=np.int64)[:k]
    points = np.asarray(points, float).reshape(len(derivatives), -1)
    contact_points[0, :k, :points.shape[1]] = points[:k]
    return Dataset(samples=samples, n_contacts=np.array([k]), labels=np.zeros(1, dtype=np.int64),
                   class_names=tuple(class_names), components=COMPONENT_NAMES[dims],
                   encircled=np.zeros(1, dtype=bool), scale=np.zeros(1),
                   meta={'dims': dims, 'contacts': contacts}, event_steps=steps, points=contact_points)

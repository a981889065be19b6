"""Contact scans as data: the ``Dataset`` type, its file format, and one live scan laid out alike.

Numpy only, so the recognition path (recognition, classifier, classifier_node) runs on the
real antenna without loading the simulator; contour_net.experiments.dataset generates Datasets by tracing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contour_net.recognition.npzio import NpzFileError, from_json_array, json_array, load_npz, save_npz

DATASET_FORMAT = 1
SCAN_CONTACTS = 35          # contacts in a scan, the input of a recognition (section 3: 35 per object)
# The three raw components of each contact sample, per world (sections 3.1 and 3.3).
COMPONENT_NAMES = {2: ('xdot', 'ydot', 'size'), 3: ('xdot', 'ydot', 'distance')}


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
    antenna: np.ndarray = None       # pair scans: (N, contacts) which antenna made each contact (0 left,
                                     # 1 right), -1 padding; their points are in that antenna's own frame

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
            **({'antenna': self.antenna} if self.antenna is not None else {}),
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
                   event_steps=data['event_steps'], points=data['points'], antenna=data.get('antenna'))

    def with_tip_distance(self, length: float) -> 'Dataset':
        """The same scans with every contact's distance replaced by the antenna's length: what an
        antenna reports that senses a touch but not where along it (contact_node)."""
        if self.dims != 3:
            raise ValueError('only 3D scans have a contact distance')
        samples = self.samples.copy()
        real = np.arange(samples.shape[1])[None, :] < self.n_contacts[:, None]
        samples[:, :, 2] = np.where(real, float(length), 0.0)
        return Dataset(samples, self.n_contacts, self.labels, self.class_names, self.components, self.encircled,
                       self.scale, {**self.meta, 'contact_distance': f'tip ({length:g})'}, self.event_steps,
                       self.points, self.antenna)

    def first_contacts(self, k: int) -> 'Dataset':
        """Every scan as it stood after its first ``k`` contacts (a partial scan, laid out and
        padded like a full one): what a recogniser deciding early sees."""
        if k < 1:
            raise ValueError(f'k must be >= 1, got {k}')
        n = np.minimum(self.n_contacts, k)
        kept = np.arange(self.samples.shape[1])[None, :] < n[:, None]
        return Dataset(self.samples * kept[..., None], n, self.labels, self.class_names, self.components,
                       self.encircled, self.scale, {**self.meta, 'first_contacts': int(k)},
                       np.where(kept, self.event_steps, -1), self.points * kept[..., None],
                       None if self.antenna is None else np.where(kept, self.antenna, -1))

    def with_labels(self, labels, class_names) -> 'Dataset':
        """The same scans under other labels and class names (a model that learns them names
        their classes its own way)."""
        labels = np.asarray(labels, dtype=np.int64)
        if labels.shape != self.labels.shape or (len(labels) and not 0 <= labels.min() <= labels.max() < len(class_names)):
            raise ValueError(f'{len(self.labels)} scans need as many labels indexing {len(class_names)} classes')
        return Dataset(self.samples, self.n_contacts, labels, tuple(class_names), self.components, self.encircled,
                       self.scale, dict(self.meta), self.event_steps, self.points, self.antenna)

    def labels_in(self, class_names) -> np.ndarray:
        """Each scan's class as an index into ``class_names`` (another order, or more classes:
        a model's); ValueError naming the classes that are not there."""
        class_names = list(class_names)
        missing = [name for name in self.class_names if name not in class_names]
        if missing:
            raise ValueError(f'the scans\' classes {list(self.class_names)} are not all among {class_names}: '
                             f'not {", ".join(missing)}')
        return np.array([class_names.index(name) for name in self.class_names], dtype=np.int64)[self.labels]

    def subset(self, rows) -> 'Dataset':
        rows = np.asarray(rows)
        return Dataset(self.samples[rows], self.n_contacts[rows], self.labels[rows], self.class_names,
                       self.components, self.encircled[rows], self.scale[rows], dict(self.meta),
                       self.event_steps[rows], self.points[rows], None if self.antenna is None else self.antenna[rows])


def join_objects(datasets) -> Dataset:
    """Scans of different objects as one Dataset: the class names of all, in the order they come
    (three objects' scans and two others' make five classes)."""
    datasets = list(datasets)
    names = tuple(dict.fromkeys(name for d in datasets for name in d.class_names))
    return concatenate([d.with_labels(d.labels_in(names), names) for d in datasets])


def widened(dataset: Dataset, width: int) -> Dataset:
    """The scans laid out ``width`` contacts wide (padding added: zeros, event steps -1), so scans
    traced to different lengths can be joined."""
    extra = width - dataset.samples.shape[1]
    if extra < 0:
        raise ValueError(f'cannot lay {dataset.samples.shape[1]}-contact scans out {width} wide')
    if extra == 0:
        return dataset

    def pad(a, fill):
        return None if a is None else np.concatenate([a, np.full((len(a), extra) + a.shape[2:], fill, a.dtype)], axis=1)
    return Dataset(pad(dataset.samples, 0), dataset.n_contacts, dataset.labels, dataset.class_names,
                   dataset.components, dataset.encircled, dataset.scale, dict(dataset.meta),
                   pad(dataset.event_steps, -1), pad(dataset.points, 0), pad(dataset.antenna, -1))


def concatenate(datasets) -> Dataset:
    """The scans of several Datasets of the same classes and components as one (meta of the first),
    laid out as wide as the widest (``widened``)."""
    datasets = list(datasets)
    width = max(d.samples.shape[1] for d in datasets)
    datasets = [widened(d, width) for d in datasets]
    first = datasets[0]
    for other in datasets[1:]:
        if (other.class_names, other.components) != (first.class_names, first.components):
            raise ValueError(f'cannot join scans of {other.class_names} / {other.components} to '
                             f'{first.class_names} / {first.components}')

    def joined(name):
        return np.concatenate([getattr(d, name) for d in datasets])
    pairs = [d.antenna is not None for d in datasets]
    if any(pairs) and not all(pairs):
        raise ValueError('cannot join pair scans (with antenna tags) and single-antenna scans')
    return Dataset(joined('samples'), joined('n_contacts'), joined('labels'), first.class_names, first.components,
                   joined('encircled'), joined('scale'), dict(first.meta), joined('event_steps'), joined('points'),
                   joined('antenna') if all(pairs) else None)


def single_scan(dims: int, derivatives, third, event_steps, points, class_names,
                contacts: int = SCAN_CONTACTS) -> Dataset:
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

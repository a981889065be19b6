"""From raw contact samples to network inputs (paper figure 5).

The paper's features: the contacts' components serialised (35 x 3 = 105 inputs), each
component rescaled to [-1, 1] with ranges fitted on the training data only, shorter scans
zero-padded. ``components`` picks a subset (figure 10B drops the contact distance).

The feature classes are scikit-learn transformers on Datasets (fitted state ends in ``_``, so
``sklearn.base.clone`` gives an unfitted copy); each saves itself as plain JSON data
(``to_dict`` / ``from_dict``), found again by its ``kind`` in ``FEATURES``.
"""
from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from contour_net.recognition.scans import SCAN_CONTACTS, Dataset


class ContactScaler:
    """Per-component min/max rescaling to [-1, 1], fitted on real (unpadded) contacts only."""

    def __init__(self, components=(0, 1, 2), contacts: int = SCAN_CONTACTS):
        self.components = tuple(int(c) for c in components)
        self.contacts = int(contacts)

    def fit(self, samples: np.ndarray, n_contacts: np.ndarray) -> 'ContactScaler':
        real = _real_mask(samples, n_contacts, self.contacts)
        values = samples[:, :self.contacts, self.components][real]
        if len(values) == 0:
            raise ValueError('no contacts to fit the feature ranges on')
        self.low_ = values.min(axis=0)
        self.high_ = values.max(axis=0)
        return self

    def transform(self, samples: np.ndarray, n_contacts: np.ndarray) -> np.ndarray:
        """(N, contacts * len(components)) inputs; padded contacts are exactly 0."""
        if not hasattr(self, 'low_'):
            raise NotFittedError('ContactScaler is not fitted')
        samples = np.asarray(samples, float)
        if samples.shape[1] < self.contacts:
            pad = np.zeros((len(samples), self.contacts - samples.shape[1], samples.shape[2]))
            samples = np.concatenate([samples, pad], axis=1)
        values = samples[:, :self.contacts, self.components]
        span = np.where(self.high_ > self.low_, self.high_ - self.low_, 1.0)
        scaled = 2.0 * (values - self.low_) / span - 1.0
        scaled[~_real_mask(samples, n_contacts, self.contacts)] = 0.0
        return scaled.reshape(len(samples), -1)


def _real_mask(samples, n_contacts, contacts) -> np.ndarray:
    return np.arange(contacts)[None, :] < np.minimum(np.asarray(n_contacts), contacts)[:, None]


class PaperFeatures(TransformerMixin, BaseEstimator):
    """The paper's inputs for a Dataset: serialised, rescaled contact components."""

    kind = 'paper'

    def __init__(self, components=(0, 1, 2)):
        self.components = components

    def fit(self, dataset, y=None) -> 'PaperFeatures':
        self.scaler_ = ContactScaler(self.components, dataset.samples.shape[1]).fit(dataset.samples, dataset.n_contacts)
        return self

    def transform(self, dataset) -> np.ndarray:
        check_is_fitted(self, 'scaler_')
        return self.scaler_.transform(dataset.samples, dataset.n_contacts)

    @property
    def n_inputs(self) -> int:
        return self.scaler_.contacts * len(self.scaler_.components)

    def to_dict(self) -> dict:
        check_is_fitted(self, 'scaler_')
        s = self.scaler_
        return {'kind': self.kind, 'components': list(s.components), 'contacts': s.contacts,
                'low': s.low_.tolist(), 'high': s.high_.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> 'PaperFeatures':
        features = cls(tuple(int(c) for c in data['components']))
        features.scaler_ = ContactScaler(data['components'], data['contacts'])
        features.scaler_.low_, features.scaler_.high_ = np.array(data['low']), np.array(data['high'])
        if not len(features.scaler_.low_) == len(features.scaler_.high_) == len(features.components):
            raise ValueError('paper feature ranges do not match the components')
        return features


def _sorted_padded(values: np.ndarray, count: np.ndarray, width: int) -> np.ndarray:
    """Per row, the first ``count`` values sorted and resampled to ``width`` quantiles (order-free)."""
    out = np.zeros((len(values), width))
    q = np.linspace(0, 1, width)
    for i, k in enumerate(count):
        if k > 0:
            out[i] = np.quantile(values[i, :k], q)
    return out


def contact_poses(dataset) -> np.ndarray:
    """(N, contacts, 2) each contact's pose: in 3D the azimuth and elevation of its point seen
    from the antenna's base (its joint angles), in 2D its point."""
    if dataset.dims == 3:
        pts = dataset.points
        return np.stack([np.arctan2(pts[..., 1], pts[..., 0]),
                         np.arctan2(pts[..., 2], np.hypot(pts[..., 0], pts[..., 1]))], axis=-1)
    return dataset.points[..., :2]


def merge_repeated(dataset, fraction: float) -> Dataset:
    """The scans with each contact dropped whose pose is within ``fraction`` of the scan's RMS pose
    radius of the last contact kept before it.

    A flexible shaft held at one place reports it more than once (a push reported as a new touch,
    docs/MODEL.md): such contacts add nothing to the outline, and the heading of the tiny step
    between them is noise, which the turning angles between successive steps take in."""
    if not fraction > 0:
        return dataset
    poses, n = contact_poses(dataset), np.minimum(dataset.n_contacts, dataset.samples.shape[1])
    order = np.tile(np.arange(dataset.samples.shape[1]), (len(n), 1))
    count = np.array(n, dtype=np.int64)
    for i, k in enumerate(n):
        if k < 2:
            continue
        rel = poses[i, :k] - poses[i, :k].mean(axis=0)
        reach = fraction * np.sqrt((rel ** 2).sum(axis=1).mean())
        kept = [0]
        for j in range(1, k):
            if np.linalg.norm(poses[i, j] - poses[i, kept[-1]]) > reach:
                kept.append(j)
        order[i, :len(kept)] = kept
        count[i] = len(kept)
    return _contacts_taken(dataset, order, count)


def _contacts_taken(dataset, order: np.ndarray, count: np.ndarray) -> Dataset:
    """The scans with, in place k of scan i, its contact ``order[i, k]`` for the first ``count[i]``
    places (the rest padding: zeros, event steps -1)."""
    real = np.arange(order.shape[1])[None, :] < count[:, None]
    take = lambda a: np.take_along_axis(a, order[..., None] if a.ndim == 3 else order, axis=1)  # noqa: E731
    return Dataset(take(dataset.samples) * real[..., None], count, dataset.labels, dataset.class_names,
                   dataset.components, dataset.encircled, dataset.scale, dict(dataset.meta),
                   np.where(real, take(dataset.event_steps), -1), take(dataset.points) * real[..., None])


def check_merge(merge: float) -> float:
    """``merge`` as a fraction of a scan's pose radius, or ValueError: in [0, 1)."""
    merge = float(merge)
    if not (np.isfinite(merge) and 0 <= merge < 1):
        raise ValueError(f'merge must be in [0, 1) of the scan\'s pose radius, got {merge!r}')
    return merge


def contact_descriptors(dataset, quantiles: int = 9, merge: float = 0.0) -> np.ndarray:
    """Descriptors of a scan invariant to the object's position, size and rotation.

    From the paper's conclusion (phase differences between successive contacts, distances
    between contact points) and the joint angles at contact time that section 3 lists:
      - successive oscillator phase differences (phase of (x', y')), as quantiles;
      - the contact poses in joint space, centred and divided by their RMS radius: quantiles
        of their radii (round silhouettes give equal radii, polygons spread) and of the turning
        angle between successive pose-to-pose steps (sharp corners turn much);
      - steps between successive contacts, relative to their median, as quantiles;
      - contact distance relative to its median, as quantiles (3D; size in 2D is kept as is).

    ``merge``: contacts repeating the last one's pose first merged (``merge_repeated``).
    """
    dataset = merge_repeated(dataset, merge)
    samples, n = dataset.samples, np.minimum(dataset.n_contacts, dataset.samples.shape[1])
    phase = np.arctan2(samples[:, :, 1], samples[:, :, 0])
    dphase = np.angle(np.exp(1j * np.diff(phase, axis=1)))
    k1 = np.maximum(n - 1, 0)
    poses = contact_poses(dataset)
    mask = np.arange(samples.shape[1])[None, :] < n[:, None]
    count = np.maximum(n, 1)[:, None]
    centre = (poses * mask[..., None]).sum(axis=1) / count
    rel = (poses - centre[:, None, :]) * mask[..., None]
    rms = np.sqrt((rel ** 2).sum(axis=(1, 2)) / count[:, 0])
    radius = np.linalg.norm(rel, axis=2) / np.where(rms > 0, rms, 1.0)[:, None]
    step = np.diff(poses, axis=1)
    heading = np.arctan2(step[..., 1], step[..., 0])
    turning = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=1))))
    gaps = np.diff(dataset.event_steps, axis=1).astype(float)
    median_gap = np.array([np.median(g[:k]) if k > 0 else 1.0 for g, k in zip(gaps, k1)])
    gaps = gaps / np.where(median_gap > 0, median_gap, 1.0)[:, None]
    third = samples[:, :, 2]
    if dataset.dims == 3:
        median_d = np.array([np.median(t[:k]) if k > 0 else 1.0 for t, k in zip(third, n)])
        third = third / np.where(median_d > 0, median_d, 1.0)[:, None] - 1.0
    return np.hstack([
        _sorted_padded(dphase, k1, quantiles),
        _sorted_padded(np.abs(dphase), k1, quantiles),
        _sorted_padded(radius, n, quantiles),
        _sorted_padded(turning, np.maximum(n - 2, 0), quantiles),
        _sorted_padded(gaps, k1, quantiles),
        _sorted_padded(third, n, quantiles),
    ])


SILHOUETTE_HARMONICS = 6
SILHOUETTE_GRID = 64


def silhouette_harmonics(dataset, harmonics: int = SILHOUETTE_HARMONICS, grid: int = SILHOUETTE_GRID) -> np.ndarray:
    """How the traced contour of each scan winds round its object, as 3 x ``harmonics`` numbers.

    The contact points, centred on their centroid and divided by their RMS radius, are seen in
    their principal axes: round the smallest-variance axis, three profiles are resampled
    against the angle (``grid`` points) and described by the magnitudes of their first Fourier
    harmonics: the in-plane radius, the height along that axis, and the contact distance along
    the antenna relative to its median (3D; the size in 2D, constant). A ball's trace is a flat
    circle; a cube's or an octahedron's has corners (radius harmonics 3, 4, 6) and dips and
    climbs between them (height and distance harmonics). Magnitudes do not change with the
    start of the trace, the sign of an axis, position, size or rotation. Fewer than 3 contacts
    give zeros.
    """
    points = np.asarray(dataset.points, float)
    n = np.minimum(dataset.n_contacts, points.shape[1])
    out = np.zeros((len(points), 3 * harmonics))
    angles = np.linspace(-np.pi, np.pi, grid, endpoint=False)

    def magnitudes(theta, values):
        profile = np.interp(angles, theta, values, period=2 * np.pi)
        return np.abs(np.fft.rfft(profile))[1:harmonics + 1] / grid, profile.mean()
    for i, k in enumerate(n):
        if k < 3:
            continue
        rel = points[i, :k] - points[i, :k].mean(axis=0)
        rms = np.sqrt((rel ** 2).sum(axis=1).mean())
        if rms == 0:
            continue
        rel /= rms
        _, axes = np.linalg.eigh(np.cov(rel.T))               # ascending variance: axes[:, 0] is the normal
        u, v, height = rel @ axes[:, 2], rel @ axes[:, 1], rel @ axes[:, 0]
        theta = np.arctan2(v, u)
        order = np.argsort(theta)
        radius, mean_radius = magnitudes(theta[order], np.hypot(u, v)[order])
        out[i, :harmonics] = radius / max(mean_radius, 1e-12)
        out[i, harmonics:2 * harmonics], _ = magnitudes(theta[order], height[order])
        distance = dataset.samples[i, :k, 2]
        median = np.median(distance)
        if median > 0:
            out[i, 2 * harmonics:], _ = magnitudes(theta[order], (distance / median - 1.0)[order])
    return out


class InvariantFeatures(TransformerMixin, BaseEstimator):
    """``contact_descriptors`` rescaled to [-1, 1] with training ranges (beyond the paper).
    A subclass describes scans its own way (``_describe``) and is scaled and saved alike."""

    kind = 'invariant'

    def __init__(self, quantiles: int = 9, merge: float = 0.0):
        self.quantiles = quantiles
        self.merge = merge               # contacts repeating a pose merged (merge_repeated); 0: none

    def _describe(self, dataset) -> np.ndarray:
        return contact_descriptors(dataset, self.quantiles, self.merge)

    def fit(self, dataset, y=None) -> 'InvariantFeatures':
        values = self._describe(dataset)
        self.low_, self.high_ = values.min(axis=0), values.max(axis=0)
        return self

    def transform(self, dataset) -> np.ndarray:
        check_is_fitted(self, 'low_')
        values = self._describe(dataset)
        span = np.where(self.high_ > self.low_, self.high_ - self.low_, 1.0)
        return 2.0 * (values - self.low_) / span - 1.0

    @property
    def n_inputs(self) -> int:
        return len(self.low_)

    def to_dict(self) -> dict:
        check_is_fitted(self, 'low_')
        return {'kind': self.kind, 'quantiles': self.quantiles, 'merge': float(self.merge),
                'low': self.low_.tolist(), 'high': self.high_.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> 'InvariantFeatures':
        try:
            merge = check_merge(data.get('merge', 0.0))     # models saved before merging had none
        except ValueError as exc:
            raise ValueError(f'{cls.kind} features: {exc}') from None
        features = cls(int(data['quantiles']), merge)
        features.low_, features.high_ = np.array(data['low']), np.array(data['high'])
        if features.low_.shape != features.high_.shape:
            raise ValueError(f'{cls.kind} feature ranges differ in length')
        return features


class PairFeatures(InvariantFeatures):
    """Early fusion: the invariant descriptors of each antenna's contacts in a pair scan, side by
    side ([first antenna | other]), rescaled to [-1, 1] with training ranges."""

    kind = 'pair'

    def _describe(self, dataset) -> np.ndarray:
        return np.hstack([contact_descriptors(part, self.quantiles, self.merge) for part in split_pair_scans(dataset)])


def split_pair_scans(dataset: Dataset):
    """(first antenna's scans, the other's) of a pair Dataset, each laid out as a single antenna's
    (its contacts in order, zero-padded). The first antenna of a scan is the one of its first contact."""
    if dataset.antenna is None:
        raise ValueError('a pair scan needs each contact\'s antenna (Dataset.antenna)')
    n, width = dataset.antenna.shape
    real = np.arange(width)[None, :] < dataset.n_contacts[:, None]
    first = np.where(dataset.n_contacts > 0, dataset.antenna[:, 0], 0)
    parts = []
    for mine in (dataset.antenna == first[:, None], dataset.antenna == 1 - first[:, None]):
        mine &= real
        order = np.argsort(~mine, axis=1, kind='stable')                   # its contacts first, in order
        parts.append(_contacts_taken(dataset, order, mine.sum(axis=1)))
    return parts


# The feature kinds a model can be trained with and saved as, by name: the paper's 105 raw
# inputs, the invariant descriptors (beyond the paper), or both antennae's of a pair scan.
FEATURES = {cls.kind: cls for cls in (PaperFeatures, InvariantFeatures, PairFeatures)}
FEATURE_KINDS = tuple(FEATURES)


def features_from_dict(data: dict):
    """The fitted feature object ``to_dict`` described (ValueError for an unknown kind)."""
    kind = data.get('kind')
    if kind not in FEATURES:
        raise ValueError(f'unknown feature kind {kind!r} (known: {", ".join(FEATURE_KINDS)})')
    return FEATURES[kind].from_dict(data)

"""Knowing what you don't know: is a scan one of the trained objects at all?

A classifier names one of its classes whatever it touches, and its confidence says which
class, not whether any fits (on torus and octahedron scans the shape model's top probability
separates them from the known objects with an AUROC of only 0.83, docs/REPRODUCTION.md). So the
question goes to the geometry of the trace instead: each known class's silhouette harmonics
(contour_net.recognition.features) are modelled as a Gaussian, and a scan's novelty is its smallest squared
Mahalanobis distance to a class. The threshold is a quantile of the novelty of held-out scans
of the known objects: at 0.99, about 1 % of them are turned away as unknown.
"""
from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from contour_net.recognition.features import SILHOUETTE_GRID, SILHOUETTE_HARMONICS, silhouette_harmonics

COVARIANCE_RIDGE = 1e-3     # added to each standardised class covariance (its smallest variances are ~1e-3)
KNOWN_QUANTILE = 0.99       # of held-out known scans' novelty: the threshold
UNKNOWN_ABOVE = 1.0         # novelty over the threshold beyond which a scan is unknown


class SilhouetteNovelty(BaseEstimator):
    """Per-class Gaussians over standardised silhouette harmonics; novelty = nearest class's
    squared Mahalanobis distance; ``is_unknown`` = novelty above ``threshold_`` (set on held-out
    known scans by ``set_threshold``)."""

    def __init__(self, harmonics: int = SILHOUETTE_HARMONICS, grid: int = SILHOUETTE_GRID):
        self.harmonics = harmonics
        self.grid = grid

    def _describe(self, dataset) -> np.ndarray:
        return (silhouette_harmonics(dataset, self.harmonics, self.grid) - self.centre_) / self.spread_

    def fit(self, dataset) -> 'SilhouetteNovelty':
        """Fit on the training scans of the known classes."""
        raw = silhouette_harmonics(dataset, self.harmonics, self.grid)
        self.centre_, self.spread_ = raw.mean(axis=0), np.where(raw.std(axis=0) > 0, raw.std(axis=0), 1.0)
        values = (raw - self.centre_) / self.spread_
        classes = np.unique(dataset.labels)
        self.means_ = np.stack([values[dataset.labels == c].mean(axis=0) for c in classes])
        ridge = COVARIANCE_RIDGE * np.eye(values.shape[1])
        self.precisions_ = np.stack([np.linalg.inv(np.cov(values[dataset.labels == c].T) + ridge) for c in classes])
        return self

    def score(self, dataset) -> np.ndarray:
        """(N,) novelty of each scan: larger is less like any known class."""
        check_is_fitted(self, 'means_')
        values = self._describe(dataset)
        distances = [np.einsum('ni,ij,nj->n', values - m, p, values - m) for m, p in zip(self.means_, self.precisions_)]
        return np.min(distances, axis=0)

    def set_threshold(self, known_heldout, quantile: float = KNOWN_QUANTILE) -> float:
        """Threshold at the ``quantile`` of the novelty of held-out scans of the known objects."""
        if not 0.5 <= quantile < 1.0:
            raise ValueError(f'quantile must be in [0.5, 1), got {quantile}')
        self.quantile_ = float(quantile)
        self.threshold_ = float(np.quantile(self.score(known_heldout), quantile))
        return self.threshold_

    def relative(self, dataset) -> np.ndarray:
        """(N,) novelty over the threshold: above UNKNOWN_ABOVE (1) is unknown."""
        if getattr(self, 'threshold_', None) is None:
            raise RuntimeError('SilhouetteNovelty has no threshold: set_threshold on held-out known scans')
        return self.score(dataset) / self.threshold_

    def is_unknown(self, dataset) -> np.ndarray:
        return self.relative(dataset) > UNKNOWN_ABOVE

    def to_dict(self) -> dict:
        """Plain JSON data (models are saved without pickle)."""
        check_is_fitted(self, 'means_')
        return {'kind': 'silhouette', 'harmonics': int(self.harmonics), 'grid': int(self.grid),
                'centre': self.centre_.tolist(), 'spread': self.spread_.tolist(), 'means': self.means_.tolist(),
                'precisions': self.precisions_.tolist(), 'threshold': getattr(self, 'threshold_', None),
                'quantile': getattr(self, 'quantile_', None)}

    @classmethod
    def from_dict(cls, data: dict) -> 'SilhouetteNovelty':
        if data.get('kind') != 'silhouette':
            raise ValueError(f'unknown novelty kind {data.get("kind")!r}')
        novelty = cls(int(data['harmonics']), int(data['grid']))
        novelty.centre_, novelty.spread_ = np.array(data['centre']), np.array(data['spread'])
        novelty.means_, novelty.precisions_ = np.array(data['means']), np.array(data['precisions'])
        width = 3 * int(novelty.harmonics)
        if (novelty.centre_.shape != (width,) or novelty.means_.shape[1:] != (width,)
                or novelty.precisions_.shape != (len(novelty.means_), width, width)):
            raise ValueError('novelty model shapes do not match its harmonics')
        novelty.threshold_ = None if data['threshold'] is None else float(data['threshold'])
        novelty.quantile_ = data.get('quantile')
        return novelty

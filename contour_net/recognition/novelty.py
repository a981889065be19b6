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
# Each class's covariance is its scans' scatter shrunk towards the training classes' mean
# covariance with this many scans' weight: nothing for thousands of scans, but a class learnt
# from ten scans (ShapeModel.learn) gets a usable Gaussian in the 18 dimensions.
PRIOR_SCANS = 20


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
        if not np.array_equal(classes, np.arange(len(classes))):
            raise ValueError(f'the detector needs scans of every class 0..{classes.max()}, got {classes.tolist()}')
        self.counts_ = np.array([np.count_nonzero(dataset.labels == c) for c in classes])
        self.means_ = np.stack([values[dataset.labels == c].mean(axis=0) for c in classes])
        self.scatters_ = np.stack([_scatter(values[dataset.labels == c]) for c in classes])
        self.prior_ = np.mean([s / max(n - 1, 1) for s, n in zip(self.scatters_, self.counts_)], axis=0)
        self._update_precisions()
        return self

    def learn(self, dataset) -> 'SilhouetteNovelty':
        """Learn more scans: each class's count, mean and scatter updated exactly (a label one
        past the known classes is a new class); the standardisation, the prior and the threshold
        stay as fitted."""
        check_is_fitted(self, 'counts_')
        values = self._describe(dataset)
        for c in np.unique(dataset.labels):
            mine = values[dataset.labels == c]
            n2, mean2, scatter2 = len(mine), mine.mean(axis=0), _scatter(mine)
            if c == len(self.counts_):
                self.counts_ = np.append(self.counts_, n2)
                self.means_ = np.vstack([self.means_, mean2])
                self.scatters_ = np.concatenate([self.scatters_, scatter2[None]])
                continue
            if c > len(self.counts_):
                raise ValueError(f'class {c} is not the next new class ({len(self.counts_)})')
            n1, mean1 = self.counts_[c], self.means_[c]
            n = n1 + n2
            gap = mean2 - mean1
            self.scatters_[c] = self.scatters_[c] + scatter2 + np.outer(gap, gap) * n1 * n2 / n
            self.means_[c] = mean1 + gap * n2 / n
            self.counts_[c] = n
        self._update_precisions()
        return self

    def _update_precisions(self) -> None:
        ridge = COVARIANCE_RIDGE * np.eye(self.prior_.shape[0])
        self.precisions_ = np.stack([np.linalg.inv((s + PRIOR_SCANS * self.prior_) / (n - 1 + PRIOR_SCANS) + ridge)
                                     for s, n in zip(self.scatters_, self.counts_)])
        self.log_dets_ = np.array([np.linalg.slogdet(p)[1] for p in self.precisions_])   # log |precision|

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
                'quantile': getattr(self, 'quantile_', None), 'counts': self.counts_.tolist(),
                'scatters': self.scatters_.tolist(), 'prior': self.prior_.tolist()}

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
        if 'counts' in data:            # detectors saved before learning was possible have none
            novelty.counts_, novelty.scatters_ = np.array(data['counts']), np.array(data['scatters'])
            novelty.prior_ = np.array(data['prior'])
            if novelty.counts_.shape != (len(novelty.means_),) or novelty.scatters_.shape != novelty.precisions_.shape:
                raise ValueError('novelty model counts and scatters do not match its classes')
            novelty.log_dets_ = np.array([np.linalg.slogdet(p)[1] for p in novelty.precisions_])
        return novelty


def _scatter(values: np.ndarray) -> np.ndarray:
    """Sum of the outer products of ``values`` (N, D) about their mean."""
    centred = values - values.mean(axis=0)
    return centred.T @ centred


# A class the model has learnt from fewer scans than this is named by its silhouettes
# (SilhouetteClasses), not by the network: taught the torus from 10 scans, the shipped model so
# names 94 % of unseen tori, its network alone 49 % (docs/REPRODUCTION.md, "learning on the robot").
FEW_SHOT_SCANS = 100


class SilhouetteClasses:
    """Each class's silhouette harmonics as a Gaussian at every contact count the model knows
    (``SilhouetteNovelty``'s Gaussians, one set per prefix: a partial scan's harmonics are not a
    full one's). A Gaussian with a prior needs few scans, so a class learnt from a handful is
    recognised from them (``few_shot_posterior``) while the network has too few to learn it."""

    def __init__(self, prefixes=(35,)):
        self.prefixes = tuple(sorted(int(k) for k in prefixes))
        self.by_prefix = {}

    def fit(self, dataset) -> 'SilhouetteClasses':
        self.by_prefix = {k: SilhouetteNovelty().fit(dataset.first_contacts(k)) for k in self.prefixes}
        return self

    def learn(self, dataset) -> 'SilhouetteClasses':
        for k, gaussians in self.by_prefix.items():
            gaussians.learn(dataset.first_contacts(k))
        return self

    @property
    def counts(self) -> np.ndarray:
        """Scans learnt per class."""
        return self.by_prefix[self.prefixes[-1]].counts_

    def log_likelihood(self, dataset) -> np.ndarray:
        """(N, C) each scan's Gaussian log-likelihood per class (up to a constant), with the
        Gaussians of the largest prefix up to its contacts (the smallest for shorter scans)."""
        n = np.asarray(dataset.n_contacts)
        out = np.zeros((len(n), len(self.counts)))
        use = np.array([max([k for k in self.prefixes if k <= c] or [self.prefixes[0]]) for c in n])
        for k in np.unique(use):
            rows = np.flatnonzero(use == k)
            g = self.by_prefix[k]
            values = g._describe(dataset.subset(rows))
            out[rows] = np.stack([-0.5 * np.einsum('ni,ij,nj->n', values - m, p, values - m) + 0.5 * d
                                  for m, p, d in zip(g.means_, g.precisions_, g.log_dets_)], axis=1)
        return out

    def few_shot_posterior(self, dataset, network_probabilities: np.ndarray) -> np.ndarray:
        """The network's probabilities with the few-shot classes' (fewer than FEW_SHOT_SCANS
        scans) share taken from the silhouettes: each few-shot class against the likeliest of the
        others by the Gaussians' likelihoods (equal priors), the rest shared out as the network
        has it among the others."""
        few = self.counts < FEW_SHOT_SCANS
        if not few.any():
            return network_probabilities
        ll = self.log_likelihood(dataset)
        others = np.where(few[None, :], -np.inf, ll).max(axis=1)
        contenders = np.column_stack([others, ll[:, few]])
        contenders -= contenders.max(axis=1, keepdims=True)
        share = np.exp(contenders)
        share /= share.sum(axis=1, keepdims=True)
        network = np.where(few[None, :], 0.0, network_probabilities)
        total = network.sum(axis=1, keepdims=True)
        out = network / np.where(total > 0, total, 1.0) * share[:, :1]
        out[:, few] = share[:, 1:]
        return out

    def to_dict(self) -> dict:
        return {'kind': 'silhouette_classes', 'prefixes': list(self.prefixes),
                'by_prefix': {str(k): g.to_dict() for k, g in self.by_prefix.items()}}

    @classmethod
    def from_dict(cls, data: dict) -> 'SilhouetteClasses':
        if data.get('kind') != 'silhouette_classes':
            raise ValueError(f'unknown silhouette classes kind {data.get("kind")!r}')
        out = cls(data['prefixes'])
        out.by_prefix = {int(k): SilhouetteNovelty.from_dict(g) for k, g in data['by_prefix'].items()}
        if sorted(out.by_prefix) != list(out.prefixes) or any(not hasattr(g, 'counts_') for g in out.by_prefix.values()):
            raise ValueError('silhouette classes do not match their prefixes')
        return out

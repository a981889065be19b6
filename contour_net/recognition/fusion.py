"""Recognising with a pair of feelers: the evidence of both antennae of a head, fused (beyond the paper).

Late fusion (``fuse_posteriors``): each antenna's scan goes to the same single-antenna model
(a right antenna is a mirrored left: contour_net.model.pair), and the calibrated posteriors of
the antennae that have their CALIBRATION_FIRST_CONTACT contacts multiply (views of one object,
uniform prior), each raised to the fusion weight: two antennae on one object in one pose
are not independent witnesses, and the plain product (weight 1) counts what they share
twice, deciding too early and too often wrongly. ``fit_fusion_weight`` finds the
weight on calibration pairs as ``calibrate`` finds a model's temperature. ``PairRecognizer`` decides on
the fused posterior by ``Recognizer``'s rule, counting the contacts of both.

Early fusion is a feature kind (contour_net.recognition.features.PairFeatures): one scan of both
antennae's contacts in event order, each tagged with its antenna, into one model trained on pair scans.
"""
from __future__ import annotations

import numpy as np

from typing import TYPE_CHECKING

from contour_net.recognition.calibration import CALIBRATION_FIRST_CONTACT

if TYPE_CHECKING:      # imported where used: the weight below is read by the nodes' settings, which
    from contour_net.recognition.live import Recognition, Recognizer   # the supervisor loads without sklearn


# Fusion weights tried by ``fit_fusion_weight``: from a product barely stronger than one
# antenna (0.3) to one that trusts each antenna more than its own calibration (1.5).
FUSION_WEIGHTS = np.round(np.arange(0.3, 1.5001, 0.05), 2)


def fuse_posteriors(probabilities, counts, informative_from: int = CALIBRATION_FIRST_CONTACT,
                    weight: float = 1.0) -> np.ndarray:
    """(N, C) product of the posteriors (each (N, C)) of the antennae with at least
    ``informative_from`` contacts (``counts``, each (N,)), each to the power ``weight``,
    normalised; where none has, the posterior of the antenna with the most contacts."""
    probabilities = [np.asarray(p, float) for p in probabilities]
    counts = np.stack([np.asarray(c) for c in counts])                     # (sides, N)
    log = np.zeros_like(probabilities[0])
    for p, count in zip(probabilities, counts):
        log += np.where((count >= informative_from)[:, None], weight * np.log(np.maximum(p, 1e-300)), 0.0)
    fused = np.exp(log - log.max(axis=1, keepdims=True))
    fused /= fused.sum(axis=1, keepdims=True)
    none = ~(counts >= informative_from).any(axis=0)
    if none.any():
        best = np.argmax(counts, axis=0)
        stacked = np.stack(probabilities)                                   # (sides, N, C)
        fused[none] = stacked[best[none], np.flatnonzero(none)]
    return fused


def fit_fusion_weight(probabilities, counts, labels, candidates=FUSION_WEIGHTS) -> float:
    """The weight of ``candidates`` whose fused posteriors give the calibration moments (rows:
    each antenna's posterior (M, C) and contacts (M,) at one moment of a calibration pair, the
    true class ``labels`` (M,)) the smallest negative log-likelihood (the first of equals)."""
    labels = np.asarray(labels)
    if not len(labels):
        raise ValueError('fitting a fusion weight needs calibration moments')
    rows = np.arange(len(labels))
    losses = [-np.mean(np.log(np.maximum(fuse_posteriors(probabilities, counts, weight=w)[rows, labels], 1e-300)))
              for w in candidates]
    return float(candidates[int(np.argmin(losses))])


# The weight the pair study fitted for `independent` pairs on its calibration pairs (docs/REPRODUCTION.md,
# "A pair of feelers"): classifier_node's default for a head.
PAIR_FUSION_WEIGHT = 0.75


class PairRecognizer:
    """``Recognizer``'s decision on the fused evidence of a head's antennae (late fusion): the
    contacts of all count towards ``min_contacts`` and ``contacts``."""

    def __init__(self, recognizer: Recognizer, weight: float = PAIR_FUSION_WEIGHT):
        if not (np.isfinite(weight) and weight > 0):
            raise ValueError(f'the fusion weight must be > 0, got {weight!r}')
        self.recognizer, self.weight = recognizer, float(weight)
        self.model = recognizer.model

    def decide(self, scans) -> Recognition | None:
        """scans: each antenna's ContactScan (contact points in its own antenna's frame)."""
        counts = [len(scan) for scan in scans]
        total = sum(counts)
        if not self.recognizer.worth_asking(total):
            return None
        names = self.model.class_names
        posteriors = [self.model.probabilities(scan.dataset(names)) if len(scan) else
                      np.full((1, len(names)), 1.0 / len(names)) for scan in scans]
        fused = fuse_posteriors(posteriors, [np.array([c]) for c in counts], weight=self.weight)[0]
        best = int(np.argmax(fused))
        contacts = min(total, self.recognizer.contacts)
        if not self.recognizer.decides(contacts, fused[best]):
            return None
        from contour_net.recognition.live import Recognition
        return Recognition(names[best], float(fused[best]), {n: float(p) for n, p in zip(names, fused)}, contacts,
                           total < self.recognizer.contacts)

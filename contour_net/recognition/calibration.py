"""Confidence that means what it says: temperature scaling and the expected calibration error.

No-Prop-fast's outputs are least-squares fits to one-out-of-n targets, not log-probabilities;
their softmax at a fixed temperature is a score. Temperature scaling (Guo et al. 2017) fits the
one number that divides the outputs before the softmax, by maximum likelihood on held-out scans,
so that of the decisions made with confidence p about a share p is right. It keeps every
argmax, so accuracy is untouched.
"""
from __future__ import annotations

import numpy as np

TEMPERATURE_BOUNDS = (1e-3, 10.0)
# Calibration, and its check, see each held-out scan after every contact from this one on:
# early decisions are made there.
CALIBRATION_FIRST_CONTACT = 5
ECE_BINS = 15


def softmax(scores: np.ndarray, temperature: float) -> np.ndarray:
    """Row-wise softmax of ``scores / temperature``."""
    z = np.asarray(scores, float) / temperature
    z = z - z.max(axis=-1, keepdims=True)
    weights = np.exp(z)
    return weights / weights.sum(axis=-1, keepdims=True)


def negative_log_likelihood(scores: np.ndarray, labels: np.ndarray, temperature: float) -> float:
    """Mean -log p(true class) of held-out scans."""
    z = np.asarray(scores, float) / temperature
    z = z - z.max(axis=1, keepdims=True)
    log_p = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    return float(-np.mean(log_p[np.arange(len(z)), labels]))


def fit_temperature(scores: np.ndarray, labels: np.ndarray) -> float:
    """The temperature that maximises the likelihood of ``labels`` (held-out scans)."""
    scores, labels = np.asarray(scores, float), np.asarray(labels, dtype=np.int64)
    if scores.ndim != 2 or len(scores) != len(labels) or len(scores) == 0:
        raise ValueError(f'need (N, classes) scores for N labels, got {scores.shape} for {labels.shape}')
    # the likelihood is smooth and unimodal in log T; search there
    from scipy.optimize import minimize_scalar     # here: the nodes' settings read this module's constants
    best = minimize_scalar(lambda log_t: negative_log_likelihood(scores, labels, np.exp(log_t)),
                           bounds=np.log(TEMPERATURE_BOUNDS), method='bounded', options={'xatol': 1e-6})
    return float(np.exp(best.x))


def confidence_bins(probabilities: np.ndarray, labels: np.ndarray, bins: int = ECE_BINS) -> list[tuple]:
    """(share of decisions, mean confidence, accuracy) of every non-empty equal-width bin of
    the top-label confidence: the reliability diagram, and the terms of the ECE."""
    probabilities = np.asarray(probabilities, float)
    confidence = probabilities.max(axis=1)
    right = probabilities.argmax(axis=1) == np.asarray(labels)
    which = np.minimum((confidence * bins).astype(int), bins - 1)     # confidence 1.0 goes in the last bin
    return [(float(np.mean(which == b)), float(confidence[which == b].mean()), float(right[which == b].mean()))
            for b in range(bins) if np.any(which == b)]


def expected_calibration_error(probabilities: np.ndarray, labels: np.ndarray, bins: int = ECE_BINS) -> float:
    """Top-label ECE: over equal-width confidence bins, the share of decisions in the bin times
    |accuracy - mean confidence| there, summed."""
    return float(sum(share * abs(accuracy - confidence)
                     for share, confidence, accuracy in confidence_bins(probabilities, labels, bins)))

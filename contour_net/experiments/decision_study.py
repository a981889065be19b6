"""Recognising sooner and knowing what you don't know, measured on held-out scans.

``contacts_study``: accuracy against the number of contacts, the calibration error of the
confidence before and after temperature scaling, and what early decisions (classifier_node's
rule, ``Recognizer.decides``) cost and save. ``unknown_study``: how well the unknown-object
detector separates objects the model never saw from the ones it knows, and what the threshold
does to both.
"""
from __future__ import annotations

import numpy as np
from sklearn.metrics import roc_auc_score, roc_curve

from contour_net.recognition.calibration import (CALIBRATION_FIRST_CONTACT, confidence_bins, expected_calibration_error,
                                                 softmax)
from contour_net.recognition.live import Recognizer
from contour_net.recognition.scans import SCAN_CONTACTS

COUNTS = tuple(range(5, 36, 5))          # contact counts of the accuracy curve
EARLY_THRESHOLDS = (0.9, 0.95, 0.98, 0.99, 0.995, 0.999)
EARLY_MIN_CONTACTS = 10
RELIABILITY_BINS = 10


def scores_by_count(model, dataset, counts) -> np.ndarray:
    """(N, len(counts), classes): the model's outputs on every scan after each count of contacts."""
    return np.stack([model.scores(dataset.first_contacts(k)) for k in counts], axis=1)


def probabilities_by_count(model, dataset, counts) -> np.ndarray:
    """(N, len(counts), classes): the model's probabilities (what classifier_node's confidence is)
    on every scan after each count of contacts: what an early decision's rule is asked with."""
    return np.stack([model.probabilities(dataset.first_contacts(k)) for k in counts], axis=1)


def decision_points(probabilities: np.ndarray, recognizer: Recognizer) -> tuple:
    """(contact each scan is decided at, its guess) for (N, contacts, classes) probabilities after
    1..contacts contacts: where ``recognizer`` first decides, else after the last."""
    n, counts, _ = probabilities.shape
    confidence = probabilities.max(axis=2)
    decided = np.zeros(n, dtype=bool)
    at = np.full(n, counts)
    for k in range(1, counts + 1):
        now = ~decided & recognizer.decides(k, confidence[:, k - 1])
        at[now] = k
        decided |= now
    return at, probabilities[np.arange(n), at - 1].argmax(axis=1)


def early_decisions(probabilities: np.ndarray, labels, recognizer: Recognizer) -> dict:
    """Where ``recognizer`` decides each scan, given (N, contacts, classes) probabilities after
    1..contacts contacts: accuracy of the decisions and the mean contact they came at."""
    at, guess = decision_points(probabilities, recognizer)
    return {'threshold': recognizer.confidence_threshold, 'min_contacts': recognizer.min_contacts,
            'accuracy': float(np.mean(guess == labels)), 'mean_contacts': float(at.mean()),
            'early_share': float(np.mean(at < recognizer.contacts))}


def reliability(probabilities: np.ndarray, labels, bins: int = RELIABILITY_BINS) -> dict:
    """Mean confidence and accuracy per confidence bin (the reliability diagram)."""
    share, confidence, accuracy = zip(*confidence_bins(probabilities, labels, bins))
    return {'confidence': list(confidence), 'accuracy': list(accuracy), 'share': list(share)}


def contacts_study(model, test, full_scan_model=None, contacts: int = SCAN_CONTACTS) -> dict:
    """The shipped recogniser ``model`` on held-out scans ``test``; ``full_scan_model`` (the
    same network trained on whole scans only) for comparison."""
    labels = test.labels
    every = list(range(1, contacts + 1))
    scores = scores_by_count(model, test, every)
    temperature = model.temperature
    before = float(model.meta.get('calibration', {}).get('temperature_before', temperature))
    pooled = scores[:, CALIBRATION_FIRST_CONTACT - 1:].reshape(-1, scores.shape[2])   # as the model was calibrated
    pooled_labels = np.repeat(labels, contacts - CALIBRATION_FIRST_CONTACT + 1)
    raw, calibrated = softmax(pooled, before), softmax(pooled, temperature)
    probabilities = softmax(scores, temperature)
    result = {
        'experiment': 'contacts', 'scans': int(len(labels)), 'test': dict(test.meta),
        'contacts': list(COUNTS),
        'accuracy': [float(np.mean(scores[:, k - 1].argmax(axis=1) == labels)) for k in COUNTS],
        'temperature_before': before, 'temperature': temperature,
        'ece_before': expected_calibration_error(raw, pooled_labels),
        'ece_after': expected_calibration_error(calibrated, pooled_labels),
        'reliability_before': reliability(raw, pooled_labels),
        'reliability_after': reliability(calibrated, pooled_labels),
        'early': [early_decisions(probabilities, labels, Recognizer(model, contacts, t, EARLY_MIN_CONTACTS))
                  for t in EARLY_THRESHOLDS],
    }
    if full_scan_model is not None:
        result['accuracy_full_scan_model'] = [float(np.mean(full_scan_model.predict_index(test.first_contacts(k))
                                                            == labels)) for k in COUNTS]
    return result


def unknown_study(model, known, unknown) -> dict:
    """The detector of ``model`` on held-out scans of the known classes and of objects never trained on."""
    novelty = model.novelty
    known_scores, unknown_scores = novelty.score(known), novelty.score(unknown)
    is_unknown = np.r_[np.zeros(len(known_scores)), np.ones(len(unknown_scores))]
    scores = np.r_[known_scores, unknown_scores]
    fpr, tpr, _ = roc_curve(is_unknown, scores)
    keep = np.unique(np.linspace(0, len(fpr) - 1, 200).astype(int))
    guess = model.predict_index(known)
    accepted = known_scores <= novelty.threshold_
    top_known = model.probabilities(known).max(axis=1)
    top_unknown = model.probabilities(unknown).max(axis=1)
    return {
        'experiment': 'unknown', 'known': list(known.class_names), 'unknown': list(unknown.class_names),
        'known_scans': int(len(known_scores)), 'unknown_scans': int(len(unknown_scores)),
        'auroc': float(roc_auc_score(is_unknown, scores)),
        'auroc_by_unknown_object': {name: float(roc_auc_score(
            np.r_[np.zeros(len(known_scores)), np.ones(int((unknown.labels == c).sum()))],
            np.r_[known_scores, unknown_scores[unknown.labels == c]])) for c, name in enumerate(unknown.class_names)},
        'auroc_top_probability': float(roc_auc_score(is_unknown, -np.r_[top_known, top_unknown])),
        'threshold': float(novelty.threshold_), 'threshold_quantile': novelty.quantile_,
        'known_accuracy': float(np.mean(accepted & (guess == known.labels))),
        'known_accuracy_without_rejection': float(np.mean(guess == known.labels)),
        'known_rejected': float(np.mean(~accepted)),
        'unknown_rejected': float(np.mean(unknown_scores > novelty.threshold_)),
        'roc': {'false_positive_rate': fpr[keep].tolist(), 'true_positive_rate': tpr[keep].tolist()},
        'novelty_known': np.quantile(known_scores, np.linspace(0, 1, 101)).tolist(),
        'novelty_unknown': np.quantile(unknown_scores, np.linspace(0, 1, 101)).tolist(),
    }


def contacts_lines(result) -> list:
    """The table `contour-net evaluate --experiment contacts` prints with its figure."""
    lines = ['contacts   ' + ' '.join(f'{k:6d}' for k in result['contacts']),
             'accuracy % ' + ' '.join(f'{100 * a:6.1f}' for a in result['accuracy'])]
    if 'accuracy_full_scan_model' in result:
        lines.append('whole-scan ' + ' '.join(f'{100 * a:6.1f}' for a in result['accuracy_full_scan_model']))
    lines.append(f'expected calibration error {100 * result["ece_before"]:.2f} % (T {result["temperature_before"]:g}) '
                 f'-> {100 * result["ece_after"]:.2f} % (T {result["temperature"]:.4f})')
    lines.append(f'early decisions from {result["early"][0]["min_contacts"]} contacts: threshold, accuracy, mean contacts')
    lines += [f'  {p["threshold"]:6g}   {100 * p["accuracy"]:5.1f} %   {p["mean_contacts"]:5.1f}' for p in result['early']]
    return lines


def unknown_lines(result) -> list:
    """The table `contour-net evaluate --experiment unknown` prints with its figure."""
    by_object = ', '.join(f'{k} {v:.3f}' for k, v in result['auroc_by_unknown_object'].items())
    return [f'AUROC known vs unknown {result["auroc"]:.3f} ({by_object}); top class probability alone '
            f'{result["auroc_top_probability"]:.3f}',
            f'threshold {result["threshold"]:.2f} ({100 * result["threshold_quantile"]:g}th percentile of held-out '
            'known scans)',
            f'known objects: accuracy {100 * result["known_accuracy"]:.1f} % ({100 * result["known_rejected"]:.1f} % '
            f'called unknown; {100 * result["known_accuracy_without_rejection"]:.1f} % without rejection)',
            f'unknown objects called unknown: {100 * result["unknown_rejected"]:.1f} %']

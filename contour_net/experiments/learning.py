"""Learning on the robot (beyond the paper): a trained model taught a new object from a few scans.

``learn_study`` teaches copies of a model the new object from 1, 3, 10, 30 of the same scans
(``ShapeModel.learn``: the network's output layer re-solved from its kept statistics, the
silhouette Gaussians and the unknown-object detector updated) and scores each on unseen scans of
the new object and of the old ones: accuracy on whole scans, and for the old objects the
calibration of the confidence over contact counts (its expected calibration error before and
after teaching: the temperature is not refitted).
"""
from __future__ import annotations

import copy

import numpy as np

from contour_net.recognition.calibration import expected_calibration_error

LEARN_SHOTS = (1, 3, 10, 30)
CALIBRATION_CONTACTS = tuple(range(5, 36, 5))


def _old_calibration(model, old) -> float:
    """ECE of the confidence on the old objects' scans seen after every CALIBRATION_CONTACTS count."""
    probabilities = np.concatenate([model.probabilities(old.first_contacts(k)) for k in CALIBRATION_CONTACTS])
    labels = np.tile(old.labels_in(model.class_names), len(CALIBRATION_CONTACTS))
    return expected_calibration_error(probabilities, labels)


def learn_study(model, teach, new_test, old_test, shots=LEARN_SHOTS, progress=None) -> dict:
    """teach: scans of the new object (the first ``shots`` of them are taught); new_test, old_test:
    unseen scans of it and of the objects the model knows."""
    if len(teach.labels) < max(shots):
        raise ValueError(f'{len(teach.labels)} scans to teach from, {max(shots)} asked for')
    name = teach.class_names[int(teach.labels[0])]
    old_truth = np.asarray(old_test.class_names)[old_test.labels]
    result = {'experiment': 'learn', 'new_object': name, 'old_objects': list(model.class_names),
              'shots': list(shots), 'new_test_scans': int(len(new_test.labels)),
              'old_test_scans': int(len(old_test.labels)), 'new_accuracy': [], 'old_accuracy': [],
              'new_accuracy_network': [], 'new_called_unknown': [], 'old_ece': [],
              'old_accuracy_before': float(np.mean(model.predict(old_test) == old_truth)),
              'old_ece_before': _old_calibration(model, old_test)}
    for k in shots:
        taught = copy.deepcopy(model)
        taught.learn(teach.subset(np.arange(k)), label=name)
        result['new_accuracy'].append(float(np.mean(taught.predict(new_test) == name)))
        result['old_accuracy'].append(float(np.mean(taught.predict(old_test) == old_truth)))
        network = np.argmax(taught.scores(new_test), axis=1)
        result['new_accuracy_network'].append(float(np.mean(np.asarray(taught.class_names)[network] == name)))
        result['new_called_unknown'].append(float(np.mean(taught.novelty.is_unknown(new_test)))
                                            if taught.novelty is not None else None)
        result['old_ece'].append(_old_calibration(taught, old_test))
        if progress is not None:
            progress(1)
    return result


def learn_lines(result) -> list:
    lines = [f'taught {result["new_object"]} from   new accuracy   (network alone)   old accuracy   old ECE',
             f'{"(before)":>20s}   {"":12s}   {"":15s}   {100 * result["old_accuracy_before"]:9.1f} %   '
             f'{100 * result["old_ece_before"]:5.2f} %']
    lines += [f'{k:>14d} scans   {100 * new:9.1f} %   {100 * net:12.1f} %   {100 * old:9.1f} %   {100 * ece:5.2f} %'
              for k, new, net, old, ece in zip(result['shots'], result['new_accuracy'], result['new_accuracy_network'],
                                               result['old_accuracy'], result['old_ece'])]
    return lines

"""Cross-validated accuracy of any scikit-learn classifier on contact datasets (section 3.2).

k-fold cross-validation repeated R times (paper: 10 folds, 25 repetitions) with a fresh
shuffle and a fresh network seed each repetition. The input scaling is fitted on each
fold's training part only, so the test fold never informs it.
"""
from __future__ import annotations

import time

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold
from sklearn.multiclass import OneVsRestClassifier
from sklearn.neural_network import MLPClassifier
from sklearn.svm import SVC

from contour_net.recognition.classifier import NoPropFast
from contour_net.recognition.features import PaperFeatures
from contour_net.experiments.parallel import run_tasks

SVM_SIGMA = 4.2     # paper section 3.4: Matlab svmtrain rbf_sigma = 4.2, boxconstraint = 10


def paper_algorithms(random_state=0) -> dict:
    """The three classifiers of figure 11, configured as the paper describes."""
    return {
        'noprop': NoPropFast(n_hidden=3000, weight_range=0.5, random_state=random_state),
        # one-against-all RBF SVMs; Matlab's exp(-|u-v|^2 / (2 sigma^2)) is gamma = 1 / (2 sigma^2)
        'svm': OneVsRestClassifier(SVC(kernel='rbf', gamma=1.0 / (2 * SVM_SIGMA ** 2), C=10.0)),
        # Matlab patternnet(64) with its defaults: scaled conjugate gradients (sklearn has none;
        # adam stands in), 15 % of the training data held out for validation and training
        # stopped after 6 validation checks without improvement (max_fail = 6)
        'mlp': MLPClassifier(hidden_layer_sizes=(64,), early_stopping=True, validation_fraction=0.15,
                             n_iter_no_change=6, max_iter=1000, random_state=random_state),
    }


def fit_and_score(estimator, dataset, features, components, train, test, random_state):
    """One fold: fit the features and a clone of the estimator on ``train``, score on ``test``.
    Returns (accuracy, seconds the classifier's fit took). A task of ``cross_validate``."""
    extractor = clone(features) if features is not None else PaperFeatures(components)
    train_set, test_set = dataset.subset(train), dataset.subset(test)
    x_train = extractor.fit(train_set).transform(train_set)
    model = clone(estimator)
    if 'random_state' in model.get_params():
        model.set_params(random_state=random_state)
    t0 = time.perf_counter()
    model.fit(x_train, dataset.labels[train])
    train_s = time.perf_counter() - t0
    predicted = model.predict(extractor.transform(test_set))
    return float(np.mean(predicted == dataset.labels[test])), train_s


def cross_validate(estimator, dataset, components=(0, 1, 2), folds: int = 10, repeats: int = 1,
                   seed: int = 0, progress=None, features=None, groups=None) -> dict:
    """Accuracy of every fold of every repetition, and the training time of each fit.

    features: a fit/transform object on Datasets (default: the paper's, ``PaperFeatures``);
    it is fitted on each training part only. Training time counts the classifier's fit.
    groups: one id per scan (e.g. the trace it was cut from); scans of a group then stay in
    one fold (StratifiedGroupKFold), so no test scan has a sibling in training.
    The folds x repeats fits are independent tasks (contour_net.experiments.parallel): each is seeded by
    its own (repeat, fold), so the accuracies are the same wherever they ran.
    """
    labels = dataset.labels
    tasks = []
    for repeat in range(repeats):
        splitter = (StratifiedKFold if groups is None else StratifiedGroupKFold)(
            n_splits=folds, shuffle=True, random_state=seed + repeat)
        for fold, (train, test) in enumerate(splitter.split(labels, labels, groups)):
            tasks.append((estimator, dataset, features, components, train, test,
                          seed * 1000 + repeat * folds + fold))
    results = run_tasks(fit_and_score, tasks, progress=progress)
    accuracy = np.array([a for a, _ in results])
    train_s = [t for _, t in results]
    return {'accuracy_mean': float(accuracy.mean()), 'accuracy_min': float(accuracy.min()),
            'accuracy_max': float(accuracy.max()), 'accuracy_median': float(np.median(accuracy)),
            'train_s': float(np.mean(train_s)), 'train_s_sd': float(np.std(train_s)),
            'folds': folds, 'repeats': repeats, 'accuracies': accuracy.tolist()}


def score_model(model, dataset) -> dict:
    """A trained ShapeModel on a Dataset: accuracy and the confusion matrix (rows true, columns
    predicted, in the model's class order). The dataset's classes are matched to the model's by
    name (scans of some of its objects, e.g. of one it learnt, are scored too); ValueError when the
    dataset has a class the model does not know."""
    from sklearn.metrics import confusion_matrix
    truth = dataset.labels_in(model.class_names)
    predicted = model.predict_index(dataset)
    confusion = confusion_matrix(truth, predicted, labels=np.arange(len(model.class_names)))
    return {'accuracy': float(np.mean(predicted == truth)), 'n': int(len(predicted)),
            'class_names': list(model.class_names), 'confusion': confusion.tolist()}

"""Cross-validation as the paper runs it."""
import warnings

import numpy as np

from contour_net.recognition.classifier import NoPropFast
from contour_net.experiments.evaluation import cross_validate
from contour_net.recognition.features import PaperFeatures


def test_cross_validation_fits_the_scaling_inside_each_fold(small_3d):
    calls = []

    class Spy(PaperFeatures):
        def fit(self, dataset):
            calls.append(len(dataset.labels))
            return super().fit(dataset)

    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        result = cross_validate(NoPropFast(n_hidden=20), small_3d, folds=4, features=Spy())
    assert calls == [18, 18, 18, 18]          # 3 of 4 folds of 24 scans, never the whole set
    assert len(result['accuracies']) == 4


def test_folds_grouped_by_trace_keep_copies_of_a_scan_out_of_its_test_fold(small_3d):
    """Three exact copies of every scan: with random folds a test scan's copies are in training
    and a network that memorises gets nearly all right; grouped by scan, it has to generalise."""
    from contour_net.recognition.classifier import NoPropFast
    from contour_net.recognition.scans import concatenate
    copies = concatenate([small_3d] * 3)
    groups = np.tile(np.arange(len(small_3d.labels)), 3)
    net = NoPropFast(n_hidden=400, ridge=1e-8, random_state=0)
    leaky = cross_validate(net, copies, folds=4, seed=0)['accuracy_mean']
    grouped = cross_validate(net, copies, folds=4, seed=0, groups=groups)['accuracy_mean']
    assert leaky >= 0.95 and grouped < leaky - 0.1

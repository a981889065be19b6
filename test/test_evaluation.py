"""Cross-validation as the paper runs it."""
import warnings

from contour_net.classifier import NoPropFast
from contour_net.evaluation import cross_validate
from contour_net.features import PaperFeatures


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

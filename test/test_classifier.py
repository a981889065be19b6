"""No-Prop-fast and the shape model: the estimator, its least-squares solution, model files."""
import inspect
import unittest

import numpy as np
import pytest
from sklearn.utils.estimator_checks import check_estimator

from contour_net.recognition.classifier import MODEL_FORMAT, NoPropFast, ShapeModel
from contour_net.recognition.features import InvariantFeatures, PaperFeatures
from contour_net.recognition.npzio import NpzFileError, save_npz


# scikit-learn before 1.6 (Ubuntu 24.04's python3-sklearn for ROS Jazzy is 1.4) has no
# ``on_fail`` to report each check, and fewer checks: 49 pass there, 59 with the pinned version.
CHECKS_REPORTED = 'on_fail' in inspect.signature(check_estimator).parameters
CHECKS_PASSED_AT_LEAST = 50 if CHECKS_REPORTED else 45


def estimator_check_results(estimator) -> list:
    """check_estimator's results, a dict per check; run one by one where it cannot report them."""
    if CHECKS_REPORTED:
        return check_estimator(estimator, on_fail=None)
    results = []
    for each, check in check_estimator(estimator, generate_only=True):
        name = getattr(check, 'func', check).__name__
        try:
            check(each)
            results.append({'check_name': name, 'status': 'passed', 'exception': None})
        except unittest.SkipTest as skipped:
            results.append({'check_name': name, 'status': 'skipped', 'exception': skipped})
        except Exception as error:      # noqa: BLE001 (a failed check, reported below)
            results.append({'check_name': name, 'status': 'failed', 'exception': error})
    return results


def test_no_prop_fast_passes_scikit_learns_estimator_checks():
    """All checks of check_estimator; only those sklearn itself skips (array API without
    SCIPY_ARRAY_API, pandas not installed) do not run."""
    results = estimator_check_results(NoPropFast(n_hidden=40, random_state=0))
    failed = [(r['check_name'], str(r['exception'])[:200]) for r in results if r['status'] == 'failed']
    assert not failed
    assert sum(r['status'] == 'passed' for r in results) >= CHECKS_PASSED_AT_LEAST


def test_no_prop_fast_solves_the_regularised_least_squares_problem():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 5))
    y = (x[:, 0] + x[:, 1] > 0).astype(int)
    net = NoPropFast(n_hidden=30, ridge=0.5, random_state=1).fit(x, y)
    hidden = np.tanh(x @ net.hidden_weights_ + net.hidden_bias_)
    targets = np.eye(2)[y]
    expected = np.linalg.solve(hidden.T @ hidden + 0.5 * np.eye(30), hidden.T @ targets)
    np.testing.assert_allclose(net.output_weights_, expected, rtol=1e-8, atol=1e-10)
    assert np.abs(net.hidden_weights_).max() <= 0.5 and np.abs(net.hidden_bias_).max() <= 0.5
    assert net.score(x, y) > 0.9


def test_model_save_load_gives_identical_predictions(small_3d, tmp_path):
    for features in (PaperFeatures(), InvariantFeatures()):
        model = ShapeModel.train(small_3d, features=features, n_hidden=60, random_state=3)
        loaded = ShapeModel.load(model.save(tmp_path / 'm.npz'))
        assert np.array_equal(loaded.probabilities(small_3d), model.probabilities(small_3d))
        assert loaded.class_names == small_3d.class_names


def test_a_truncated_or_wrong_version_model_is_refused_by_name(small_3d, tmp_path):
    model = ShapeModel.train(small_3d, n_hidden=20, random_state=0)
    path = model.save(tmp_path / 'good.npz')
    cut = tmp_path / 'truncated.npz'
    cut.write_bytes(open(path, 'rb').read()[:1000])
    with pytest.raises(NpzFileError, match='truncated.npz.*(truncated|corrupt)'):
        ShapeModel.load(cut)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays['format_version'] = np.array(MODEL_FORMAT + 1)
    with pytest.raises(NpzFileError, match='future.npz: model format'):
        ShapeModel.load(save_npz(tmp_path / 'future.npz', arrays))
    arrays['format_version'] = np.array(MODEL_FORMAT)
    arrays['hidden_bias'] = arrays['hidden_bias'][:-1]
    with pytest.raises(NpzFileError, match='mismatch.npz: inconsistent shapes'):
        ShapeModel.load(save_npz(tmp_path / 'mismatch.npz', arrays))
    with pytest.raises(NpzFileError, match='dataset.npz: not a contour_net model'):
        ShapeModel.load(small_3d.save(tmp_path / 'dataset.npz'))
    text = tmp_path / 'notes.npz'
    text.write_text('weights: 0.5\n')                  # a text file: numpy alone calls it "pickled data"
    with pytest.raises(NpzFileError, match=r"notes.npz: not a contour_net model: not an npz archive \(it starts "
                                           r"with b'weig'") as refused:
        ShapeModel.load(text)
    assert 'pickle' not in str(refused.value)


def test_the_packaged_models_recognise_unseen_scans_each_those_it_was_trained_for():
    """The shipped models on 300 scans traced afresh (a seed no model was trained on): the
    default one with the true distances along the antenna, tip_distance with the distance every
    contact_node reports (the tip), search_recovery on scans of the striding controller: each
    names most of its own right and beats the default one on them, which the default model was
    not trained for."""
    import dataclasses
    from contour_net.experiments.dataset import generate_dataset
    from contour_net.recognition.models import PACKAGED_MODELS, model_path
    from contour_net.model.params import default_params
    from contour_net.recognition.classifier import ShapeModel
    scans = generate_dataset(3, 100, default_params(3), seed=4242, workers=2)
    tip = scans.with_tip_distance(38.0)
    assert np.all(tip.samples[:, :, 2][np.arange(35)[None, :] < tip.n_contacts[:, None]] == 38.0)
    strides = generate_dataset(3, 100, dataclasses.replace(default_params(3), search_recovery=True), seed=4242,
                               workers=2)
    accuracy = {}
    for name in PACKAGED_MODELS:
        model = ShapeModel.load(model_path(name))
        for kind, data in (('true', scans), ('tip', tip), ('strides', strides)):
            accuracy[name, kind] = float((model.predict_index(data) == data.labels).mean())
    print(accuracy)
    assert accuracy['default', 'true'] >= 0.9 and accuracy['tip_distance', 'tip'] >= 0.9
    assert accuracy['search_recovery', 'strides'] >= 0.9
    assert accuracy['tip_distance', 'tip'] >= accuracy['default', 'tip']
    assert accuracy['search_recovery', 'strides'] > accuracy['default', 'strides'] + 0.2


def test_a_calibrated_model_with_a_detector_round_trips_and_a_broken_detector_is_refused_by_name(small_3d, tmp_path):
    from contour_net.recognition.npzio import json_array
    model = ShapeModel.train(small_3d, features=InvariantFeatures(), prefixes=(10, 35), n_hidden=60, random_state=3)
    assert len(model.meta['prefixes']) == 2
    calibration = model.calibrate(small_3d, range(5, 36))
    assert calibration['temperature'] == model.temperature != calibration['temperature_before']
    assert model.network.get_params()['temperature'] == calibration['temperature_before']   # the network's own is kept
    model.fit_novelty(small_3d, small_3d, quantile=0.9)
    loaded = ShapeModel.load(model.save(tmp_path / 'm.npz'))
    assert np.array_equal(loaded.probabilities(small_3d), model.probabilities(small_3d))
    assert np.array_equal(loaded.novelty.relative(small_3d), model.novelty.relative(small_3d))
    with np.load(tmp_path / 'm.npz') as data:
        arrays = {k: data[k] for k in data.files}
    arrays['novelty'] = json_array({**model.novelty.to_dict(), 'means': [[0.0, 1.0]]})
    with pytest.raises(NpzFileError, match='broken.npz: unreadable .*novelty'):
        ShapeModel.load(save_npz(tmp_path / 'broken.npz', arrays))


def test_recognition_parts_follow_scikit_learns_conventions(small_3d):
    """Fitted state ends in `_`, so clone gives an unfitted copy with the same parameters; every
    fitted part saves itself and is found again by its kind; a shipped model file of format 1 (saved
    before the temperature was kept apart from the network's) loads with the calibrated temperature."""
    from sklearn.base import clone
    from sklearn.exceptions import NotFittedError
    from contour_net.recognition.features import FEATURES, features_from_dict
    from contour_net.recognition.models import model_path
    from contour_net.recognition.novelty import SilhouetteNovelty
    for features in (PaperFeatures(components=(0, 1)), InvariantFeatures(quantiles=5)):
        fitted = features.fit(small_3d)
        copy = clone(fitted)
        assert copy.get_params() == fitted.get_params() and type(copy) is type(fitted)
        with pytest.raises(NotFittedError):
            copy.transform(small_3d)
        again = features_from_dict(fitted.to_dict())
        assert type(again) is FEATURES[fitted.to_dict()['kind']] is type(fitted)
        assert np.array_equal(again.transform(small_3d), fitted.transform(small_3d))
    novelty = SilhouetteNovelty().fit(small_3d)
    assert not hasattr(clone(novelty), 'means_') and hasattr(novelty, 'means_')
    shipped = ShapeModel.load(model_path('search_recovery'))
    with np.load(model_path('search_recovery')) as data:
        assert 'temperature' not in data.files and int(data['format_version']) == 1      # the old layout
    assert not shipped.learnable
    assert shipped.temperature == shipped.meta['calibration']['temperature']

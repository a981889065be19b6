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



def _scan_through(angles, distances, steps):
    """A one-scan 3D Dataset whose contacts point along (azimuth, elevation) ``angles`` at
    ``distances`` along the antenna, at control steps ``steps`` (the oscillator's phase then)."""
    from contour_net.recognition.scans import COMPONENT_NAMES, Dataset
    az, el = np.asarray(angles, float).T
    d, steps = np.asarray(distances, float), np.asarray(steps)
    points = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1) * d[:, None]
    k = len(d)
    samples, padded, event_steps = np.zeros((1, 35, 3)), np.zeros((1, 35, 3)), np.full((1, 35), -1)
    samples[0, :k] = np.stack([np.cos(0.1 * steps), np.sin(0.1 * steps), d], axis=-1)
    padded[0, :k], event_steps[0, :k] = points, steps
    return Dataset(samples=samples, n_contacts=np.array([k]), labels=np.array([0]), class_names=('a', 'b'),
                   components=COMPONENT_NAMES[3], encircled=np.zeros(1, bool), scale=np.zeros(1), meta={'dims': 3},
                   event_steps=event_steps, points=padded)


def test_contacts_repeating_a_pose_are_merged_as_if_never_reported():
    """A square traced in pose space, each corner and edge middle touched and then pushed again a
    milliradian away: merged at 0.2 of the pose radius, the descriptors are those of the scan that
    touched each place once, built on its own; at 0 nothing is merged."""
    from contour_net.recognition.features import contact_descriptors, merge_repeated
    square = [(0.1 * x, 0.1 * y) for x, y in ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))]
    distances = 30.0 + np.arange(8)
    pushed = [a for x, y in square for a in ((x, y), (x + 0.001, y - 0.001))]
    steps = 7 * np.arange(16) + np.arange(16) ** 2 % 5
    twice = _scan_through(pushed, np.repeat(distances, 2), steps)
    once = _scan_through(square, distances, steps[::2])
    merged = merge_repeated(twice, 0.2)
    assert merged.n_contacts[0] == 8 and merge_repeated(twice, 0.0) is twice
    np.testing.assert_array_equal(merged.event_steps[0, :8], steps[::2])
    assert np.all(merged.event_steps[0, 8:] == -1) and np.all(merged.points[0, 8:] == 0)
    np.testing.assert_allclose(contact_descriptors(twice, merge=0.2), contact_descriptors(once))
    assert not np.allclose(contact_descriptors(twice), contact_descriptors(once))     # the pushes do change them


def test_invariant_features_keep_their_merge_and_refuse_a_bad_one(small_3d):
    features = InvariantFeatures(merge=0.2).fit(small_3d)
    saved = features.to_dict()
    again = InvariantFeatures.from_dict(saved)
    assert again.merge == 0.2
    np.testing.assert_array_equal(again.transform(small_3d), features.transform(small_3d))
    older = {k: v for k, v in saved.items() if k != 'merge'}          # a model saved before merging existed
    assert InvariantFeatures.from_dict(older).merge == 0.0
    with pytest.raises(ValueError, match='merge must be in'):
        InvariantFeatures.from_dict({**saved, 'merge': 1.5})


@pytest.mark.parametrize('classes', [2, 3])
def test_boosted_trees_kept_as_arrays_give_scikit_learns_own_probabilities(classes):
    """The trees walked by our code against scikit-learn's predictor grown alike (the same
    data, settings and seed): the same probabilities, NaN inputs included (sent where training
    sent the most rows)."""
    from sklearn.ensemble import HistGradientBoostingClassifier
    from contour_net.recognition.trees import BoostedTrees
    rng = np.random.default_rng(classes)
    x = rng.normal(size=(600, 6))
    y = np.digitize(x[:, 0] + 0.5 * x[:, 1] * x[:, 2], [-0.4, 0.4][:classes - 1])
    ours = BoostedTrees(max_iter=40, random_state=0).fit(x, y)
    theirs = HistGradientBoostingClassifier(max_iter=40, early_stopping=False, random_state=0).fit(x, y)
    probe = rng.normal(size=(300, 6))
    probe[::7, 1] = np.nan
    np.testing.assert_allclose(ours.predict_proba(probe), theirs.predict_proba(probe), rtol=1e-9, atol=1e-12)
    assert np.array_equal(ours.predict(probe), theirs.predict(probe))
    assert not ours.keeps_statistics
    with pytest.raises(ValueError, match='cannot learn on the robot'):
        ours.learn(x, y)


def test_a_model_of_boosted_trees_round_trips_refuses_to_learn_and_a_broken_one_is_refused_by_name(small_3d, tmp_path):
    from contour_net.recognition.classifier import fit_shape_model
    model = fit_shape_model(small_3d, small_3d, features='invariant', network='trees', prefixes=[5, 35], max_iter=20,
                            random_state=0)
    loaded = ShapeModel.load(model.save(tmp_path / 'trees.npz'))
    assert np.array_equal(loaded.probabilities(small_3d), model.probabilities(small_3d))
    assert loaded.temperature == model.temperature != 1.0                     # calibrated on the held-out scans
    assert not loaded.learnable and 'cannot learn on the robot' in loaded.why_not_learnable
    with pytest.raises(ValueError, match='cannot learn on the robot'):
        loaded.learn(small_3d)
    with pytest.raises(ValueError, match='invariant descriptors'):
        fit_shape_model(small_3d, network='trees')
    with np.load(tmp_path / 'trees.npz') as data:
        arrays = {k: data[k] for k in data.files}
    broken = dict(arrays, tree_left=arrays['tree_left'] + 10 ** 6)
    with pytest.raises(NpzFileError, match='broken.npz: the trees do not fit together'):
        ShapeModel.load(save_npz(tmp_path / 'broken.npz', broken))
    short = {k: v for k, v in arrays.items() if k != 'tree_value'}
    with pytest.raises(NpzFileError, match='short.npz: a model of boosted trees without tree_value'):
        ShapeModel.load(save_npz(tmp_path / 'short.npz', short))


def test_scans_of_two_lengths_are_each_learnt_at_the_prefixes_up_to_their_own_and_whole_once(small_3d):
    from contour_net.recognition.scans import Dataset, concatenate
    short = Dataset(small_3d.samples[:, :20], np.minimum(small_3d.n_contacts, 20), small_3d.labels,
                    small_3d.class_names, small_3d.components, small_3d.encircled, small_3d.scale,
                    {**small_3d.meta, 'contacts': 20}, small_3d.event_steps[:, :20], small_3d.points[:, :20])
    joined = ShapeModel.train([small_3d, short], InvariantFeatures(), prefixes=[5, 10, 35], network='trees',
                              max_iter=10, random_state=0)
    # the same rows by hand: the 35-contact scans at 5, 10 and 35; the 20-contact ones at 5, 10 and
    # whole (20), not again at 35, which they never reached
    rows = concatenate([small_3d.first_contacts(5), small_3d.first_contacts(10), small_3d.first_contacts(35),
                        short.first_contacts(5), short.first_contacts(10), short])
    by_hand = ShapeModel.train(rows, InvariantFeatures(), network='trees', max_iter=10, random_state=0)
    assert rows.samples.shape[1] == 35 and np.all(rows.samples[-len(short.labels):, 20:] == 0)
    assert np.array_equal(joined.probabilities(small_3d), by_hand.probabilities(small_3d))
    assert joined.meta['prefixes'] == [5, 10, 35] and joined.meta['also_trained_on'][0]['contacts'] == 20

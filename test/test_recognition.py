"""Datasets, features, No-Prop-fast and the saved shape model."""
import hashlib
import warnings
import zipfile

import numpy as np
import pytest
from sklearn.utils.estimator_checks import check_estimator

from contour_net.classifier import MODEL_FORMAT, NoPropFast, ShapeModel
from contour_net.dataset import generate_dataset
from contour_net.scans import Dataset
from contour_net.evaluation import cross_validate
from contour_net.features import ContactScaler, InvariantFeatures, PaperFeatures
from contour_net.npzio import NpzFileError, save_npz
from contour_net.params import default_params


@pytest.fixture(scope='module')
def small_3d():
    return generate_dataset(3, 8, default_params(3), seed=5, workers=2)


@pytest.fixture(scope='module')
def small_2d():
    return generate_dataset(2, 5, default_params(2), seed=5, workers=1)


def test_no_prop_fast_passes_scikit_learns_estimator_checks():
    """All checks of check_estimator; only those sklearn itself skips (array API without
    SCIPY_ARRAY_API, pandas not installed) do not run."""
    results = check_estimator(NoPropFast(n_hidden=40, random_state=0), on_fail=None)
    failed = [(r['check_name'], str(r['exception'])[:200]) for r in results if r['status'] == 'failed']
    assert not failed
    assert sum(r['status'] == 'passed' for r in results) >= 50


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


def test_scaler_uses_training_ranges_only():
    rng = np.random.default_rng(1)
    train = rng.uniform(0, 1, (50, 35, 3))
    scaler = ContactScaler().fit(train, np.full(50, 35))
    shifted = train + 10.0                       # a test set far outside the training range
    out = scaler.transform(shifted, np.full(50, 35)).reshape(50, 35, 3)
    np.testing.assert_allclose(out, 2 * (shifted - train.min(axis=(0, 1))) /
                               (train.max(axis=(0, 1)) - train.min(axis=(0, 1))) - 1)
    assert out.min() > 1.0                       # not re-fitted to [-1, 1] on the test data
    inside = scaler.transform(train, np.full(50, 35))
    assert inside.min() == pytest.approx(-1.0) and inside.max() == pytest.approx(1.0)


def test_short_scans_are_zero_padded():
    samples = np.ones((2, 35, 3))
    samples[:, :, 0] = np.arange(35)
    scaler = ContactScaler().fit(samples, np.array([35, 35]))
    out = scaler.transform(samples, np.array([35, 10])).reshape(2, 35, 3)
    assert np.all(out[1, 10:] == 0.0) and np.any(out[1, :10] != 0.0)


def test_the_dataset_for_a_seed_is_byte_identical_twice(small_2d, tmp_path):
    again = generate_dataset(2, 5, default_params(2), seed=5, workers=2)
    a, b = small_2d.save(tmp_path / 'a.npz'), again.save(tmp_path / 'b.npz')
    digest = [hashlib.sha256(open(p, 'rb').read()).hexdigest() for p in (a, b)]
    assert digest[0] == digest[1]
    other = generate_dataset(2, 5, default_params(2), seed=6, workers=1)
    assert not np.array_equal(other.samples, small_2d.samples)


def test_dataset_contents_follow_the_paper(small_2d, small_3d):
    assert small_2d.samples.shape == (20, 35, 3) and small_3d.samples.shape == (24, 35, 3)
    assert small_2d.class_names == ('triangle', 'square', 'star', 'circle')
    assert small_3d.class_names == ('soccer_ball', 'cube', 'tetrahedron')
    full = small_2d.n_contacts == 35
    # 2D third component: the object size (100-200 %) on every real contact
    assert np.all((small_2d.samples[full, :, 2] >= 1.0) & (small_2d.samples[full, :, 2] <= 2.0))
    # 3D third component: contact distance along the 38-unit antenna to objects 14.75-36.5 away
    real = np.arange(35)[None, :] < small_3d.n_contacts[:, None]
    assert np.all((small_3d.samples[..., 2][real] > 14) & (small_3d.samples[..., 2][real] < 37))
    assert small_3d.encircled.mean() > 0.9


def test_dataset_round_trip_and_refusals(small_3d, tmp_path):
    path = small_3d.save(tmp_path / 'd.npz')
    loaded = Dataset.load(path)
    assert np.array_equal(loaded.samples, small_3d.samples) and loaded.meta == small_3d.meta
    with zipfile.ZipFile(path) as z:
        assert all(not name.endswith('.pkl') for name in z.namelist())
    truncated = tmp_path / 'cut.npz'
    truncated.write_bytes(open(path, 'rb').read()[:300])
    with pytest.raises(NpzFileError, match='cut.npz'):
        Dataset.load(truncated)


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


def test_event_columns_keep_their_shapes_when_nothing_touched():
    from contour_net.tracing import ContactEvents
    events = ContactEvents()
    steps, points, derivative, distance = events.for_antenna(0)
    assert steps.shape == (0,) and points.shape == (0, 2) and derivative.shape == (0, 2)
    assert [tuple(c.shape) for c in next(events.per_antenna(1))] == [(0,), (0, 2), (0, 2), (0,)]

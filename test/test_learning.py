"""Learning more (issue 26): No-Prop-fast's output layer re-solved from kept statistics equals a
solve on all the rows at once; a model learns new scans and a new object and keeps them in its file."""
import json
import subprocess
import sys

import numpy as np
import pytest

from contour_net.recognition.classifier import NoPropFast, ShapeModel
from contour_net.recognition.features import InvariantFeatures
from contour_net.recognition.npzio import save_npz
from contour_net.recognition.scans import concatenate


def _batch_solution(net, x, y, weight, ridge):
    """The weighted ridge solution on all rows, solved directly from the stacked hidden layer."""
    hidden = np.tanh(x @ net.hidden_weights_ + net.hidden_bias_)
    classes = np.unique(y)
    targets = (y[:, None] == classes[None, :]).astype(float)
    gram = hidden.T @ (hidden * weight[:, None]) + ridge * np.eye(hidden.shape[1])
    return np.linalg.solve(gram, hidden.T @ (targets * weight[:, None]))


@pytest.mark.parametrize('new_class', [False, True], ids=['more scans', 'a new class'])
def test_learning_more_rows_equals_solving_on_all_of_them(new_class):
    rng = np.random.default_rng(4)
    x_a, y_a = rng.normal(size=(400, 6)), rng.integers(0, 3, 400)
    x_b = rng.normal(size=(60, 6)) + (1.5 if new_class else 0.0)
    y_b = np.full(60, 3) if new_class else rng.integers(0, 3, 60)
    w_b = np.full(60, 7.0)
    net = NoPropFast(n_hidden=80, ridge=1e-2, random_state=2).fit(x_a, y_a).learn(x_b, y_b, sample_weight=w_b)
    x, y, w = np.vstack([x_a, x_b]), np.concatenate([y_a, y_b]), np.concatenate([np.ones(400), w_b])
    expected = _batch_solution(net, x, y, w, 1e-2)
    assert list(net.classes_) == ([0, 1, 2, 3] if new_class else [0, 1, 2])
    np.testing.assert_allclose(net.output_weights_, expected, rtol=0, atol=1e-8)
    batch = NoPropFast(n_hidden=80, ridge=1e-2, random_state=2).fit(x, y, sample_weight=w)
    np.testing.assert_allclose(net.outputs(x), batch.outputs(x), rtol=0, atol=1e-8)


def test_a_network_refuses_rows_it_cannot_learn():
    net = NoPropFast(n_hidden=10, random_state=0).fit(np.eye(4), [0, 1, 0, 1])
    with pytest.raises(ValueError, match='4 features'):
        net.learn(np.ones((2, 3)), [0, 1])
    with pytest.raises(ValueError, match='sample_weight'):
        net.learn(np.ones((2, 4)), [0, 1], sample_weight=[1.0, np.nan])


def _split(small_3d):
    """Scans of the first two objects to train on, and the third object's to teach."""
    known = np.flatnonzero(small_3d.labels < 2)
    new = np.flatnonzero(small_3d.labels == 2)
    two = small_3d.subset(known)
    two = two.with_labels(two.labels, small_3d.class_names[:2])
    return two, small_3d.subset(new)


def test_a_model_taught_a_new_object_equals_one_solved_on_everything_with_the_same_inputs(small_3d, tmp_path):
    two, third = _split(small_3d)
    name = small_3d.class_names[2]
    model = ShapeModel.train(two, features=InvariantFeatures(), prefixes=(5, 20), n_hidden=60, ridge=1e-2,
                             random_state=1)
    model.fit_novelty(two, two)
    model.fit_silhouettes(two)
    first, rest = third.subset(np.arange(4)), third.subset(np.arange(4, len(third.labels)))
    model.learn(first, scan_weight=3.0)
    path = model.save(tmp_path / 'taught.npz')
    reloaded = ShapeModel.load(path)
    model.learn(rest, scan_weight=3.0)
    reloaded.learn(rest, scan_weight=3.0)             # learning goes on from the file as in memory
    assert model.class_names == reloaded.class_names == small_3d.class_names
    # the truth: every row at once, through the inputs fitted on the two objects
    rows = concatenate([small_3d.first_contacts(k) for k in (5, 20)])
    x = model.features.transform(rows)
    weight = np.where(rows.labels == 2, 3.0, 1.0)
    expected = _batch_solution(model.network, x, rows.labels, weight, 1e-2)
    np.testing.assert_allclose(model.network.output_weights_, expected, rtol=0, atol=1e-8)
    np.testing.assert_allclose(reloaded.network.output_weights_, expected, rtol=0, atol=1e-8)
    # the silhouette Gaussians of the new object: its scans' mean, whatever the order they came in
    g = model.silhouettes.by_prefix[20]
    values = g._describe(third.first_contacts(20))
    np.testing.assert_allclose(g.means_[2], values.mean(axis=0), atol=1e-10)
    centred = values - values.mean(axis=0)
    np.testing.assert_allclose(g.scatters_[2], centred.T @ centred, atol=1e-8)
    assert model.meta['learned'][0]['new_classes'] == [name] and model.meta['learned'][1]['new_classes'] == []


def test_a_model_file_of_format_1_loads_and_refuses_to_learn_saying_why(small_3d, tmp_path):
    two, third = _split(small_3d)
    model = ShapeModel.train(two, features=InvariantFeatures(), n_hidden=20, random_state=0)
    with np.load(model.save(tmp_path / 'new.npz')) as data:
        arrays = {k: data[k] for k in data.files if k not in ('gram_upper', 'cross', 'class_weight')}
    arrays['format_version'] = np.array(1)
    old_path = save_npz(tmp_path / 'old.npz', arrays)
    old = ShapeModel.load(old_path)
    assert np.array_equal(old.probabilities(two), model.probabilities(two)) and not old.learnable
    with pytest.raises(ValueError, match='format 2'):
        old.learn(third)
    out = subprocess.run([sys.executable, '-m', 'contour_net', 'learn', '--model', old_path, '--data',
                          third.save(tmp_path / 'third.npz'), '-o', str(tmp_path / 'never.npz')],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and 'old.npz cannot learn' in out.stderr and 'format 2' in out.stderr
    assert not (tmp_path / 'never.npz').exists()


def test_contour_net_learn_adds_a_class_to_a_model_file_that_score_then_reads(small_3d, tmp_path):
    two, third = _split(small_3d)
    model = ShapeModel.train(two, features=InvariantFeatures(), n_hidden=40, random_state=0)
    base = model.save(tmp_path / 'two.npz')
    data = third.save(tmp_path / 'third.npz')
    out = subprocess.run([sys.executable, '-m', 'contour_net', 'learn', '--model', base, '--data', data,
                          '--label', 'mystery', '-o', str(tmp_path / 'three.npz'), '--json'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary['new_classes'] == ['mystery'] and summary['scans'] == len(third.labels)
    taught = ShapeModel.load(tmp_path / 'three.npz')
    assert taught.class_names == two.class_names + ('mystery',)
    assert np.mean(taught.predict(third) == 'mystery') > 0.5        # its own scans, learnt at weight 30


def test_scans_of_different_objects_join_under_all_their_names_and_refuse_a_list_without_theirs(small_3d):
    from contour_net.recognition.scans import join_objects
    two, third = _split(small_3d)
    alone = third.with_labels(np.zeros_like(third.labels), small_3d.class_names[2:])
    joined = join_objects([two, alone])
    assert joined.class_names == small_3d.class_names
    assert list(np.asarray(joined.class_names)[joined.labels]) == (
        list(np.asarray(two.class_names)[two.labels]) + [small_3d.class_names[2]] * len(third.labels))
    assert list(alone.labels_in(('x',) + small_3d.class_names)) == [3] * len(third.labels)
    with pytest.raises(ValueError, match=f'not {small_3d.class_names[2]}'):
        alone.labels_in(two.class_names)

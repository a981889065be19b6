"""Datasets: generation by tracing, their contents, the file format (contour_net.recognition.scans)."""
import hashlib
import zipfile

import numpy as np
import pytest

from contour_net.experiments.dataset import generate_dataset
from contour_net.recognition.npzio import NpzFileError
from contour_net.model.params import default_params
from contour_net.recognition.scans import Dataset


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


def test_event_columns_keep_their_shapes_when_nothing_touched():
    from contour_net.experiments.tracing import ContactEvents
    events = ContactEvents()
    steps, points, derivative, distance = events.for_antenna(0)
    assert steps.shape == (0,) and points.shape == (0, 2) and derivative.shape == (0, 2)
    assert [tuple(c.shape) for c in next(events.per_antenna(1))] == [(0,), (0, 2), (0, 2), (0,)]


@pytest.mark.parametrize('dims, seed', [(3, 1), (3, 2), (2, 1)])
def test_antennas_that_have_their_contacts_leave_the_run_without_changing_a_sample(dims, seed):
    """The engine stops an antenna once it has the dataset's contacts (``enough_events``): each
    antenna's first 35 events, with their steps, points, oscillator states and distances, are
    those of the run that traces every antenna for the whole step budget."""
    from contour_net.experiments.dataset import STEP_BUDGET, dataset_starts
    from contour_net.experiments.tracing import antenna_world_for, planar_world_for, run_batch
    starts, _ = dataset_starts(dims, 6 if dims == 2 else 4, seed)
    make_world = planar_world_for if dims == 2 else antenna_world_for
    params = default_params(dims)
    full, _ = run_batch(make_world, starts, params, STEP_BUDGET[dims], chunk_size=5)     # chunks end apart
    early, _ = run_batch(make_world, starts, params, STEP_BUDGET[dims], enough_events=35, chunk_size=5)
    assert early.steps < full.steps                                   # it did end early
    for a, b in zip(full.events.per_antenna(len(starts)), early.events.per_antenna(len(starts))):
        assert len(b[0]) >= min(35, len(a[0]))
        for column_a, column_b in zip(a, b):
            np.testing.assert_array_equal(column_a[:35], column_b[:35])


REFERENCE = __import__('pathlib').Path(__file__).parent / 'reference' / 'engine_samples.npz'


def _reference_runs():
    with np.load(REFERENCE, allow_pickle=False) as stored:
        keys = sorted({k.split('__')[0] for k in stored.files if '__' in k})
        return str(stored['commit']), keys


@pytest.mark.parametrize('key', _reference_runs()[1])
def test_the_engine_gives_the_samples_it_gave_before_it_was_made_fast(key):
    """test/reference/engine_samples.npz holds datasets (4 scans a class) made by the engine as it
    was before antennas left the batch and objects became placed copies of one mesh (its commit
    is in the file). The contact steps must be the same to the bit, and with the fixed 180
    degree forward the oscillator's (x', y') to the last few bits (numpy's kernels differ by CPU);
    distances, points and (with the surface-normal
    phase, which steers by the face normal) (x', y'), which PyBullet now finds in the object's
    own frame, to 1e-9."""
    dims, seed, phase = key[1], int(key.split('_s')[1].split('_')[0]), key.rsplit('_', 1)[1]
    params = default_params(int(dims))
    if phase == 'normal':
        import dataclasses
        params = dataclasses.replace(params, normal_phase=True)
    now = generate_dataset(int(dims), 4, params, seed=seed, workers=1)
    with np.load(REFERENCE, allow_pickle=False) as stored:
        before = {name: stored[f'{key}__{name}'] for name in ('samples', 'n_contacts', 'event_steps', 'points')}
    np.testing.assert_array_equal(now.n_contacts, before['n_contacts'])
    np.testing.assert_array_equal(now.event_steps, before['event_steps'])
    if phase == 'forward' or dims == '2':
        # the same to the last few bits: numpy takes its sin/cos/exp kernels by CPU (Intel's SVML
        # ones only with AVX-512), so an AVX2 machine differs from the reference's by ulps (~1e-16)
        np.testing.assert_allclose(now.samples[..., :2], before['samples'][..., :2], rtol=1e-12, atol=1e-15)
    else:
        np.testing.assert_allclose(now.samples[..., :2], before['samples'][..., :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(now.samples[..., 2], before['samples'][..., 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(now.points, before['points'], rtol=0, atol=1e-9)


@pytest.mark.parametrize('dims, per_shape', [(2, 2), (3, 1)])
def test_the_command_line_makes_the_dataset_it_made_before_the_move_into_layers(dims, per_shape, tmp_path):
    """test/reference/dataset_<dims>d_seed5_before_layers.npz was written by `contour-net dataset
    --dims D --per-shape N --seed 5 --workers 1` on the commit before the modules moved into
    their rooms (bfd17f7); the same command now writes the same arrays, bit for bit."""
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    made = tmp_path / 'made.npz'
    subprocess.run([sys.executable, '-m', 'contour_net', 'dataset', '--dims', str(dims), '--per-shape',
                    str(per_shape), '--seed', '5', '--workers', '1', '-o', str(made), '--no-progress'],
                   check=True, cwd=root, capture_output=True, timeout=300)
    before = np.load(os.path.join(root, 'test', 'reference', f'dataset_{dims}d_seed5_before_layers.npz'))
    after = np.load(made)
    assert sorted(before.files) == sorted(after.files)
    for key in before.files:
        assert before[key].dtype == after[key].dtype and np.array_equal(before[key], after[key]), key

"""Groups found without labels (issue 26): clusters of traced scans, named later from one scan each."""
import json
import subprocess
import sys

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from contour_net.recognition.clustering import ScanClusters, clustering_scores, one_scan_per_cluster


@pytest.fixture(scope='module')
def ball_and_tetrahedron():
    """30 traced scans each of the two objects whose outlines differ most (round, three corners)."""
    from contour_net.experiments.dataset import generate_dataset
    from contour_net.model.params import default_params
    return generate_dataset(3, 30, default_params(3), seed=41, workers=2, shapes=('soccer_ball', 'tetrahedron'))


def test_clusters_found_without_labels_and_named_from_one_scan_each_find_the_objects(ball_and_tetrahedron):
    data = ball_and_tetrahedron
    shuffled = data.with_labels(np.zeros_like(data.labels), ('?',))       # the labels are not what it groups by
    grouping = ScanClusters(8, 'kmeans').fit(shuffled)
    assert np.array_equal(grouping.labels_, ScanClusters(8, 'kmeans').fit(data).labels_)
    truth = np.asarray(data.class_names)[data.labels]
    labelled = one_scan_per_cluster(grouping.labels_, np.random.default_rng(0))
    assert len(labelled) == len(np.unique(grouping.labels_))
    grouping.name_from(grouping.labels_[labelled], truth[labelled])
    named = grouping.named(grouping.labels_)
    assert np.mean(named == truth) >= 0.9
    scores = clustering_scores(data, 8, 'kmeans')
    assert scores['ari_named'] == pytest.approx(adjusted_rand_score(truth, named))
    assert scores['ari_named'] >= 0.6 and scores['labelled_scans'] == 8


def test_naming_takes_each_clusters_first_labelled_scan_and_leaves_the_others_unnamed(ball_and_tetrahedron):
    grouping = ScanClusters(4, 'gmm').fit(ball_and_tetrahedron)
    grouping.name_from(np.array([2, 0, 2]), ['cube', 'ball', 'torus'])
    assert grouping.names_ == ['ball', None, 'cube', None]
    assert list(grouping.named(np.array([0, 1, 2, 3]))) == ['ball', '', 'cube', '']


def test_contour_net_cluster_reports_both_indices_and_refuses_more_clusters_than_scans(ball_and_tetrahedron, tmp_path):
    path = ball_and_tetrahedron.save(tmp_path / 'two.npz')
    out = subprocess.run([sys.executable, '-m', 'contour_net', 'cluster', '--data', path, '--clusters', '6', '--json'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary['clusters'] == 6 and summary['scans'] == 60 and 0 <= summary['ari_clusters'] <= 1
    refused = subprocess.run([sys.executable, '-m', 'contour_net', 'cluster', '--data', path, '--clusters', '61'],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and 'two.npz: 60 scans cannot make 61 clusters' in refused.stderr

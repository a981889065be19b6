"""Groups found without labels, named later (beyond the paper).

The paper's conclusion proposes "an unsupervised learning algorithm (SOM; Boltzmann Machine) ...
closer to natural, continuous learning (automatic clustering with delayed categorization)".
Here the scans are described by their silhouette harmonics (contour_net.recognition.features:
how the trace winds round its object, free of position, size and rotation), standardised, and
grouped without labels by one of ``CLUSTER_METHODS``:

- ``kmeans``: k-means (scikit-learn), the plain baseline;
- ``gmm``: a Gaussian mixture with diagonal covariances (scikit-learn);
- ``rbm``: the Boltzmann machine the paper names, scikit-learn's BernoulliRBM (inputs scaled to
  [0, 1]), its hidden units' probabilities grouped by k-means.

One object is not one group: a cube seen face-on traces a square, seen corner-on a hexagon, so
an object's scans fall into several tight groups (docs/REPRODUCTION.md measures it). Hence
*delayed categorization*: ``ScanClusters`` groups into more clusters than there are objects
(CLUSTERS_PER_OBJECT each), and each cluster is named later from one labelled scan in it
(``name_from``); clusters of one name are then one object.
"""
from __future__ import annotations

import numpy as np

# scikit-learn (and the features, built on it) are imported where used: the command line reads
# CLUSTER_METHODS for its help on every command, and loading them takes a second

CLUSTER_METHODS = ('kmeans', 'gmm', 'rbm')
CLUSTERS_PER_OBJECT = 10        # measured: 10 per object keeps each cluster ~99 % one object
RBM_HIDDEN = 64


class ScanClusters:
    """Scans grouped without labels (``fit``), then named from one labelled scan per cluster."""

    def __init__(self, clusters: int, method: str = 'gmm', random_state: int = 0):
        if method not in CLUSTER_METHODS:
            raise ValueError(f'method is one of {", ".join(CLUSTER_METHODS)}, got {method!r}')
        if int(clusters) < 2:
            raise ValueError(f'need at least 2 clusters, got {clusters}')
        self.clusters, self.method, self.random_state = int(clusters), method, int(random_state)

    def _embed(self, values: np.ndarray) -> np.ndarray:
        """What the clusters are found in: the standardised harmonics, or the RBM's hidden units."""
        return self.rbm_.transform(self.unit_.transform(values)) if self.method == 'rbm' else values

    def fit(self, dataset) -> 'ScanClusters':
        """Group ``dataset``'s scans (their labels are not looked at)."""
        from contour_net.recognition.features import silhouette_harmonics
        raw = silhouette_harmonics(dataset)
        if len(raw) < self.clusters:
            raise ValueError(f'{len(raw)} scans cannot make {self.clusters} clusters')
        from sklearn.cluster import KMeans
        from sklearn.mixture import GaussianMixture
        from sklearn.neural_network import BernoulliRBM
        from sklearn.preprocessing import MinMaxScaler, StandardScaler
        self.scaler_ = StandardScaler().fit(raw)
        values = self.scaler_.transform(raw)
        if self.method == 'kmeans':
            self.model_ = KMeans(self.clusters, n_init=10, random_state=self.random_state).fit(values)
        elif self.method == 'gmm':
            self.model_ = GaussianMixture(self.clusters, covariance_type='diag', n_init=2, reg_covar=1e-3,
                                          random_state=self.random_state).fit(values)
        else:
            self.unit_ = MinMaxScaler(clip=True).fit(values)
            self.rbm_ = BernoulliRBM(n_components=RBM_HIDDEN, learning_rate=0.05, n_iter=50,
                                     random_state=self.random_state).fit(self.unit_.transform(values))
            self.model_ = KMeans(self.clusters, n_init=10, random_state=self.random_state).fit(self._embed(values))
        self.labels_ = self.model_.predict(self._embed(values))
        self.names_ = [None] * self.clusters
        return self

    def predict(self, dataset) -> np.ndarray:
        """The cluster of each scan."""
        from contour_net.recognition.features import silhouette_harmonics
        return self.model_.predict(self._embed(self.scaler_.transform(silhouette_harmonics(dataset))))

    def name_from(self, cluster_of_scan: np.ndarray, names) -> list:
        """Delayed categorization: each cluster takes the name of the labelled scan in it
        (``cluster_of_scan``: their clusters, ``names``: their names; the first one per cluster
        counts). Clusters without a labelled scan stay None."""
        for cluster, name in zip(cluster_of_scan, names):
            if self.names_[int(cluster)] is None:
                self.names_[int(cluster)] = str(name)
        return self.names_

    def named(self, clusters: np.ndarray) -> np.ndarray:
        """The name of each scan's cluster ('' where the cluster has none yet)."""
        return np.array([self.names_[int(c)] or '' for c in clusters])


def one_scan_per_cluster(clusters: np.ndarray, rng) -> np.ndarray:
    """Indices of one scan drawn from each cluster: the labelled scans delayed categorization uses."""
    return np.array([rng.choice(np.flatnonzero(clusters == c)) for c in np.unique(clusters)])


def clustering_scores(dataset, clusters: int, method: str, random_state: int = 0) -> dict:
    """Cluster ``dataset`` without its labels; against its labels: the adjusted Rand index of the
    clusters as found and after naming each from one of its scans (drawn with ``random_state``),
    and the share of scans whose cluster's name is their object."""
    from sklearn.metrics import adjusted_rand_score
    truth = np.asarray(dataset.class_names)[dataset.labels]
    grouping = ScanClusters(clusters, method, random_state).fit(dataset)
    labelled = one_scan_per_cluster(grouping.labels_, np.random.default_rng(random_state))
    grouping.name_from(grouping.labels_[labelled], truth[labelled])
    named = grouping.named(grouping.labels_)
    purity = sum(np.unique(truth[grouping.labels_ == c], return_counts=True)[1].max()
                 for c in np.unique(grouping.labels_)) / len(truth)
    return {'method': method, 'clusters': clusters, 'scans': int(len(truth)), 'labelled_scans': int(len(labelled)),
            'ari_clusters': float(adjusted_rand_score(truth, grouping.labels_)),
            'ari_named': float(adjusted_rand_score(truth, named)), 'named_accuracy': float(np.mean(named == truth)),
            'purity': float(purity)}

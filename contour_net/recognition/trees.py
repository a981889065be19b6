"""Gradient-boosted trees as a shape model's network (beyond the paper): scikit-learn grows them,
this module keeps them as plain arrays and evaluates them, so a model file holds numbers only
(no pickle) and loading one needs no scikit-learn internals.

Why: on scans as the servos sense them (a flexible shaft, contacts from current) the random
tanh layer of No-Prop-fast leaves about three points of accuracy on the same invariant
descriptors that boosted trees take (docs/MODEL.md, "Recognition through the sensed chain").
Trees keep no sums to add new rows to, so a model of them cannot learn on the robot.
"""
from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted
from threadpoolctl import threadpool_limits

from contour_net.recognition.calibration import softmax
from contour_net.recognition.classifier import validate_data

# The arrays a fitted BoostedTrees is, in a model file (``tree_`` + name), all nodes of all trees
# one after another: ``roots`` where each tree starts, ``output`` the class column each adds to.
TREE_ARRAYS = ('feature', 'threshold', 'left', 'right', 'value', 'leaf', 'missing_left', 'roots', 'output')
CANNOT_LEARN = ('a model of boosted trees keeps no training sums to add scans to, so it cannot learn on the robot: '
                'train it again with the new scans (contour-net train), or use a No-Prop-fast model')
# Rows evaluated at once (rows x trees node indices in memory).
ROWS_PER_PASS = 2048


class BoostedTrees(ClassifierMixin, BaseEstimator):
    """Multinomial gradient boosting: ``max_iter`` rounds of one tree per class, each of at most
    ``max_leaf_nodes`` leaves, shrunk by ``learning_rate``. ``outputs`` are the summed log-odds
    (the softmax's input); ``temperature`` 1 is the boosting's own probability."""

    def __init__(self, max_iter=300, learning_rate=0.1, max_leaf_nodes=31, min_samples_leaf=20, early_stopping=False,
                 temperature=1.0, random_state=None):
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.max_leaf_nodes = max_leaf_nodes
        self.min_samples_leaf = min_samples_leaf
        self.early_stopping = early_stopping
        self.temperature = temperature
        self.random_state = random_state

    keeps_statistics = False
    cannot_learn = CANNOT_LEARN

    def fit(self, X, y, sample_weight=None):
        from sklearn.ensemble import HistGradientBoostingClassifier
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        for name in ('max_iter', 'learning_rate', 'max_leaf_nodes', 'min_samples_leaf', 'temperature'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be > 0, got {value!r}')
        boosted = HistGradientBoostingClassifier(
            max_iter=int(self.max_iter), learning_rate=float(self.learning_rate),
            max_leaf_nodes=int(self.max_leaf_nodes), min_samples_leaf=int(self.min_samples_leaf),
            early_stopping=bool(self.early_stopping), random_state=self.random_state)
        # one thread: beside other busy processes OpenMP's spinning threads made a 4 s fit take
        # minutes on two cores (a fit of the sensed model's 31500 rows takes about a minute alone)
        with threadpool_limits(limits=1, user_api='openmp'):
            boosted.fit(X, y, sample_weight=sample_weight)
        self.classes_ = boosted.classes_
        self._take_trees(boosted)
        return self

    def _take_trees(self, boosted) -> None:
        """The fitted trees as arrays. scikit-learn keeps them in ``_predictors`` (its own
        ``predict`` walks the same nodes); test_classifier.py checks these arrays give its
        probabilities, so a scikit-learn that keeps them otherwise fails there, not silently."""
        columns = {name: [] for name in TREE_ARRAYS}
        start = 0
        binary = len(self.classes_) == 2
        for round_ in boosted._predictors:
            for column, tree in enumerate(round_):
                nodes = tree.nodes
                columns['feature'].append(nodes['feature_idx'].astype(np.int64))
                columns['threshold'].append(nodes['num_threshold'].astype(np.float64))
                columns['left'].append(nodes['left'].astype(np.int64) + start)
                columns['right'].append(nodes['right'].astype(np.int64) + start)
                columns['value'].append(nodes['value'].astype(np.float64))
                columns['leaf'].append(nodes['is_leaf'].astype(bool))
                columns['missing_left'].append(nodes['missing_go_to_left'].astype(bool))
                columns['roots'].append(np.array([start]))
                columns['output'].append(np.array([1 if binary else column]))
                start += len(nodes)
        for name, parts in columns.items():
            setattr(self, f'tree_{name}_', np.concatenate(parts))
        baseline = np.asarray(boosted._baseline_prediction, dtype=np.float64).ravel()
        self.baseline_ = np.r_[0.0, baseline] if binary else baseline

    def set_trees(self, classes, baseline, arrays: dict, n_inputs: int) -> 'BoostedTrees':
        """A fitted instance of ``n_inputs`` inputs from its arrays (a model file's); ValueError
        for arrays that do not make trees."""
        nodes = len(arrays['feature'])
        if any(len(arrays[name]) != nodes for name in ('threshold', 'left', 'right', 'value', 'leaf', 'missing_left')):
            raise ValueError('tree node arrays of different lengths')
        if len(arrays['roots']) != len(arrays['output']) or len(baseline) != len(classes):
            raise ValueError(f'{len(arrays["roots"])} trees for {len(arrays["output"])} outputs, a baseline of '
                             f'{len(baseline)} for {len(classes)} classes')
        inner = ~np.asarray(arrays['leaf'], bool)
        for name in ('left', 'right'):
            if np.any((arrays[name][inner] < 0) | (arrays[name][inner] >= nodes)):
                raise ValueError(f'a tree node whose {name} child is not a node')
        if np.any((arrays['roots'] < 0) | (arrays['roots'] >= max(nodes, 1))) or np.any(
                (arrays['output'] < 0) | (arrays['output'] >= len(classes))):
            raise ValueError('a tree root or output column out of range')
        if np.any(arrays['feature'][inner] < 0) or np.any(arrays['feature'][inner] >= n_inputs):
            raise ValueError(f'a tree node reads an input the {n_inputs} features do not have')
        self.n_features_in_ = int(n_inputs)
        self.classes_ = np.asarray(classes)
        self.baseline_ = np.asarray(baseline, dtype=np.float64)
        for name in TREE_ARRAYS:
            setattr(self, f'tree_{name}_', np.asarray(arrays[name]))
        return self

    def tree_arrays(self) -> dict:
        check_is_fitted(self, 'tree_roots_')
        return {name: getattr(self, f'tree_{name}_') for name in TREE_ARRAYS}

    def outputs(self, X) -> np.ndarray:
        """(N, classes) summed log-odds: the baseline plus every tree's leaf, each tree walked
        from its root (x[feature] <= threshold goes left; a NaN goes where training sent it)."""
        check_is_fitted(self, 'tree_roots_')
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f'X has {X.shape[-1] if X.ndim else 0} features, the trees take {self.n_features_in_}')
        out = np.tile(self.baseline_, (len(X), 1))
        feature, threshold = self.tree_feature_, self.tree_threshold_
        left, right, leaf, missing_left = self.tree_left_, self.tree_right_, self.tree_leaf_, self.tree_missing_left_
        for start in range(0, len(X), ROWS_PER_PASS):
            rows = X[start:start + ROWS_PER_PASS]
            node = np.broadcast_to(self.tree_roots_, (len(rows), len(self.tree_roots_))).copy()
            index = np.arange(len(rows))[:, None]
            while True:
                inner = ~leaf[node]
                if not inner.any():
                    break
                x = rows[index, np.where(inner, feature[node], 0)]
                go_left = np.where(np.isnan(x), missing_left[node], x <= threshold[node])
                node = np.where(inner, np.where(go_left, left[node], right[node]), node)
            values = self.tree_value_[node]
            for column in range(len(self.classes_)):
                chosen = self.tree_output_ == column
                out[start:start + len(rows), column] += values[:, chosen].sum(axis=1)
        return out

    def learn(self, X, y, sample_weight=None):
        raise ValueError(CANNOT_LEARN)

    def predict(self, X):
        return self.classes_[np.argmax(self.outputs(X), axis=1)]

    def predict_proba(self, X):
        return softmax(self.outputs(X), self.temperature)

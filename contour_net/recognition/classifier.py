"""No-Prop-fast (paper section 3; Widrow et al. 2013, Krause et al. 2013a) and the shape model.

No-Prop-fast is a single-hidden-layer network whose hidden layer is drawn once, uniformly in
+-weight_range, and never trained; only the output layer is solved, in closed form, as
regularised least squares on one-out-of-n targets (a special case of an Extreme Learning
Machine). The normal equations (H'H + ridge I) beta = H'T are solved by Cholesky, which is
several times faster than lstsq (docs/BENCHMARKS.md, "measured facts").

``NoPropFast`` follows scikit-learn's estimator API, so it and the baselines are evaluated
by the same cross-validation code. ``ShapeModel`` bundles a fitted network with its input
scaling and class names, and saves to / loads from npz without pickle.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, check_random_state

try:
    from sklearn.utils.validation import validate_data
except ImportError:     # scikit-learn < 1.6, as Ubuntu 24.04's python3-sklearn (1.4) for ROS Jazzy
    def validate_data(estimator, *args, **kwargs):
        return estimator._validate_data(*args, **kwargs)

from contour_net.recognition.calibration import (CALIBRATION_FIRST_CONTACT, expected_calibration_error, fit_temperature,
                                                 softmax)
from contour_net.recognition.features import FEATURE_KINDS, FEATURES, PaperFeatures, check_merge, features_from_dict
from contour_net.recognition.novelty import KNOWN_QUANTILE, SilhouetteClasses, SilhouetteNovelty
from contour_net.recognition.npzio import NpzFileError, from_json_array, json_array, load_npz, save_npz
from contour_net.recognition.scans import concatenate

# 2: the network's training statistics (H'H, H'T, the weight learnt per class) are kept, so a
# model can learn more (ShapeModel.learn); format 1 files still load, and cannot learn.
MODEL_FORMAT = 2
READABLE_FORMATS = (1, 2)
NOPROP_KIND = 'contour_net.NoPropFast'
TREES_KIND = 'contour_net.BoostedTrees'
# The networks a ShapeModel can be trained with (contour-net train --network).
NETWORK_KINDS = ('noprop', 'trees')


def network_class(name: str):
    """The estimator class of a NETWORK_KINDS name."""
    if name == 'noprop':
        return NoPropFast
    if name == 'trees':
        from contour_net.recognition.trees import BoostedTrees
        return BoostedTrees
    raise ValueError(f'network is one of {", ".join(NETWORK_KINDS)}, got {name!r}')


# Each row of a learnt scan counts this many times in the network's least squares: a new object's
# few scans against the thousands of each trained one (from 100 scans of a torus, weight 30 lets
# the network name 95 % of unseen tori, weight 3 83 %; docs/MODEL.md, "Learning on the robot").
LEARN_SCAN_WEIGHT = 30.0


class NoPropFast(ClassifierMixin, BaseEstimator):
    """Fixed random tanh hidden layer, output layer by ridge regression (Cholesky).

    n_hidden: hidden units (the paper: 600 for 2D, 3000 for 3D).
    weight_range: hidden weights and biases ~ U(-weight_range, weight_range) (paper: 0.5).
    ridge: Tikhonov term added to H'H (numerical safety and regularisation).
    temperature: scales the linear outputs before the softmax of ``predict_proba``.
    """

    def __init__(self, n_hidden=3000, weight_range=0.5, ridge=1e-3, temperature=0.1,
                 random_state=None):
        self.n_hidden = n_hidden
        self.weight_range = weight_range
        self.ridge = ridge
        self.temperature = temperature
        self.random_state = random_state

    def _hidden(self, X):
        return np.tanh(X @ self.hidden_weights_ + self.hidden_bias_)

    def fit(self, X, y, sample_weight=None):
        """Draw the hidden layer and solve the output layer on (X, y); ``sample_weight`` (N,)
        weighs each row's squared error (1 each by default)."""
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        for name in ('n_hidden', 'weight_range', 'ridge', 'temperature'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be > 0, got {value!r}')
        rng = check_random_state(self.random_state)
        w = float(self.weight_range)
        self.hidden_weights_ = rng.uniform(-w, w, (X.shape[1], int(self.n_hidden)))
        self.hidden_bias_ = rng.uniform(-w, w, int(self.n_hidden))
        self.classes_ = np.unique(y)[:0]
        self.gram_ = np.zeros((int(self.n_hidden), int(self.n_hidden)))
        self.cross_ = np.zeros((int(self.n_hidden), 0))
        self.class_weight_ = np.zeros(0)
        self._accumulate(X, y, sample_weight)
        return self

    def learn(self, X, y, sample_weight=None):
        """Learn more rows, exactly as if ``fit`` had seen them with the first ones: the output
        layer is the ridge solution of (H'H + ridge I) beta = H'T, and H'H and H'T are sums over
        rows, so the new rows' terms are added and the system solved again. A label not yet
        known becomes a new class (its column of H'T: zero for every earlier row). The hidden
        layer stays as drawn; X must have the fitted number of inputs."""
        check_is_fitted(self)
        if not self.keeps_statistics:
            raise ValueError(self.cannot_learn)
        if getattr(self, 'gram_', None) is None:        # loaded packed (ShapeModel.load): unpack once, to learn
            n = len(self.cross_)
            gram = np.zeros((n, n))
            gram[np.triu_indices(n)] = self.gram_upper_
            self.gram_, self.gram_upper_ = gram + np.triu(gram, 1).T, None
        X = validate_data(self, X, dtype=np.float64, reset=False)
        y = np.asarray(y)
        check_classification_targets(y)
        if len(y) != len(X):
            raise ValueError(f'{len(X)} rows but {len(y)} labels')
        self._accumulate(X, y, sample_weight)
        return self

    @property
    def keeps_statistics(self) -> bool:
        """Whether H'H and H'T are kept (fitted here, or loaded from a format 2 file), so ``learn`` works."""
        return getattr(self, 'gram_', None) is not None or getattr(self, 'gram_upper_', None) is not None

    @property
    def cannot_learn(self) -> str:
        """Why ``learn`` is refused ('' when it is not)."""
        if self.keeps_statistics:
            return ''
        return ('this model keeps no training statistics H\'H, H\'T (model files before format 2 do not): it cannot '
                'learn more; train it again with contour-net train')

    def packed_gram(self) -> np.ndarray:
        """H'H's upper triangle, row by row (H'H is symmetric): what a model file keeps."""
        if getattr(self, 'gram_', None) is None:
            return self.gram_upper_
        return self.gram_[np.triu_indices(len(self.gram_))]

    def _accumulate(self, X, y, sample_weight):
        weight = np.ones(len(X)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
        if weight.shape != (len(X),) or not np.all(np.isfinite(weight)) or np.any(weight < 0):
            raise ValueError(f'sample_weight must be {len(X)} finite values >= 0')
        if not weight.sum() > 0:
            raise ValueError('sample_weight is zero for every row: nothing to learn from')
        classes = np.union1d(self.classes_, y)
        if len(classes) > len(self.classes_):       # new classes: columns of zeros for the rows so far
            old = np.searchsorted(classes, self.classes_)
            cross = np.zeros((self.cross_.shape[0], len(classes)))
            cross[:, old] = self.cross_
            class_weight = np.zeros(len(classes))
            class_weight[old] = self.class_weight_
            self.classes_, self.cross_, self.class_weight_ = classes, cross, class_weight
        encoded = np.searchsorted(self.classes_, y)
        hidden = self._hidden(X)
        targets = np.zeros((len(X), len(self.classes_)))
        targets[np.arange(len(X)), encoded] = weight          # one-out-of-n coding, weighted
        self.gram_ += hidden.T @ (hidden if sample_weight is None else hidden * weight[:, None])
        self.cross_ += hidden.T @ targets
        self.class_weight_ += targets.sum(axis=0)
        gram = self.gram_.copy()
        gram[np.diag_indices_from(gram)] += self.ridge
        self.output_weights_ = cho_solve(cho_factor(gram, lower=False, check_finite=False), self.cross_,
                                         check_finite=False)

    def outputs(self, X):
        """The linear outputs, one column per class (fitted and input shape checked): what the
        softmax of ``predict_proba`` scales, and what a calibration refits its temperature on."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return self._hidden(X) @ self.output_weights_

    def decision_function(self, X):
        scores = self.outputs(X)
        return scores[:, 1] - scores[:, 0] if len(self.classes_) == 2 else scores    # scikit-learn's shape

    def predict(self, X):
        scores = self.outputs(X)        # checks fitted before classes_ is touched
        return self.classes_[np.argmax(scores, axis=1)]

    def predict_proba(self, X):
        return softmax(self.outputs(X), self.temperature)


class ShapeModel:
    """A fitted network (NoPropFast, or BoostedTrees beyond the paper: contour_net.recognition.trees)
    with its input features (and their training ranges) and class names.

    features: ``PaperFeatures`` (the paper's 105 inputs) or ``InvariantFeatures`` (beyond
    the paper, docs/REPRODUCTION.md); either is fitted on the training data only.
    Beyond the paper, optionally: trained on partial scans too (``prefixes``), a softmax
    temperature fitted on held-out scans (``calibrate``), and a detector of objects it was not
    trained on (``fit_novelty``).

    temperature: the softmax temperature of ``probabilities``; the network's own (its
    constructor argument) until ``calibrate`` fits one, which leaves the network unchanged.
    """

    def __init__(self, network: NoPropFast, features, class_names, meta=None, novelty=None, temperature=None,
                 silhouettes=None):
        self.network = network
        self.features = features
        self.class_names = tuple(class_names)
        self.meta = dict(meta or {})
        self.novelty = novelty
        self.silhouettes = silhouettes      # SilhouetteClasses: what names a class learnt from few scans
        self.temperature = float(network.temperature if temperature is None else temperature)

    @classmethod
    def train(cls, dataset, features=None, prefixes=None, network: str = 'noprop', **network_params) -> 'ShapeModel':
        """prefixes: contact counts k; each scan is then also learnt as it stood after its first
        k contacts, so that the model is good on the partial scans of an early decision.
        dataset: a Dataset, or several (scans traced to different lengths, such as the paper's 35
        and a robot's 70 that traces on when unsure): each learnt at the prefixes up to its own
        length, and whole, so that no scan is learnt again and again at prefixes it never reached.
        network: one of NETWORK_KINDS (``noprop``, the paper's; ``trees``, boosted trees)."""
        parts = list(dataset) if isinstance(dataset, (list, tuple)) else [dataset]
        first = parts[0]
        meta = {'dims': first.dims, 'components': list(first.components), 'trained_on': dict(first.meta)}
        if len(parts) > 1:
            meta['also_trained_on'] = [dict(part.meta) for part in parts[1:]]
        if prefixes:
            meta['prefixes'] = sorted({int(k) for k in prefixes})
            dataset = concatenate([part.first_contacts(k) for part in parts
                                   for k in _prefixes_within(meta['prefixes'], part.samples.shape[1])])
        else:
            dataset = concatenate(parts)
        features = (features or PaperFeatures()).fit(dataset)
        fitted = network_class(network)(**network_params).fit(features.transform(dataset), dataset.labels)
        return cls(fitted, features, dataset.class_names, meta)

    @property
    def learnable(self) -> bool:
        """Whether the model keeps what learning more needs (its network's H'H and H'T)."""
        return self.network.keeps_statistics

    @property
    def why_not_learnable(self) -> str:
        """Why ``learn`` is refused ('' when it is not): the network says."""
        return self.network.cannot_learn

    def learn(self, dataset, label: str | None = None, scan_weight: float = None) -> dict:
        """Learn ``dataset``'s scans as well, exactly as if the model had been trained on them
        too with the same input scaling (``NoPropFast.learn``): each scan under its own class
        name, or all under ``label``; a name the model does not know becomes a new class. Each
        scan is learnt at the model's prefixes, as in training, each row weighed ``scan_weight``
        (a few scans of a new object against thousands of the old ones: LEARN_SCAN_WEIGHT).
        The unknown-object detector learns the scans too (``SilhouetteNovelty.learn``); the
        softmax temperature stays as calibrated (``calibrate`` refits it on held-out scans).
        Returns what was learnt, as kept in ``meta['learned']``."""
        if not self.learnable:
            raise ValueError(self.why_not_learnable)
        if self.silhouettes is None and self.novelty is not None:
            raise ValueError('this model has an unknown-object detector but no silhouette classes to learn '
                             'a new object from a few scans: train it again with --novelty')
        if dataset.dims != self.meta.get('dims', dataset.dims):
            raise ValueError(f'the model is for {self.meta["dims"]}D scans, the data are {dataset.dims}D')
        scan_weight = LEARN_SCAN_WEIGHT if scan_weight is None else float(scan_weight)
        if not np.isfinite(scan_weight) or scan_weight <= 0:
            raise ValueError(f'scan_weight must be > 0, got {scan_weight!r}')
        if len(dataset.labels) == 0:
            raise ValueError('no scans to learn')
        names = ([str(label)] * len(dataset.labels) if label is not None
                 else [dataset.class_names[i] for i in dataset.labels])
        added = [name for name in dict.fromkeys(names) if name not in self.class_names]
        class_names = self.class_names + tuple(added)
        labels = np.array([class_names.index(name) for name in names])
        relabelled = dataset.with_labels(labels, class_names)
        rows = concatenate([relabelled.first_contacts(k) for k in self.meta['prefixes']]) \
            if self.meta.get('prefixes') else relabelled
        self.network.learn(self.features.transform(rows), rows.labels, np.full(len(rows.labels), float(scan_weight)))
        self.class_names = class_names
        if self.novelty is not None:
            self.novelty.learn(relabelled)
        if self.silhouettes is not None:
            self.silhouettes.learn(relabelled)
        record = {'scans': int(len(labels)), 'new_classes': added, 'scan_weight': float(scan_weight),
                  'per_class': {name: names.count(name) for name in dict.fromkeys(names)},
                  'from': dict(dataset.meta)}
        self.meta.setdefault('learned', []).append(record)
        return record

    def scores(self, dataset) -> np.ndarray:
        """(N, n_classes) the network's linear outputs (before the softmax) for the scans of a Dataset."""
        raw = self.network.outputs(self.features.transform(dataset))
        full = np.full((len(raw), len(self.class_names)), -np.inf)
        full[:, self.network.classes_] = raw
        return full

    def probabilities(self, dataset) -> np.ndarray:
        """(N, n_classes) class probabilities for the scans of a Dataset (calibrated if
        ``calibrate`` was run: then a confidence of p is right about a share p of the time)."""
        probabilities = softmax(self.scores(dataset), self.temperature)
        if self.silhouettes is not None:
            probabilities = self.silhouettes.few_shot_posterior(dataset, probabilities)
        return probabilities

    def fit_silhouettes(self, training) -> SilhouetteClasses:
        """Each class's silhouette Gaussians at the model's prefixes, from its training scans:
        what lets it learn a new class from a few scans (``learn``)."""
        self.silhouettes = SilhouetteClasses(self.meta.get('prefixes') or (training.samples.shape[1],)).fit(training)
        return self.silhouettes

    def calibrate(self, heldout, contacts) -> dict:
        """Fit the softmax temperature on held-out scans (never used in training), each seen after
        every contact count in ``contacts`` (the partial scans early decisions are made on)."""
        contacts = sorted({int(k) for k in contacts})
        scores = np.concatenate([self.scores(heldout.first_contacts(k)) for k in contacts])
        labels = np.tile(heldout.labels, len(contacts))
        before = self.temperature
        after = fit_temperature(scores, labels)
        self.temperature = after
        self.meta['calibration'] = {
            'temperature': after, 'temperature_before': before, 'contacts': [contacts[0], contacts[-1]],
            'scans': int(len(heldout.labels)), 'heldout': dict(heldout.meta),
            'ece_before': expected_calibration_error(softmax(scores, before), labels),
            'ece_after': expected_calibration_error(softmax(scores, after), labels)}
        return self.meta['calibration']

    def fit_novelty(self, training, known_heldout, quantile=KNOWN_QUANTILE) -> SilhouetteNovelty:
        """The unknown-object detector: fitted on the training scans, its threshold set on
        held-out scans of the known objects (contour_net.recognition.novelty)."""
        novelty = SilhouetteNovelty().fit(training)
        novelty.set_threshold(known_heldout, quantile)
        self.novelty = novelty
        return novelty

    def predict(self, dataset) -> np.ndarray:
        """The class name of each scan (labels, as scikit-learn's ``predict`` returns them)."""
        return np.array(self.class_names)[self.predict_index(dataset)]

    def predict_index(self, dataset) -> np.ndarray:
        """The index into ``class_names`` of each scan's class (the datasets' label coding)."""
        return np.argmax(self.probabilities(dataset), axis=1)

    def save(self, path) -> str:
        net = self.network
        if not isinstance(net, NoPropFast):
            arrays = {'format_version': np.array(MODEL_FORMAT), 'kind': np.array(TREES_KIND), 'classes': net.classes_,
                      'baseline': net.baseline_, 'network_params': json_array(net.get_params()),
                      **{f'tree_{name}': value for name, value in net.tree_arrays().items()}}
            return save_npz(path, {**arrays, **self._description_arrays()})
        arrays = {
            'format_version': np.array(MODEL_FORMAT),
            'kind': np.array(NOPROP_KIND),
            'hidden_weights': net.hidden_weights_, 'hidden_bias': net.hidden_bias_,
            'output_weights': net.output_weights_, 'classes': net.classes_,
            'network_params': json_array(net.get_params()), **self._description_arrays(),
        }
        if self.learnable:      # H'H is symmetric: its upper triangle, row by row
            arrays['gram_upper'] = net.packed_gram()
            arrays['cross'], arrays['class_weight'] = net.cross_, net.class_weight_
        else:
            arrays['format_version'] = np.array(1)
        return save_npz(path, arrays, stored=('gram_upper',))

    def _description_arrays(self) -> dict:
        """What every model file keeps beside its network: features, classes, temperature, meta,
        and the unknown-object detector and few-shot classes when there are."""
        arrays = {'temperature': np.array(self.temperature), 'features': json_array(self.features.to_dict()),
                  'class_names': np.array(self.class_names), 'meta': json_array(self.meta)}
        if self.novelty is not None:
            arrays['novelty'] = json_array(self.novelty.to_dict())
        if self.silhouettes is not None:
            arrays['silhouettes'] = json_array(self.silhouettes.to_dict())
        return arrays

    @classmethod
    def load(cls, path) -> 'ShapeModel':
        data = load_npz(path, required=('format_version', 'kind', 'classes', 'network_params', 'features',
                                        'class_names', 'meta'), kind='contour_net model')
        version = int(data['format_version'])
        if version not in READABLE_FORMATS:
            raise NpzFileError(f'{path}: model format {version}, this version reads '
                               f'{", ".join(map(str, READABLE_FORMATS))}')
        if str(data['kind']) == TREES_KIND:
            return cls._load_trees(path, data)
        if str(data['kind']) != NOPROP_KIND:
            raise NpzFileError(f'{path}: model kind {str(data["kind"])!r}, expected {NOPROP_KIND} or {TREES_KIND}')
        missing = [name for name in ('hidden_weights', 'hidden_bias', 'output_weights') if name not in data]
        if missing:
            raise NpzFileError(f'{path}: a contour_net model without {", ".join(missing)}')
        if version >= 2 and not {'gram_upper', 'cross', 'class_weight'} <= set(data):
            raise NpzFileError(f'{path}: a format {version} model without its training statistics '
                               f'(gram_upper, cross, class_weight)')
        features, params, novelty, silhouettes = cls._read_descriptions(path, data)
        weights, bias, output = data['hidden_weights'], data['hidden_bias'], data['output_weights']
        if (weights.ndim != 2 or weights.shape[0] != features.n_inputs or bias.shape != (weights.shape[1],)
                or output.shape != (weights.shape[1], len(data['classes']))):
            raise NpzFileError(f'{path}: inconsistent shapes: hidden {weights.shape}, bias {bias.shape}, '
                               f'output {output.shape} for {features.n_inputs} inputs')
        network = NoPropFast(**params)
        network.hidden_weights_, network.hidden_bias_, network.output_weights_ = weights, bias, output
        network.classes_ = data['classes']
        network.n_features_in_ = weights.shape[0]
        network.gram_ = network.gram_upper_ = None
        if version >= 2:
            hidden = weights.shape[1]
            upper, cross, class_weight = data['gram_upper'], data['cross'], data['class_weight']
            if (upper.shape != (hidden * (hidden + 1) // 2,) or cross.shape != output.shape
                    or class_weight.shape != (output.shape[1],)):
                raise NpzFileError(f'{path}: training statistics of shapes {upper.shape}, {cross.shape}, '
                                   f'{class_weight.shape} do not fit {hidden} hidden units and {output.shape[1]} classes')
            network.gram_upper_ = upper           # unpacked by the first learn, so loading for recognition stays quick
            network.cross_, network.class_weight_ = cross, class_weight
        # files before the temperature was kept apart have the calibrated one in network_params
        temperature = float(data['temperature']) if 'temperature' in data else None
        return cls(network, features, [str(c) for c in data['class_names']], from_json_array(data['meta']), novelty,
                   temperature, silhouettes)

    @staticmethod
    def _read_descriptions(path, data) -> tuple:
        """(features, network parameters, novelty, silhouettes) of a model file; NpzFileError naming it."""
        try:
            features = features_from_dict(from_json_array(data['features']))
            params = from_json_array(data['network_params'])
            novelty = SilhouetteNovelty.from_dict(from_json_array(data['novelty'])) if 'novelty' in data else None
            silhouettes = (SilhouetteClasses.from_dict(from_json_array(data['silhouettes']))
                           if 'silhouettes' in data else None)
        except (ValueError, KeyError, TypeError) as exc:
            raise NpzFileError(f'{path}: unreadable feature, network or novelty description: {exc}') from None
        return features, params, novelty, silhouettes

    @classmethod
    def _load_trees(cls, path, data) -> 'ShapeModel':
        from contour_net.recognition.trees import TREE_ARRAYS, BoostedTrees
        missing = [name for name in ('baseline', 'temperature', *(f'tree_{n}' for n in TREE_ARRAYS)) if name not in data]
        if missing:
            raise NpzFileError(f'{path}: a model of boosted trees without {", ".join(missing)}')
        features, params, novelty, silhouettes = cls._read_descriptions(path, data)
        try:
            network = BoostedTrees(**params).set_trees(
                data['classes'], data['baseline'], {name: data[f'tree_{name}'] for name in TREE_ARRAYS},
                features.n_inputs)
        except (ValueError, TypeError) as exc:
            raise NpzFileError(f'{path}: the trees do not fit together: {exc}') from None
        return cls(network, features, [str(c) for c in data['class_names']], from_json_array(data['meta']), novelty,
                   float(data['temperature']), silhouettes)



def _prefixes_within(prefixes, width: int) -> list:
    """The prefixes of scans ``width`` contacts wide: those up to it, and the whole scans once
    where some prefix is longer (a 35-contact scan among 70-contact ones)."""
    inside = [k for k in prefixes if k <= width]
    if len(inside) < len(prefixes) and width not in inside:
        inside.append(width)
    return inside


def fit_shape_model(dataset, heldout=None, novelty: bool = False, features: str = 'paper', components=(0, 1, 2),
                    prefixes=None, merge: float = 0.0, network: str = 'noprop', **network_params) -> ShapeModel:
    """What `contour-net train` does, callable from Python: a ShapeModel trained on ``dataset``;
    with ``heldout`` (scans of a seed never used for training) its temperature calibrated on
    them from contact CALIBRATION_FIRST_CONTACT on, and with ``novelty`` the unknown-object
    detector's threshold set on them. ``merge``: the invariant descriptors' merging of contacts
    that repeat a pose (``merge_repeated``). ``dataset`` may be several (``ShapeModel.train``).
    ValueError names what does not fit."""
    parts = list(dataset) if isinstance(dataset, (list, tuple)) else [dataset]
    if any(tuple(part.class_names) != tuple(parts[0].class_names) for part in parts):
        raise ValueError('the training files have different classes: '
                         + ' / '.join(str(list(part.class_names)) for part in parts))
    if features not in FEATURE_KINDS:
        raise ValueError(f'features are one of {", ".join(FEATURE_KINDS)}, got {features!r}')
    if novelty and heldout is None:
        raise ValueError('the unknown-object detector sets its threshold on held-out scans: give them')
    if heldout is not None and tuple(heldout.class_names) != tuple(parts[0].class_names):
        raise ValueError(f'the held-out scans have classes {list(heldout.class_names)}, the training scans '
                         f'{list(parts[0].class_names)}')
    merge = check_merge(merge)
    if merge and features == 'paper':
        raise ValueError('merging repeated contacts is a feature of the invariant descriptors, not the paper\'s inputs')
    chosen = PaperFeatures(components) if features == 'paper' else FEATURES[features](merge=merge)
    if network == 'trees' and features == 'paper':
        raise ValueError('boosted trees take the invariant descriptors (--features invariant), not the paper\'s inputs')
    model = ShapeModel.train(parts, features=chosen, prefixes=prefixes, network=network, **network_params)
    if heldout is not None:        # after each contact the held-out scans have, up to the longest training's
        contacts = min(max(part.samples.shape[1] for part in parts), heldout.samples.shape[1])
        model.calibrate(heldout, range(min(CALIBRATION_FIRST_CONTACT, contacts), contacts + 1))
    if novelty:
        training = concatenate(parts)
        model.fit_novelty(training, heldout)
        model.fit_silhouettes(training)
    return model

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
from sklearn.utils.validation import check_is_fitted, check_random_state, validate_data

from contour_net.recognition.calibration import (CALIBRATION_FIRST_CONTACT, expected_calibration_error, fit_temperature,
                                                 softmax)
from contour_net.recognition.features import FEATURE_KINDS, FEATURES, PaperFeatures, features_from_dict
from contour_net.recognition.novelty import KNOWN_QUANTILE, SilhouetteNovelty
from contour_net.recognition.npzio import NpzFileError, from_json_array, json_array, load_npz, save_npz
from contour_net.recognition.scans import concatenate

MODEL_FORMAT = 1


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

    def fit(self, X, y):
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        for name in ('n_hidden', 'weight_range', 'ridge', 'temperature'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be > 0, got {value!r}')
        self.classes_, encoded = np.unique(y, return_inverse=True)
        rng = check_random_state(self.random_state)
        w = float(self.weight_range)
        self.hidden_weights_ = rng.uniform(-w, w, (X.shape[1], int(self.n_hidden)))
        self.hidden_bias_ = rng.uniform(-w, w, int(self.n_hidden))
        hidden = self._hidden(X)
        targets = np.zeros((len(X), len(self.classes_)))
        targets[np.arange(len(X)), encoded] = 1.0          # one-out-of-n coding
        gram = hidden.T @ hidden
        gram[np.diag_indices_from(gram)] += self.ridge
        self.output_weights_ = cho_solve(cho_factor(gram, lower=False, check_finite=False),
                                         hidden.T @ targets, check_finite=False)
        return self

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
    """A fitted NoPropFast with its input features (and their training ranges) and class names.

    features: ``PaperFeatures`` (the paper's 105 inputs) or ``InvariantFeatures`` (beyond
    the paper, docs/REPRODUCTION.md); either is fitted on the training data only.
    Beyond the paper, optionally: trained on partial scans too (``prefixes``), a softmax
    temperature fitted on held-out scans (``calibrate``), and a detector of objects it was not
    trained on (``fit_novelty``).

    temperature: the softmax temperature of ``probabilities``; the network's own (its
    constructor argument) until ``calibrate`` fits one, which leaves the network unchanged.
    """

    def __init__(self, network: NoPropFast, features, class_names, meta=None, novelty=None, temperature=None):
        self.network = network
        self.features = features
        self.class_names = tuple(class_names)
        self.meta = dict(meta or {})
        self.novelty = novelty
        self.temperature = float(network.temperature if temperature is None else temperature)

    @classmethod
    def train(cls, dataset, features=None, prefixes=None, **network_params) -> 'ShapeModel':
        """prefixes: contact counts k; each scan is then also learnt as it stood after its first
        k contacts, so that the model is good on the partial scans of an early decision."""
        meta = {'dims': dataset.dims, 'components': list(dataset.components), 'trained_on': dict(dataset.meta)}
        if prefixes:
            meta['prefixes'] = sorted({int(k) for k in prefixes})
            dataset = concatenate([dataset.first_contacts(k) for k in meta['prefixes']])
        features = (features or PaperFeatures()).fit(dataset)
        network = NoPropFast(**network_params).fit(features.transform(dataset), dataset.labels)
        return cls(network, features, dataset.class_names, meta)

    def scores(self, dataset) -> np.ndarray:
        """(N, n_classes) the network's linear outputs (before the softmax) for the scans of a Dataset."""
        raw = self.network.outputs(self.features.transform(dataset))
        full = np.full((len(raw), len(self.class_names)), -np.inf)
        full[:, self.network.classes_] = raw
        return full

    def probabilities(self, dataset) -> np.ndarray:
        """(N, n_classes) class probabilities for the scans of a Dataset (calibrated if
        ``calibrate`` was run: then a confidence of p is right about a share p of the time)."""
        return softmax(self.scores(dataset), self.temperature)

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
        arrays = {
            'format_version': np.array(MODEL_FORMAT),
            'kind': np.array('contour_net.NoPropFast'),
            'hidden_weights': net.hidden_weights_, 'hidden_bias': net.hidden_bias_,
            'output_weights': net.output_weights_, 'classes': net.classes_,
            'network_params': json_array(net.get_params()), 'temperature': np.array(self.temperature),
            'features': json_array(self.features.to_dict()),
            'class_names': np.array(self.class_names), 'meta': json_array(self.meta),
        }
        if self.novelty is not None:
            arrays['novelty'] = json_array(self.novelty.to_dict())
        return save_npz(path, arrays)

    @classmethod
    def load(cls, path) -> 'ShapeModel':
        required = ('format_version', 'kind', 'hidden_weights', 'hidden_bias', 'output_weights',
                    'classes', 'network_params', 'features', 'class_names', 'meta')
        data = load_npz(path, required=required, kind='contour_net model')
        version = int(data['format_version'])
        if version != MODEL_FORMAT:
            raise NpzFileError(f'{path}: model format {version}, this version reads {MODEL_FORMAT}')
        if str(data['kind']) != 'contour_net.NoPropFast':
            raise NpzFileError(f'{path}: model kind {str(data["kind"])!r}, expected contour_net.NoPropFast')
        try:
            features = features_from_dict(from_json_array(data['features']))
            params = from_json_array(data['network_params'])
            novelty = SilhouetteNovelty.from_dict(from_json_array(data['novelty'])) if 'novelty' in data else None
        except (ValueError, KeyError, TypeError) as exc:
            raise NpzFileError(f'{path}: unreadable feature, network or novelty description: {exc}') from None
        weights, bias, output = data['hidden_weights'], data['hidden_bias'], data['output_weights']
        if (weights.ndim != 2 or weights.shape[0] != features.n_inputs or bias.shape != (weights.shape[1],)
                or output.shape != (weights.shape[1], len(data['classes']))):
            raise NpzFileError(f'{path}: inconsistent shapes: hidden {weights.shape}, bias {bias.shape}, '
                               f'output {output.shape} for {features.n_inputs} inputs')
        network = NoPropFast(**params)
        network.hidden_weights_, network.hidden_bias_, network.output_weights_ = weights, bias, output
        network.classes_ = data['classes']
        network.n_features_in_ = weights.shape[0]
        # files before the temperature was kept apart have the calibrated one in network_params
        temperature = float(data['temperature']) if 'temperature' in data else None
        return cls(network, features, [str(c) for c in data['class_names']], from_json_array(data['meta']), novelty,
                   temperature)



def fit_shape_model(dataset, heldout=None, novelty: bool = False, features: str = 'paper', components=(0, 1, 2),
                    prefixes=None, **network_params) -> ShapeModel:
    """What `contour-net train` does, callable from Python: a ShapeModel trained on ``dataset``;
    with ``heldout`` (scans of a seed never used for training) its temperature calibrated on
    them from contact CALIBRATION_FIRST_CONTACT on, and with ``novelty`` the unknown-object
    detector's threshold set on them. ValueError names what does not fit."""
    if features not in FEATURE_KINDS:
        raise ValueError(f'features are one of {", ".join(FEATURE_KINDS)}, got {features!r}')
    if novelty and heldout is None:
        raise ValueError('the unknown-object detector sets its threshold on held-out scans: give them')
    if heldout is not None and tuple(heldout.class_names) != tuple(dataset.class_names):
        raise ValueError(f'the held-out scans have classes {list(heldout.class_names)}, the training scans '
                         f'{list(dataset.class_names)}')
    chosen = PaperFeatures(components) if features == 'paper' else FEATURES[features]()
    model = ShapeModel.train(dataset, features=chosen, prefixes=prefixes, **network_params)
    if heldout is not None:
        contacts = dataset.samples.shape[1]
        model.calibrate(heldout, range(min(CALIBRATION_FIRST_CONTACT, contacts), contacts + 1))
    if novelty:
        model.fit_novelty(dataset, heldout)
    return model

"""The classifiers' inputs: scaling from training ranges, zero padding of short scans."""
import numpy as np
import pytest

from contour_net.recognition.features import ContactScaler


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

"""Calibrated confidence and knowing the unknown: temperature scaling, ECE, silhouette harmonics, novelty."""
import numpy as np
import pytest

from contour_net.recognition.calibration import expected_calibration_error, fit_temperature, softmax
from contour_net.recognition.features import silhouette_harmonics
from contour_net.recognition.novelty import SilhouetteNovelty
from contour_net.recognition.live import Recognizer
from contour_net.recognition.scans import Dataset, concatenate


def test_fit_temperature_recovers_the_temperature_the_labels_were_drawn_with():
    rng = np.random.default_rng(0)
    scores = rng.normal(size=(40000, 3))
    for true_temperature in (0.25, 1.0, 3.0):
        probabilities = softmax(scores, true_temperature)
        labels = (rng.random(len(scores))[:, None] > np.cumsum(probabilities, axis=1)).sum(axis=1)
        assert fit_temperature(scores, labels) == pytest.approx(true_temperature, rel=0.05)


def test_expected_calibration_error_against_hand_computed_cases():
    # every decision at confidence 0.9, 60 % of them right: |0.6 - 0.9| = 0.3
    probabilities = np.tile([0.9, 0.05, 0.05], (10, 1))
    labels = np.array([0] * 6 + [1] * 4)
    assert expected_calibration_error(probabilities, labels) == pytest.approx(0.3)
    # two bins: 0.55 (all right: 0.45 off) and 1.0 (all right), half the decisions each
    probabilities = np.array([[0.55, 0.45], [0.55, 0.45], [1.0, 0.0], [1.0, 0.0]])
    assert expected_calibration_error(probabilities, np.zeros(4, int)) == pytest.approx(0.5 * 0.45)


def scan_of_points(points, distances=None):
    """A 1-row Dataset of 3D contact points (and distances along the antenna)."""
    points = np.asarray(points, float)
    k = len(points)
    samples = np.zeros((1, k, 3))
    samples[0, :, 2] = 30.0 if distances is None else distances
    return Dataset(samples, np.array([k]), np.zeros(1, int), ('a',), ('xdot', 'ydot', 'distance'),
                   np.zeros(1, bool), np.ones(1), {'dims': 3}, np.arange(k)[None], points[None])


def polygon(vertices, per_edge=12):
    """Points walked along a closed polygon's edges (z = 0), as a trace would go round it."""
    vertices = np.asarray(vertices, float)
    ends = np.roll(vertices, -1, axis=0)
    t = np.arange(per_edge)[:, None] / per_edge
    return np.concatenate([a + t * (b - a) for a, b in zip(vertices, ends)])


def test_silhouette_harmonics_see_a_squares_fourth_harmonic_and_nothing_in_a_circle():
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    circle = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    square = polygon([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    h_circle = silhouette_harmonics(scan_of_points(circle))[0]
    h_square = silhouette_harmonics(scan_of_points(square))[0]
    assert np.abs(h_circle).max() < 1e-3                   # a circle's radius and height are constant
    radius = h_square[:6]                                  # harmonics 1..6 of the radius
    assert np.argmax(radius) == 3 and radius[3] > 10 * np.delete(radius, [3]).max()
    assert np.abs(h_square[6:]).max() < 1e-9               # flat: no height, constant distance


def test_silhouette_harmonics_do_not_change_with_position_size_rotation_or_where_the_trace_began():
    rng = np.random.default_rng(3)
    triangle = polygon([[2, 0, 0.3], [-1, 1.7, -0.2], [-1, -1.7, 0.1]], per_edge=11)
    distances = 30 + rng.normal(size=len(triangle))
    base = silhouette_harmonics(scan_of_points(triangle, distances))[0]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moved = 2.5 * triangle @ q.T + [10.0, -4.0, 7.0]
    shift = 7
    rolled = np.roll(moved, shift, axis=0), np.roll(distances, shift) * 1.3     # distances relative to their median
    np.testing.assert_allclose(silhouette_harmonics(scan_of_points(*rolled))[0], base, atol=0.02)


def test_novelty_threshold_turns_away_the_chosen_share_of_held_out_known_scans_and_survives_a_round_trip():
    rng = np.random.default_rng(5)

    def scans(n, wobble):
        rows = []
        for _ in range(n):
            angles = np.sort(rng.uniform(0, 2 * np.pi, 35))
            radius = 1 + wobble * np.cos(4 * angles) + 0.02 * rng.normal(size=35)
            rows.append(scan_of_points(np.stack([radius * np.cos(angles), radius * np.sin(angles),
                                                 0.05 * rng.normal(size=35)], axis=1)))
        return concatenate(rows)
    known = scans(300, 0.05)
    novelty = SilhouetteNovelty().fit(known)
    heldout = scans(300, 0.05)
    threshold = novelty.set_threshold(heldout, 0.9)
    assert np.mean(novelty.score(heldout) > threshold) == pytest.approx(0.1, abs=0.005)
    stranger = scans(100, 0.3)                                 # a much squarer trace
    assert novelty.is_unknown(stranger).mean() > 0.9
    again = SilhouetteNovelty.from_dict(novelty.to_dict())
    np.testing.assert_array_equal(again.score(stranger), novelty.score(stranger))
    assert again.threshold_ == threshold


def test_first_contacts_is_the_scan_as_it_stood_then(small_3d):
    part = small_3d.first_contacts(10)
    assert np.all(part.n_contacts == np.minimum(small_3d.n_contacts, 10))
    np.testing.assert_array_equal(part.samples[:, :10], small_3d.samples[:, :10])
    assert not part.samples[:, 10:].any() and not part.points[:, 10:].any() and np.all(part.event_steps[:, 10:] == -1)


def test_reject_unknown_needs_a_model_with_a_detector(small_3d):
    from contour_net.recognition.classifier import ShapeModel
    model = ShapeModel.train(small_3d, n_hidden=20, random_state=0)
    with pytest.raises(ValueError, match='unknown-object detector'):
        Recognizer(model, reject_unknown=True)

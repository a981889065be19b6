"""The surface normal from the contact history, against geometry computed another way."""
import math

import numpy as np
import pytest

from contour_net.model.surface_normal import ContactNormalEstimator


def touch(estimator, position, approach):
    """One free step towards ``position``, then the contact there; the normal the estimator gives."""
    estimator.observe(np.asarray(position) - 0.01 * np.asarray(approach), [False], approach)
    estimator.observe(position, [True], [0.0, 0.0])          # a blocked servo reads no velocity
    return estimator.normals()[0]


@pytest.mark.parametrize('radius, centre', [(0.2, (0.0, 0.0)), (0.05, (0.3, -0.4))])
def test_on_a_circle_the_normal_is_the_radius_through_the_chords_middle(radius, centre):
    """Contacts on a circular contour (joint space) approached from outside: the chord's
    perpendicular is the radial direction at the chord's middle angle, pointing out."""
    estimator = ContactNormalEstimator(1)
    centre = np.array(centre)
    angles = np.radians([10, 40, 65, 100, 170, 200, 290])
    for k, angle in enumerate(angles):
        radial = np.array([math.cos(angle), math.sin(angle)])
        normal = touch(estimator, centre + radius * radial, approach=-radial)          # moving inwards
        if k == 0:
            assert np.all(np.isnan(normal))                   # one contact tells no direction
            continue
        middle = (angles[k - 1] + angle) / 2
        np.testing.assert_allclose(normal, [math.cos(middle), math.sin(middle)], atol=1e-9)


def test_the_outside_is_the_side_the_antenna_came_from():
    estimator = ContactNormalEstimator(1)
    touch(estimator, [0.0, 0.0], [0.0, 1.0])                   # a wall along x, touched from below
    normal = touch(estimator, [0.1, 0.0], [0.0, 1.0])
    np.testing.assert_allclose(normal, [0.0, -1.0])
    touch(estimator, [0.2, 0.0], [0.0, -1.0])                  # touched from above: the other side
    normal = estimator.normals()[0]
    np.testing.assert_allclose(normal, [0.0, 1.0])


def test_antennas_are_independent_and_contact_less_ones_get_none():
    estimator = ContactNormalEstimator(2)
    estimator.observe([[0, 0], [0, 0]], [True, False], [[1, 0], [1, 0]])
    estimator.observe([[0, 0], [0, 0]], [False, False], [[-1, 0], [0, 1]])
    estimator.observe([[0, 0.1], [0, 0]], [True, False], [[1, 0], [0, 1]])
    normal = estimator.normals()
    np.testing.assert_allclose(normal[0], [-1.0, 0.0])         # chord along +y, approached along +x
    assert np.all(np.isnan(normal[1]))
    with pytest.raises(ValueError, match='history'):
        ContactNormalEstimator(1, history=0)

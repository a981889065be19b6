import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402


@pytest.fixture(scope='session')
def small_3d():
    """24 traced 3D scans (8 per class), shared by the classifier, dataset and evaluation tests."""
    from contour_net.dataset import generate_dataset
    from contour_net.params import default_params
    return generate_dataset(3, 8, default_params(3), seed=5, workers=2)


@pytest.fixture(scope='session')
def small_2d():
    from contour_net.dataset import generate_dataset
    from contour_net.params import default_params
    return generate_dataset(2, 5, default_params(2), seed=5, workers=1)

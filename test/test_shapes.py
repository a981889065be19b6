"""The one list of shape names (contour_net.model.shapes) and everything that must agree with it."""
import numpy as np
import pytest

from contour_net.recognition.classifier import ShapeModel
from contour_net.recognition.models import default_model_path
from contour_net.nodes.settings import SIM_NODE_SETTINGS
from contour_net.model.shapes import RECOGNITION_SHAPES, WORLD_SHAPES
from sim_bridge.shapes2d import base_shape
from sim_bridge.shapes3d import base_mesh


def test_each_world_builds_exactly_the_shapes_the_catalogue_names():
    for name in WORLD_SHAPES[2]:
        assert base_shape(name).shape[1] == 2
    for name in WORLD_SHAPES[3]:
        vertices, triangles = base_mesh(name)
        assert np.isclose(np.linalg.norm(vertices, axis=1).max(), 1.0) and len(triangles) >= 4
    for builder, dims in ((base_shape, 2), (base_mesh, 3)):
        with pytest.raises(ValueError, match=', '.join(WORLD_SHAPES[dims])):
            builder('banana')


def test_what_is_recognised_can_be_placed_and_the_shipped_model_knows_it():
    for dims in (2, 3):
        assert set(RECOGNITION_SHAPES[dims]) <= set(WORLD_SHAPES[dims])
    assert ShapeModel.load(default_model_path()).class_names == RECOGNITION_SHAPES[3]


def test_sim_node_offers_every_shape_of_both_worlds():
    shape = next(spec for spec in SIM_NODE_SETTINGS if spec.name == 'shape')
    assert set(shape.choices) == {'random', *WORLD_SHAPES[2], *WORLD_SHAPES[3]}

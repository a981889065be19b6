"""The objects of each world and the ones the recognisers learn: the one home of these names.

The worlds (sim_bridge.shapes2d, sim_bridge.shapes3d) build exactly these objects; datasets,
models, the simulated antenna, the nodes' parameter choices and the command line take their
lists from here. Plain data: anything may import it.
"""
from __future__ import annotations

# Every object a world can place: the paper's 2D shapes (section 3.1), the 3D objects of
# figure 4 (torus, octahedron) and of figure 9.
WORLD_SHAPES = {
    2: ('triangle', 'square', 'star', 'circle'),
    3: ('torus', 'octahedron', 'soccer_ball', 'cube', 'tetrahedron'),
}
# The classes recognised (sections 3.1 and 3.3), in the order of the datasets' labels.
RECOGNITION_SHAPES = {
    2: WORLD_SHAPES[2],
    3: ('soccer_ball', 'cube', 'tetrahedron'),
}
DIMS = tuple(WORLD_SHAPES)         # the worlds: planar (2) and the antenna's (3)


def check_dims(dims) -> int:
    """``dims`` if it is one of DIMS; ValueError otherwise (the one check of it)."""
    if dims not in DIMS:
        raise ValueError(f'dims must be {" or ".join(map(str, DIMS))}, got {dims!r}')
    return dims

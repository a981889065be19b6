"""What CPG the simulated worlds place their objects for, without loading a world.

Each world puts its object on the first searching circle of a CPG with Table 1's free motion and
one initial phase (simulated_antenna, simulated_head). The supervisor checks a system's cpg_nodes
against these values before anything starts, so they live here, apart from PyBullet: loading a
system file stays light (docs/SUPERVISOR.md).
"""
from __future__ import annotations

import numpy as np

from contour_net.model.controller import FREE_MOTION_PARAMS
from contour_net.model.params import default_params

PLACED_FOR_PHASE = 0.0         # the CPG's initial phase the scenes are placed for
HEAD_PLACED_FOR_PHASE = -np.pi    # the cpg_nodes' initial phase the head's scenes are placed for: along -alpha
# With a free start (the emulated servos) the CPGs start at phase 0 instead: a circle begun along +alpha
# has come back past its start 4 s later, so each start lies outward of (and below) its aimed point
# and the two start on their own sides; from phase -pi both would start inward, their shafts crossed.
HEAD_FREE_START_PHASE = 0.0


def placed_for(dims: int) -> dict:
    """The CPG values the scenes of ``dims`` are placed for: its initial phase and the parameters
    its free motion depends on, Table 1's (a CPG with others misses or hits early)."""
    params = default_params(dims)
    return {'initial_phase': PLACED_FOR_PHASE, **{name: getattr(params, name) for name in FREE_MOTION_PARAMS}}


def head_placed_for(free_start: bool = False) -> dict:
    """The CPG values the head's scenes are placed for: ``placed_for``'s, at HEAD_PLACED_FOR_PHASE,
    or with a free start at HEAD_FREE_START_PHASE."""
    return {**placed_for(3), 'initial_phase': HEAD_FREE_START_PHASE if free_start else HEAD_PLACED_FOR_PHASE}

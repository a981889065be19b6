"""The shape models shipped with the package (trained by `contour-net train`, docs/REPRODUCTION.md).

``default``: 3D, invariant descriptors, trained on the simulator's contacts with their true
distance along the antenna. ``tip_distance``: the same on contacts whose distance is the
antenna's tip, as contact_node reports on an antenna that senses contact by motor current or
a tip accelerometer (it cannot tell where along the rod it was touched). ``search_recovery``:
like ``default``, on the scans of the controller with search_recovery on, whose strides make
other contacts than the paper's 180 degree forward. ``sensed`` (issue 41): boosted trees (300 rounds, contour_net.recognition.trees)
on the invariant descriptors, repeated contacts merged (0.2), of 4500 scans through the sensed
chain (contour_net.experiments.sensing: the emulated servos on the default flexible shaft, a carbon
tube of EI 34.8, contact_node's sensing with config/contact_calibration_emulated.yaml; seed 10000
on), learnt also after their first 5, 10, ..., 35 contacts, calibrated on 450 other sensed scans
(seed 20000): 97.3 % of those whole; on 450 unseen ones (seed 60000) 97.3 % after 35 contacts and
98.4 % deciding at 0.99 from the 8th, tracing on to 70 when unsure, at a median of 12 contacts
(config/real_antenna.yaml; docs/MODEL.md, "A flexible shaft").
"""
from pathlib import Path

PACKAGED_MODELS = {'default': 'default_3d.npz', 'tip_distance': 'tip_distance_3d.npz',
                   'search_recovery': 'search_recovery_3d.npz', 'sensed': 'sensed_3d.npz'}


def packaged_model_path(name: str) -> Path:
    """The file of a packaged model by name (PACKAGED_MODELS)."""
    if name not in PACKAGED_MODELS:
        raise ValueError(f'no packaged model {name!r}; packaged: {", ".join(PACKAGED_MODELS)}')
    path = Path(__file__).resolve().parent / PACKAGED_MODELS[name]
    if not path.is_file():
        raise FileNotFoundError(f'packaged model {name} missing: {path} (make it with `contour-net train`)')
    return path


def default_model_path() -> Path:
    """The packaged default 3D model (soccer ball, cube, tetrahedron)."""
    return packaged_model_path('default')


def model_path(name_or_path: str) -> Path:
    """A packaged model's name or a path, as the classifier's ``model`` parameter takes it."""
    return packaged_model_path(name_or_path) if name_or_path in PACKAGED_MODELS else Path(name_or_path)

"""The shape model shipped with the package (trained by `contour-net train`, docs/REPRODUCTION.md)."""
from pathlib import Path

DEFAULT_MODEL = 'default_3d.npz'


def default_model_path() -> Path:
    """The packaged default 3D model (soccer ball, cube, tetrahedron)."""
    path = Path(__file__).resolve().parent / DEFAULT_MODEL
    if not path.is_file():
        raise FileNotFoundError(f'default model missing: {path} (make it with `contour-net train`)')
    return path

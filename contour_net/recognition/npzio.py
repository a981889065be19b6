"""npz files without pickle: byte-identical for identical content, written atomically.

numpy's savez stamps each member with the current time, so the same data gives different
files; here every member has a fixed timestamp. Writing goes to ``<file>.part`` and is
renamed at the end, so an interrupted run (Ctrl-C) leaves either the finished file or none.
Reading refuses object arrays (no pickle) and names the file in every error.
"""
from __future__ import annotations

import json
import os
import zipfile

import numpy as np

_FIXED_TIME = (1980, 1, 1, 0, 0, 0)
ZIP_MAGIC = b'PK\x03\x04'         # an npz is a zip archive; its first local file header


class NpzFileError(ValueError):
    """A file that is not a usable npz of the expected kind; the message names it."""


def save_npz(path, arrays: dict, stored=()) -> str:
    """Write ``arrays`` to ``path``; members named in ``stored`` are not compressed (a model's
    16 MB of training statistics: doubles barely compress, and inflating them would cost every
    node that loads the model a fifth of a second)."""
    path = os.fspath(path)
    directory = os.path.dirname(path)
    if directory:
        os.makedirs(directory, exist_ok=True)
    tmp = path + '.part'
    try:
        with zipfile.ZipFile(tmp, 'w', compression=zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(arrays):
                info = zipfile.ZipInfo(name + '.npy', date_time=_FIXED_TIME)
                info.compress_type = zipfile.ZIP_STORED if name in stored else zipfile.ZIP_DEFLATED
                with archive.open(info, 'w', force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(arrays[name]), allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def load_npz(path, required=(), kind: str = 'file') -> dict:
    """All arrays of an npz file; NpzFileError naming the file for anything wrong with it."""
    path = os.fspath(path)
    try:
        with open(path, 'rb') as stream:
            head = stream.read(4)
    except FileNotFoundError:
        raise NpzFileError(f'{path}: no such {kind}') from None
    except OSError as exc:
        raise NpzFileError(f'{path}: not a readable {kind} ({exc})') from None
    if head != ZIP_MAGIC:       # numpy would call anything that is not an archive "pickled data"
        raise NpzFileError(f'{path}: not a {kind}: not an npz archive (it starts with {head!r}, an npz with '
                           f'{ZIP_MAGIC!r})')
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise NpzFileError(f'{path}: no such {kind}') from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise NpzFileError(f'{path}: not a readable {kind} (truncated or corrupt npz: {exc})') from None
    missing = [name for name in required if name not in arrays]
    if missing:
        raise NpzFileError(f'{path}: not a {kind}: missing {", ".join(missing)}')
    return arrays


def json_array(value) -> np.ndarray:
    """A JSON document as a 0-d unicode array (readable without pickle)."""
    return np.array(json.dumps(value, sort_keys=True))


def from_json_array(array: np.ndarray):
    return json.loads(str(array))

"""Generators of the precomputed tables in ``shading/data``.

Each generator is a module runnable as ``python -m shading.tables.<name>``;
it is deterministic (quadrature, or Monte Carlo with fixed seeds) and
writes its table with the axes, the resolution and the measured error as
metadata, through :func:`save_npz`, including ``meta["lookup"]``: the
axes (name, range, transform) and which axes index each field.  The
consumers read the committed files only through :mod:`shading.lut`, which
takes the axis mapping from that metadata (see its docstring for the
format).
"""

import json
import os

import numpy as np

#: Where the committed tables live: ``shading/data``.
DATA_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data")


def data_path(name: str) -> str:
    """The committed file of table ``name``: ``shading/data/<name>.npz``."""
    return os.path.join(DATA_DIR, name + ".npz")


def save_npz(data: dict, path: str) -> None:
    """Write ``data`` (arrays, plus a JSON-able ``meta`` dict) as a compressed
    .npz: arrays as float32, ``meta`` as the string array ``meta_json``."""
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in data.items() if k != "meta"}
    arrays["meta_json"] = np.array(json.dumps(data["meta"], indent=1, sort_keys=True))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez_compressed(path, **arrays)


def load_npz(path: str) -> dict:
    """Read a table written by :func:`save_npz`: its arrays and ``meta``."""
    with np.load(path) as f:
        out = {k: f[k] for k in f.files if k != "meta_json"}
        out["meta"] = json.loads(str(f["meta_json"]))
    return out


def check_or_save(data: dict, path: str, check: bool, tol: float = 1e-6) -> int:
    """A generator's last step: with ``check``, compare every array of
    ``data`` with the committed file at ``path`` (as float32, how it is
    stored) and return 0 if the largest difference is within ``tol``, else
    1; without, write ``data`` there and return 0.  Prints what it did."""
    if check:
        old = load_npz(path)
        worst = max(float(np.max(np.abs(old[k] - np.asarray(v, dtype=np.float32))))
                    for k, v in data.items() if k != "meta")
        print("max |committed - recomputed| = %.3g (tolerance %.3g)" % (worst, tol))
        return 0 if worst <= tol else 1
    save_npz(data, path)
    print("wrote %s" % path)
    return 0

"""Generators of the precomputed tables in ``shading/data``.

Each generator is a module runnable as ``python -m shading.tables.<name>``;
it is deterministic (quadrature, or Monte Carlo with fixed seeds) and
writes its table with the axes, the resolution and the measured error as
metadata, through :func:`shading.lut.save_npz`, including ``meta["lookup"]``: the
axes (name, range, transform) and which axes index each field.  The
consumers read the committed files only through :mod:`shading.lut`, which
takes the axis mapping from that metadata (see its docstring for the
format).
"""

import numpy as np

# The file format belongs to the table API (shading.lut), which the
# generators write through.
from ..lut import DATA_DIR, load_npz, save_npz  # noqa: F401
from ..lut import path as data_path  # noqa: F401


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

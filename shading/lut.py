"""Look-up tables: load a committed table by name and interpolate it.

The one table API of the project.  Every table in ``shading/data`` is an
``.npz`` file written by its generator in :mod:`shading.tables` through
:func:`save_npz` (this module owns the file format), whose metadata says how
to read it:

    meta["lookup"] = {
        "axes":   {"roughness": {"transform": "linear", "range": [0, 1]},
                   "mu":        {"transform": "sqrt",   "range": [0, 1]}},
        "fields": {"E_correlated": ["roughness", "mu"],
                   "Eavg_correlated": ["roughness"], ...},
    }

A field is an array with one index per named axis, in that order.  Its
nodes are uniform in the *table coordinate* of each axis,
x = transform((v - lo) / (hi - lo)) in [0, 1] (first node x = 0, last
x = 1), so a lookup needs no axis arrays; the node count is the field's
own extent (two fields may sample one axis at different resolutions).
Transforms (``TRANSFORMS``): ``linear`` (x = t) and ``sqrt`` (x = sqrt(t),
nodes crowded toward v = lo, e.g. grazing cos theta).

Lookups are multilinear, clamp outside the range (NaN reads the axis' first
node, so a lookup is finite for every input), are differentiable in the
coordinates (piecewise linear; the cell index is detached) and run on the
backend of their arguments; each field is uploaded once per backend and
kept (``Table`` caches it).  Only Dr.Jit and numpy are needed: no Mitsuba
variant, no plugin.

    from shading import lut
    E = lut.table("kulla_conty").lookup("E_correlated", roughness, cos_theta)
"""
from __future__ import annotations

import os
from typing import Dict

import drjit as dr
import numpy as np

from . import bounds
from .arrays import backend

#: Where the committed tables live.
DATA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")

#: Axis transforms t -> x from the normalised value t = (v - lo)/(hi - lo)
#: in [0, 1] to the coordinate the nodes are uniform in.
TRANSFORMS = {
    "linear": lambda t: t,
    "sqrt": dr.safe_sqrt,
}


class TableError(ValueError):
    """A table name, field or axis that does not exist, or metadata that
    does not describe its arrays."""


def path(name: str) -> str:
    """The file of the committed table ``name`` (``shading/data/<name>.npz``)."""
    return os.path.join(DATA_DIR, name + ".npz")


def save_npz(data: dict, path: str) -> None:
    """Write ``data`` (arrays, plus a JSON-able ``meta`` dict) as a compressed
    .npz: arrays as float32, ``meta`` as the string array ``meta_json``."""
    import json
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in data.items() if k != "meta"}
    arrays["meta_json"] = np.array(json.dumps(data["meta"], indent=1, sort_keys=True))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez_compressed(path, **arrays)


def load_npz(path: str) -> dict:
    """Read a table written by :func:`save_npz`: its arrays and ``meta``."""
    import json
    with np.load(path) as f:
        out = {k: f[k] for k in f.files if k != "meta_json"}
        out["meta"] = json.loads(str(f["meta_json"]))
    return out


def names():
    """The committed tables, by name."""
    return sorted(f[:-4] for f in os.listdir(DATA_DIR) if f.endswith(".npz"))


class Table:
    """One committed table: its numpy arrays (``arrays``), metadata
    (``meta``) and the lookup description read from it."""

    def __init__(self, name: str, file: str = None):
        """The committed table ``name``, or (``file`` given) the table in
        that file, ``name`` then only labelling messages."""
        file = file or path(name)
        if not os.path.isfile(file):
            raise TableError("unknown table %r; committed tables: %s"
                             % (name, ", ".join(names())))
        data = load_npz(file)
        self.name = name
        self.meta = data.pop("meta")
        self.arrays: Dict[str, np.ndarray] = data
        spec = self.meta.get("lookup")
        if not spec:
            raise TableError("table %r has no 'lookup' metadata (regenerate it with %s)"
                             % (name, self.meta.get("generator", "its generator")))
        self.axes = spec["axes"]
        self.fields = spec["fields"]
        for field, axes in self.fields.items():
            shape = self.arrays[field].shape
            if len(shape) != len(axes) or any(a not in self.axes for a in axes) \
                    or min(shape) < 2:
                raise TableError("table %r: field %r of shape %s does not match its axes %s"
                                 % (name, field, shape, axes))
        for axis, a in self.axes.items():
            if a["transform"] not in TRANSFORMS:
                raise TableError("table %r: axis %r has unknown transform %r; known: %s"
                                 % (name, axis, a["transform"], ", ".join(TRANSFORMS)))
        self._device = {}

    def shape(self, field: str):
        return self.arrays[self._field(field)].shape

    def _field(self, field):
        if field not in self.fields:
            raise TableError("table %r has no field %r; fields: %s"
                             % (self.name, field, ", ".join(sorted(self.fields))))
        return field

    def device_array(self, field: str, module):
        """The field flattened (row-major) as a Float of ``module``'s
        backend, uploaded once."""
        key = (field, module.__name__)
        if key not in self._device:
            flat = np.ascontiguousarray(self.arrays[field], dtype=np.float32).ravel()
            self._device[key] = module.Float(flat)
        return self._device[key]

    def coordinate(self, axis: str, value):
        """Table coordinate x in [0, 1] of ``value`` on ``axis`` (clamped;
        NaN gives 0, the axis' first node)."""
        a = self.axes[axis]
        lo, hi = a["range"]
        t = bounds.clamp((value - lo) / (hi - lo), 0.0, 1.0)
        return TRANSFORMS[a["transform"]](t)

    def lookup(self, field: str, *values):
        """Multilinear interpolation of ``field`` at ``values``, one per
        axis in the field's order (Dr.Jit arrays or Python numbers; at least
        one array fixes the backend, else Dr.Jit's ``auto`` one).  Returns a
        Float; differentiable in the values."""
        axes = self.fields[self._field(field)]
        if len(values) != len(axes):
            raise TableError("table %r, field %r: %d coordinates given, expected %d (%s)"
                             % (self.name, field, len(values), len(axes), ", ".join(axes)))
        m = backend(*values)
        coords = [self.coordinate(a, m.Float(v)) for a, v in zip(axes, values)]
        return lerp_nd(self.device_array(field, m), self.arrays[field].shape, coords, m)


def lerp_nd(table, shape, coords, module):
    """Multilinear interpolation on a uniform node grid: ``table`` holds
    ``shape`` nodes (row-major, flattened), ``coords`` one coordinate in
    [0, 1] per axis (0 and 1 are the first and last nodes).  Linear along
    the last axis first, then outward: for two axes
    lerp(lerp(v00, v01, t1), lerp(v10, v11, t1), t0).  Differentiable in the
    coordinates (the cell index is detached)."""
    idx, frac = [], []
    for c, n in zip(coords, shape):
        f = bounds.clamp(c, 0.0, 1.0) * (n - 1)
        i = dr.minimum(module.UInt32(dr.floor(dr.detach(f))), n - 2)   # in bounds: f in [0, n-1]
        idx.append(i)
        frac.append(f - module.Float(i))
    strides = [int(np.prod(shape[k + 1:])) for k in range(len(shape))]
    base = idx[-1]
    for k in range(len(shape) - 2, -1, -1):
        base = idx[k] * strides[k] + base

    def corner(axis, offset):
        if axis == len(shape):
            # in bounds: each idx <= n - 2 of its axis, so base + offset < prod(shape)
            return dr.gather(module.Float, table, base + offset if offset else base)
        return dr.lerp(corner(axis + 1, offset), corner(axis + 1, offset + strides[axis]),
                       frac[axis])
    return corner(0, 0)


_tables: Dict[str, Table] = {}


def table(name: str) -> Table:
    """The committed table ``name``, loaded once per process."""
    if name not in _tables:
        _tables[name] = Table(name)
    return _tables[name]

"""Indices that stay in bounds for every input: NaN, ±Inf, huge values.

Why this module exists.  On Dr.Jit's LLVM backend ``dr.clip``,
``dr.minimum`` and ``dr.maximum`` propagate NaN (they lower to LLVM's
``minimum``/``maximum``), and converting a NaN or out-of-range float to
``UInt32`` is target dependent: on an AVX2 target (8 lanes) it gives
0x80000000, an index 2^31 that reads far outside any table (segmentation
fault); on the AVX-512 host the same code happened to survive, and on a GPU
it is an illegal address.  Clipping a float and converting it to ``UInt32``
is therefore *not* a safe index.  Every float that becomes an index in this project goes
through :func:`clamp` or :func:`cell` below, which compare before they
clamp (a comparison with NaN is false), so the index is in range for every
input, and ``dr.gather``/``dr.scatter`` calls either pass an ``active``
mask or carry a ``# in bounds:`` comment saying why their index cannot
leave the array (``tests/test_bounds.py`` lists every call and enforces
this).

Each function is branch-free, differentiable where its value is
(:func:`clamp` passes the gradient of ``x`` inside the range) and runs on
the backend of its arguments.
"""
from __future__ import annotations

import drjit as dr

from .arrays import backend


def clamp(x, lo, hi):
    """``x`` clamped to [lo, hi], with NaN mapped to ``lo`` (``dr.clip``
    keeps NaN).  +Inf gives ``hi``, -Inf ``lo``."""
    return dr.select(x >= lo, dr.minimum(x, hi), lo)


def cell(x, n):
    """The UInt32 index ``floor(x)`` of an array of ``n`` cells, clamped to
    [0, n - 1]: NaN and -Inf give 0, +Inf gives n - 1.  ``n`` is a Python
    int or an array (per-lane sizes), at least 1."""
    m = backend(x, n)
    hi = m.Float(n) - 1.0 if dr.is_array_v(n) else float(n - 1)
    return m.UInt32(clamp(dr.floor(x), 0.0, hi))


def finite(x, fallback=0.0):
    """``x`` where it is finite, else ``fallback`` (per component for a
    vector)."""
    return dr.select(dr.isfinite(x), x, fallback)


def all_finite(v):
    """Mask: every component of the 3-vector (or scalar array) ``v`` is
    finite."""
    if dr.depth_v(v) > 1:
        return dr.isfinite(v[0]) & dr.isfinite(v[1]) & dr.isfinite(v[2])
    return dr.isfinite(v)

"""Helpers shared by the image-comparison tests: render a scene dict, and
the relative L1 distance between two images."""
import warnings

import mitsuba as mi
import numpy as np


def render_dict(d, seed=1):
    """``mi.render`` of the scene dict ``d`` at ``seed`` as a float64 array
    (the plugins' warnings, e.g. of an approximated light, silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(mi.render(mi.load_dict(d), seed=seed), dtype=np.float64)


def rel_l1(a, b):
    """sum |a - b| / sum |b|: the L1 distance of ``a`` from ``b`` relative to ``b``."""
    return float(np.abs(a - b).sum() / np.abs(b).sum())

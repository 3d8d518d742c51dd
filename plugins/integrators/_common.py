"""Helpers shared by the integrator plugins (``path_ref`` and the ones that
follow it): detached MIS weights, the path-replay gradient factor, the
non-finite guard and integer-property parsing.

Not a plugin module: the leading underscore keeps it out of discovery
(``plugins.plugin_classes`` skips ``_*`` modules), and it is re-imported with
the plugin modules after a variant switch.
"""
from __future__ import annotations

import warnings

import drjit as dr
import numpy as np

from plugins.common import ParameterError


def mis_weight_power(pdf_a, pdf_b):
    """Power-heuristic MIS weight of strategy a, detached.

    Ref: Veach 1997, "Robust Monte Carlo Methods for Light Transport
    Simulation", Eq. 9.13 with beta = 2:  w_a = p_a^2 / (p_a^2 + p_b^2).

    ``pdf_a``, ``pdf_b``: densities in the same measure (solid angle), >= 0.
    Returns 1 where ``pdf_b`` = 0 < ``pdf_a``, and 0 where both are 0 or a
    density is infinite (the ratio is then not finite: 0/0 or inf/inf).
    The weight is detached: it is a partition of unity over strategies, so
    its derivative is not part of the estimator (Vicini et al. 2021, Sec. 4).
    """
    a2 = dr.square(dr.detach(pdf_a))
    b2 = dr.square(dr.detach(pdf_b))
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def relative_grad(x):
    """A factor of primal value 1 whose derivative is dx / x.

    Multiplying a detached radiance L = f * (rest) by ``relative_grad(f)``
    injects the derivative L * df / f = (rest) * df without re-evaluating
    the rest of the path (Vicini et al. 2021, Eq. 10).  The input is guarded
    before it is inverted: where x = 0 the factor's derivative is 0, never
    0 * inf (a NaN that would reach the parameter's gradient).
    """
    xd = dr.detach(x)
    inv = dr.select(xd != 0, dr.rcp(dr.select(xd != 0, xd, 1.0)), 0.0)
    scaled = x * inv
    return scaled - dr.detach(scaled) + 1.0


def finite(x):
    """``x`` with non-finite entries (a BSDF's NaN at grazing angles, an
    infinite 1/pdf) replaced by 0, so one bad sample cannot poison a pixel."""
    return dr.select(dr.isfinite(x), x, 0.0)


def first_float(value) -> float:
    """The first lane of a Dr.Jit array, numpy array or Python number (a
    traversed width-1 parameter, a description's angle) as a float."""
    return float(np.asarray(value, dtype=np.float64).ravel()[0])


def check_int(plugin, name, value, lo):
    """``value`` as an integer >= lo (a float with an integer value, or a
    numpy integer, is accepted), with one-line errors naming ``plugin`` and
    the parameter; lo = -1 is documented as 'infinite'."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ParameterError("%s: parameter '%s' = %r must be an integer >= %d"
                                 % (plugin, name, value, lo))
    if value < lo:
        raise ParameterError("%s: parameter '%s' = %d is out of range; allowed: "
                             "integer >= %d%s" % (plugin, name, value, lo,
                                                  " (-1 = infinite)" if lo == -1 else ""))
    return int(value)


def get_int(plugin, props, name, default, lo):
    """The integer property ``name`` of ``props`` (``default`` when absent),
    checked by check_int."""
    if name not in props:
        return default
    return check_int(plugin, name, props.get(name), lo)


def scene_has_emissive_bsdf(scene) -> bool:
    """Whether any shape's BSDF reports the 'emissive' attribute (pbr does
    when its emissive was given or is non-zero; twosided forwards the
    question).  Checked in Python once per render, so an integrator adds
    the emission lookup to its kernel only for scenes that need it."""
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        if bsdf is not None and bool(dr.any(bsdf.has_attribute("emissive"))):
            return True
    return False


class GeometryGradientWarning(UserWarning):
    """Shape or sensor parameters are differentiated beside others: their
    gradients stay zero (no visibility or geometry terms)."""


#: Parameter sets already warned about (warn once per set per process).
_WARNED_GEOMETRY = set()


def check_no_geometry_gradients(plugin, params) -> None:
    """One clear error when every parameter of ``params`` (a SceneParameters
    handed to ``mi.render``) that carries gradients belongs to a shape or a
    sensor: an integrator without geometry gradients would otherwise end in
    Dr.Jit's "does not depend on the input variable(s)" (backward) or a
    silent zero (forward).  Parameters of other kinds beside them pass
    (their gradients are right): then a GeometryGradientWarning, once per
    set of parameters, says that the geometry's stay zero."""
    import mitsuba as mi

    props = getattr(params, "properties", None)
    if not props:
        return
    geometry, others = [], []
    for key, (value, value_type, node, _flags) in props.items():
        try:
            if value_type is not None:      # held by a C++ object (vertex_positions ...)
                value = mi.get_property(value, value_type, node)
            enabled = dr.grad_enabled(value)
        except Exception:                   # not a Dr.Jit value
            continue
        if enabled:
            (geometry if isinstance(node, (mi.Shape, mi.Sensor)) else others).append(key)
    if geometry and others:
        # the other gradients are right; say once that these stay zero
        if tuple(geometry) not in _WARNED_GEOMETRY:
            _WARNED_GEOMETRY.add(tuple(geometry))
            warnings.warn("%s: no geometry gradients: the gradient of %s stays zero (those of "
                          "%s are computed)" % (plugin, ", ".join(repr(k) for k in geometry),
                                               ", ".join(repr(k) for k in others)),
                          GeometryGradientWarning, stacklevel=3)
    if geometry and not others:
        raise RuntimeError(
            "%s: no geometry gradients: the differentiated parameter%s %s belong%s to a "
            "shape or sensor; allowed: BSDF, texture and emitter parameters (for geometry "
            "use Mitsuba's prb_projective or direct_projective)"
            % (plugin, "s" if len(geometry) > 1 else "", ", ".join(repr(k) for k in geometry),
               "" if len(geometry) > 1 else "s"))

"""Helpers shared by the integrator plugins: the scene checks and small
conversions (the estimators' MIS weight, gradient factor and non-finite
guard are math: shading.estimators; integer properties are read by
plugins.common, with the other parameter helpers).

Not a plugin module (plugins.MODULES lists those); it is re-imported with
the plugin modules after a variant switch.
"""
from __future__ import annotations

import warnings

import drjit as dr
import numpy as np



def first_float(value) -> float:
    """The first lane of a Dr.Jit array, numpy array or Python number (a
    traversed width-1 parameter, a description's angle) as a float."""
    return float(np.asarray(value, dtype=np.float64).ravel()[0])


def is_punctual(e) -> bool:
    """Emitter ``e`` is a delta light (a position or a direction): no ray
    can find it."""
    import mitsuba as mi
    delta = int(mi.EmitterFlags.DeltaPosition) | int(mi.EmitterFlags.DeltaDirection)
    return bool(int(e.flags()) & delta)


def scene_has_emissive_bsdf(scene) -> bool:
    """Whether any shape's BSDF reports the 'emissive' attribute (pbr does
    when its emissive was given or is non-zero), inside any wrapper.  Checked in Python once per render, so an integrator adds
    the emission lookup to its kernel only for scenes that need it."""
    from plugins.bsdfs import layers
    for shape in scene.shapes():
        for bsdf in layers(shape.bsdf()).leaves():     # inside normalmap & co.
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

"""Mitsuba glue: BSDF, emitter and integrator classes that adapt the pure
models of :mod:`shading`.

The plugin modules are listed in :data:`MODULES` (an explicit list, not
whatever a folder happens to hold); each declares ``PLUGINS = {name:
class}``, so adding a plugin means adding a module and its line here
(tests/test_contracts.py checks that every module declaring PLUGINS is
listed).  The other modules beside them (``_common``, ``shadows``,
``screen_space``, ...) are helpers.  Registration is per Mitsuba variant,
so :func:`register_all` must run after every ``mi.set_variant``.
"""
from __future__ import annotations

import importlib

_KINDS = {
    "bsdfs": "register_bsdf",
    "emitters": "register_emitter",
    "integrators": "register_integrator",
    "textures": "register_texture",
}


#: The plugin modules, per kind (import paths below plugins.<kind>).
MODULES = {
    "bsdfs": ("blinn_phong", "ggx_random_walk", "lambert", "pbr", "phong", "subsurface"),
    "emitters": ("area_light", "directional_light", "point_light", "spot_light"),
    "integrators": ("ambient_occlusion", "deferred", "denoised", "path_ref"),
    "textures": ("product",),
}

_loaded_for = None  # the variant the plugin modules were last imported for


def plugin_classes() -> dict[str, tuple[str, type]]:
    """``{name: (kind, class)}`` for every plugin module of the project.

    Plugin classes subclass variant-specific Mitsuba types, so after a
    variant switch every plugin module (and every private helper module
    beside them) is dropped from ``sys.modules`` and imported afresh; the
    imports between them then resolve to fresh modules too."""
    import sys

    import mitsuba as mi

    global _loaded_for
    if _loaded_for != mi.variant():
        prefixes = tuple("plugins.%s." % kind for kind in _KINDS)
        for name in [m for m in sys.modules if m.startswith(prefixes)]:
            del sys.modules[name]
        _loaded_for = mi.variant()
    found = {}
    for kind, module in _plugin_modules():
        for name, cls in getattr(module, "PLUGINS", {}).items():
            if name in found:
                raise RuntimeError("plugin name %r declared twice" % name)
            found[name] = (kind, cls)
    return found


def _plugin_modules():
    """``(kind, module)`` for every plugin module of :data:`MODULES`."""
    for kind in _KINDS:
        for name in MODULES[kind]:
            yield kind, importlib.import_module("plugins.%s.%s" % (kind, name))


#: Valid ranges of the Mitsuba built-ins one is likely to fit, which cannot
#: declare their own (from Mitsuba 3's plugin documentation): keyed by
#: plugin, then parameter name, as the ``RANGES`` tables of our modules.
MITSUBA_RANGES = {
    "diffuse": {"reflectance": (0.0, 1.0)},
    "principled": {name: (0.0, 1.0) for name in (
        "base_color", "roughness", "anisotropic", "metallic", "spec_trans", "specular",
        "spec_tint", "sheen", "sheen_tint", "flatness", "clearcoat", "clearcoat_gloss")},
    "roughconductor": {"alpha": (0.0, None), "alpha_u": (0.0, None), "alpha_v": (0.0, None)},
    "point": {"intensity": (0.0, None)},
    "spot": {"intensity": (0.0, None)},
    "area": {"radiance": (0.0, None)},
    "directional": {"irradiance": (0.0, None)},
    "constant": {"radiance": (0.0, None)},
    "envmap": {"scale": (0.0, None)},
}


def declared_ranges() -> dict[str, dict[str, tuple]]:
    """``{plugin: {parameter: (lo, hi)}}``: the ``RANGES`` table of every
    plugin module (for each plugin it declares) and :data:`MITSUBA_RANGES`;
    None is an open side.  Needs a Mitsuba variant (the modules import it)."""
    plugin_classes()  # drops modules of another variant
    out = {name: dict(table) for name, table in MITSUBA_RANGES.items()}
    for _, module in _plugin_modules():
        for name in getattr(module, "PLUGINS", {}):
            out[name] = dict(getattr(module, "RANGES", {}))
    return out


def parameter_ranges() -> dict[str, tuple[float, float]]:
    """``{parameter name: (lo, hi)}`` over every plugin (open sides as
    -inf/inf), the table ``shading.tools.fit`` clamps by.  Two plugins that
    declare different ranges under one name are an error: a name means one
    quantity."""
    import math

    merged, owner = {}, {}
    for plugin, table in declared_ranges().items():
        for name, (lo, hi) in table.items():
            rng = (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))
            if name in merged and merged[name] != rng:
                raise RuntimeError("parameter %r: %s declares %s but %s declares %s"
                                   % (name, owner[name], merged[name], plugin, rng))
            merged.setdefault(name, rng)
            owner.setdefault(name, plugin)
    return merged


def register_all() -> list[str]:
    """Register every plugin for the current variant; returns their names."""
    import mitsuba as mi

    names = []
    for name, (kind, cls) in plugin_classes().items():
        getattr(mi, _KINDS[kind])(name, cls)
        names.append(name)
    return names

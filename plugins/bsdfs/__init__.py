"""BSDF plugins, one module each (listed in ``plugins.MODULES``).

:func:`describe` is the one way an integrator that shades without sampling
(``deferred``, ``recommend``'s notes) learns what a material is: this
project's BSDFs answer through their ``describe()`` method, Mitsuba's
built-ins through :func:`describe_builtin`, never by class name of a
Python plugin (every one reports "BSDF").
"""

#: Mitsuba's C++ wrappers (their class_name(), the only handle a C++ object
#: gives from Python): they hide or alter the material inside them.
WRAPPERS = {"TwoSidedBRDF": "twosided", "NormalMap": "normalmap", "BumpMap": "bumpmap",
            "MaskBSDF": "mask"}


def describe(bsdf) -> dict:
    """A plain ``dict`` describing the BSDF instance ``bsdf`` (None on a
    miss gives ``{"model": "none"}``).

    Every description has ``model`` ('pbr' | 'lambert' | 'phong' |
    'blinn_phong' | 'subsurface' | 'ggx_random_walk' | 'other' | 'none'),
    ``bsdf`` (the instance), ``parameters`` (the attribute names it
    answers ``eval_attribute_1/3`` for) and ``wrappers`` (the names of the
    Mitsuba wrappers it sits in, outermost first: 'twosided', 'normalmap',
    'bumpmap', 'mask').  Then per model: pbr ``config`` (its
    shading.config.PbrConfig); phong / blinn_phong ``normalized`` (bool);
    subsurface ``method``.

    A wrapped material is described as the wrapper: model 'other', its
    ``wrappers`` named (Mitsuba 3.9.1 gives no handle on the BSDF inside
    from Python; twosided forwards the attributes of the side hit,
    normalmap and bumpmap hide them)."""
    if bsdf is None:
        return {"model": "none", "bsdf": None, "parameters": (), "wrappers": ()}
    method = getattr(bsdf, "describe", None)
    if callable(method):
        return method()
    return describe_builtin(bsdf)


def _has(bsdf, name) -> bool:
    import drjit as dr
    try:
        return bool(dr.all(bsdf.has_attribute(name)))
    except Exception:           # a BSDF whose has_attribute refuses the name
        return False


def describe_builtin(bsdf) -> dict:
    """Mitsuba's own BSDFs: ``diffuse`` (and any C++ BSDF that is purely
    diffuse, one-sided and reports a ``reflectance``) is 'lambert'; the
    wrappers of :data:`WRAPPERS` name themselves; anything else is
    'other' (a renderer must sample it)."""
    import mitsuba as mi
    name = bsdf.class_name()
    if name in WRAPPERS:
        return {"model": "other", "bsdf": bsdf, "parameters": (),
                "wrappers": (WRAPPERS[name],)}
    lambert = int(mi.BSDFFlags.DiffuseReflection) | int(mi.BSDFFlags.FrontSide)
    if _has(bsdf, "reflectance") and int(bsdf.flags()) == lambert:
        return {"model": "lambert", "bsdf": bsdf, "parameters": ("reflectance",),
                "wrappers": ()}
    return {"model": "other", "bsdf": bsdf, "parameters": (), "wrappers": ()}

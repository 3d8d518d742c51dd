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

    A wrapped material is described as the material inside it (found by
    :func:`layers`), with ``wrappers`` naming the wrappers on the way and
    ``bsdf`` the outermost instance; when a ``twosided`` holds two
    different materials, the front one.  Note that normalmap and bumpmap
    hide the attributes of the material inside from a vectorised
    ``eval_attribute`` call: read them on ``layers(bsdf).leaves()``."""
    if bsdf is None:
        return {"model": "none", "bsdf": None, "parameters": (), "wrappers": ()}
    layer = layers(bsdf)
    if layer.kind != "leaf":
        inner = describe(layer.leaves()[0])
        return dict(inner, bsdf=bsdf, wrappers=layer.wrappers() + tuple(inner["wrappers"]))
    method = getattr(bsdf, "describe", None)
    if callable(method):
        return method()
    return describe_builtin(bsdf)


class Layer:
    """One level of a material as Mitsuba's wrappers nest it: ``kind``
    ('leaf', or a :data:`WRAPPERS` value), ``bsdf`` the instance at this
    level, ``children`` the levels inside (twosided: front, back; the
    others: one), and what the wrapper holds: ``texture`` (normalmap: its
    normal texture; bumpmap: its height; mask: the opacity) and ``scale``
    (bumpmap)."""

    def __init__(self, kind, bsdf, children=(), texture=None, scale=1.0):
        self.kind, self.bsdf, self.children = kind, bsdf, tuple(children)
        self.texture, self.scale = texture, scale

    def leaves(self) -> list:
        """The materials inside, distinct, front first."""
        if self.kind == "leaf":
            return [self.bsdf]
        out = []
        for c in self.children:
            out += [b for b in c.leaves() if all(b is not o for o in out)]
        return out

    def wrappers(self) -> tuple:
        """The wrapper kinds from this level down the front path."""
        if self.kind == "leaf":
            return ()
        return (self.kind,) + self.children[0].wrappers()

    def any(self, kind) -> bool:
        return self.kind == kind or any(c.any(kind) for c in self.children)


def held_objects(obj) -> dict:
    """The objects and values ``obj`` hands to a traversal (Mitsuba's
    ``TraversalCallback``: a wrapper's ``nested_bsdf``, ``brdf_0``, its
    textures), by name: the one handle Mitsuba 3.9.1 gives from Python on
    what a C++ wrapper holds."""
    import mitsuba as mi

    class _Collect(mi.TraversalCallback):
        def __init__(self):
            super().__init__()
            self.found = {}

        def put(self, name, value, flags, *rest):
            self.found[name] = value

    cb = _Collect()
    obj.traverse(cb)
    return cb.found


def layers(bsdf) -> Layer:
    """The wrapper tree of ``bsdf`` (:class:`Layer`), down to the materials
    inside; a BSDF that is no wrapper is one 'leaf'."""
    kind = WRAPPERS.get(bsdf.class_name()) if bsdf is not None else None
    if kind is None:
        return Layer("leaf", bsdf)
    held = held_objects(bsdf)
    if kind == "twosided":
        return Layer(kind, bsdf, (layers(held["brdf_0"]), layers(held["brdf_1"])))
    nested = layers(held["nested_bsdf"])
    if kind == "normalmap":
        return Layer(kind, bsdf, (nested,), texture=held["normalmap"])
    if kind == "bumpmap":
        import mitsuba as mi
        return Layer(kind, bsdf, (nested,), texture=held["nested_texture"],
                     scale=float(mi.traverse(bsdf)["scale"]))
    return Layer(kind, bsdf, (nested,), texture=held["opacity"])          # mask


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
    lambert = int(mi.BSDFFlags.DiffuseReflection) | int(mi.BSDFFlags.FrontSide)
    if _has(bsdf, "reflectance") and int(bsdf.flags()) == lambert:
        return {"model": "lambert", "bsdf": bsdf, "parameters": ("reflectance",),
                "wrappers": ()}
    return {"model": "other", "bsdf": bsdf, "parameters": (), "wrappers": ()}

"""Helpers shared by the BSDF plugins.

Not a plugin module (plugins.MODULES lists those); it
is re-imported with the plugin modules after a variant switch.

Material attributes
-------------------
An integrator that does not trace paths (a G-buffer / deferred renderer)
reads material parameters without knowing plugin classes, through Mitsuba's
vectorised attribute calls on the BSDF pointer of a surface interaction::

    bsdf = si.bsdf()
    base_color = bsdf.eval_attribute_3("base_color", si)   # mi.Color3f
    roughness = bsdf.eval_attribute_1("roughness", si)     # mi.Float
    has = bsdf.has_attribute("emissive")                   # mi.Bool

Mitsuba's C++ default (it walks the BSDF's ``traverse()``) already answers
for constant and RGB bitmap parameters, but its ``eval_attribute_3`` calls
``Texture.eval_3``, which a ``checkerboard`` does not implement and a
monochrome bitmap refuses: one such parameter anywhere in the call raises
for every lane.  :func:`texture_attributes` gives our BSDFs the four methods
with the texture's own ``eval`` (which every texture implements, and which
in RGB variants is the RGB value; a scalar texture comes back as grey), so
every parameter comes back for every texture.  Unknown names answer 0 (and
``has_attribute`` false), as Mitsuba does for a BSDF without the attribute.
The values are attached: gradients flow to the parameters.
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi


def lane_wide(value, si):
    """``value`` at the width of ``si``'s lanes.

    A constant texture evaluates to one lane; every later operation with a
    wide array then broadcasts it, and reverse-mode AD answers each
    broadcast with a horizontal reduction that Dr.Jit evaluates as a kernel
    of its own.  One backward pass through pbr's tabulated Kulla-Conty
    sample + eval on 256 lanes made 332 reductions (56 s of cold LLVM
    compilation); widened once, 14 (7.7 s).  The value is unchanged
    (x + 0)."""
    n = dr.width(si.wi)
    if dr.width(value) == n or n <= 1:
        return value
    return value + dr.zeros(type(value), n)


#: Kinds of attribute: how the BSDF itself evaluates the texture.
COLOR, SCALAR = 3, 1


def texture_attributes(cls):
    """Class decorator: give a BSDF class whose ``ATTRIBUTES`` maps each
    parameter name to ``(member, kind)`` -- the member holding its texture
    and ``COLOR`` (the BSDF reads ``texture.eval``) or ``SCALAR`` (it reads
    ``texture.eval_1``) -- the methods ``has_attribute``,
    ``eval_attribute`` (Spectrum), ``eval_attribute_1`` (Float) and
    ``eval_attribute_3`` (Color3f).

    Each returns what the BSDF shades with: a SCALAR parameter comes back
    from ``eval_1`` (grey in ``eval_attribute_3``), a COLOR parameter from
    ``eval`` (the mean of its channels in ``eval_attribute_1``).  This
    matters beyond eval_3's gaps: Mitsuba 3.9.1's ``checkerboard`` answers
    ``eval`` and ``eval_1`` with its two colours swapped.  An optional
    method ``_attribute_present(self, name)`` makes ``has_attribute`` false
    for a parameter that is held but inactive (pbr's ``emissive`` when
    nothing emits); its value still reads.  (A mixin base class would be
    simpler, but nanobind classes accept one base only.)"""
    members = dict(cls.ATTRIBUTES)
    present = getattr(cls, "_attribute_present", None)

    def has_attribute(self, name, active=True):
        return mi.Bool(name in members and (present is None or bool(present(self, name))))

    def _color(self, name, si, active):
        member, kind = members[name]
        tex = getattr(self, member)
        if kind == SCALAR:
            return mi.Color3f(tex.eval_1(si, active))
        # RGB variants: eval is the RGB value for every texture kind (eval_3
        # is missing on checkerboard and refused by monochrome bitmaps).
        return mi.Color3f(tex.eval(si, active)) if mi.is_rgb else tex.eval_3(si, active)

    def eval_attribute(self, name, si, active=True):
        if name not in members:
            return mi.Spectrum(0.0)
        member, kind = members[name]
        tex = getattr(self, member)
        value = tex.eval(si, active) if kind == COLOR else mi.Spectrum(tex.eval_1(si, active))
        return dr.select(active, value, 0.0)

    def eval_attribute_1(self, name, si, active=True):
        if name not in members:
            return mi.Float(0.0)
        member, kind = members[name]
        if kind == SCALAR:
            value = getattr(self, member).eval_1(si, active)
        else:
            c = _color(self, name, si, active)
            value = (c.x + c.y + c.z) / 3.0
        return dr.select(active, value, 0.0)

    def eval_attribute_3(self, name, si, active=True):
        if name not in members:
            return mi.Color3f(0.0)
        return dr.select(active, _color(self, name, si, active), 0.0)

    cls.has_attribute = has_attribute
    cls.eval_attribute = eval_attribute
    cls.eval_attribute_1 = eval_attribute_1
    cls.eval_attribute_3 = eval_attribute_3
    return cls

"""Ambient occlusion and the ambient term in ``deferred`` (``ao``,
``ambient``): each AO method one function of :data:`METHODS`.

A is computed once per pixel at the pixel's hit (also under flat /
gouraud shading), detached, and multiplies the approximated environment
terms (sh, irradiance_map, split_sum: they have no visibility of their
own) and the ambient term, never punctual or area lights and never the
Monte Carlo environment (which traces its own shadow rays).
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from plugins.integrators.deferred.gbuffer import block_mean
from shading.warp import LATTICE_G2


def _none(g):
    """``none``: A = 1."""
    return mi.Float(1.0)


def _material(g):
    """``material``: the material's own occlusion texture (pbr's ``ao``),
    1 on materials without one."""
    occ = mi.Float(1.0)
    for key, i, ad in g.materials.adapters():
        m = g.valid & (g.materials.mid == i)
        ao = ad.material_ao(g, g.si, m)
        if ao is not None:
            occ = dr.select(m, ao, occ)
    return occ


def _raytraced(g):
    """``raytraced``: the cosine-weighted unoccluded fraction within
    ao_radius by ao_samples rays per hit (shifted-lattice directions,
    ambient_occlusion.visibility_raytraced)."""
    from plugins.integrators.ambient_occlusion import visibility_raytraced
    s = g.settings
    with dr.suspend_grad():
        n = s.ao_samples
        si_r, act, src, j = g.replicated(g.si, g.valid, n)
        u = g.lattice_2d(src, j, n, LATTICE_G2)
        nrm = si_r.sh_frame.n
        nrm = dr.select(mi.Frame3f.cos_theta(si_r.wi) < 0, -nrm, nrm)
        vis = visibility_raytraced(g.scene, si_r, nrm, u,
                                   None if s.ao_radius < 0 else s.ao_radius, act)
        return block_mean(mi.Float, vis, n)


def _screen(g):
    """``ssao`` / ``gtao``: the screen-space image of the camera view
    (plugins.integrators.screen_space, one G-buffer per render), read at
    each sample's pixel."""
    from plugins.integrators import screen_space as _ss
    s = g.settings
    with dr.suspend_grad():
        sensor = g.state.sensor if g.state.sensor is not None else g.scene.sensors()[0]
        img, _ = _ss.ao_image(g.scene, sensor, s.ao, s.ao_radius, samples=s.ao_samples,
                              slices=s.ao_slices, steps=s.ao_steps,
                              thickness=None if s.ao_thickness < 0 else s.ao_thickness,
                              plugin="deferred")
        pixel = g.state.pixel
        if pixel is None or dr.width(pixel) != dr.width(g.valid):
            raise RuntimeError("deferred: ao = '%s' needs the camera samples' pixels; render "
                               "through mi.render" % s.ao)
        return _ss.ao_at(img, pixel, sensor.film())


#: The ``ao`` methods (the settings' choices come from here, in this order).
METHODS = {"none": _none, "material": _material, "raytraced": _raytraced, "ssao": _screen,
           "gtao": _screen}


def occlusion(g):
    """A in [0, 1] of each pixel's shading point by the ``ao`` method."""
    return METHODS[g.settings.ao](g)


def diffuse_albedo(g, si):
    """The diffuse albedo the ambient term multiplies, per material
    (plugins.integrators.deferred.materials: pbr (1 - metallic)
    base_color, lambert rho, subsurface albedo, Phong family k_d, any other
    BSDF its eval_diffuse_reflectance)."""
    kd = dr.zeros(mi.Spectrum, dr.width(g.valid))
    for key, i, ad in g.materials.adapters():
        m = g.valid & (g.materials.mid == i)
        kd = dr.select(m, ad.diffuse_albedo(g, si, m), kd)
    return kd


def ambient(g, si, occ):
    """``ambient`` (RGB radiance) times the diffuse albedo times A: the
    seed's "Total Phong" ambient term; 0 (nothing computed) when ambient
    is 0."""
    if not any(float(a) > 0 for a in g.settings.ambient):
        return None
    return diffuse_albedo(g, si) * mi.Spectrum(g.settings.ambient) * occ

"""``deferred``: shades the first visible surface from a G-buffer, the way a
real-time renderer does, with each part of the lighting computed by a
method the user chooses; its ground truth is ``path_ref`` with max_depth 2.

What a pixel receives (camera rays stratified within the pixel, ``spp`` of
them, through the scene's sampler and film):

- the radiance emitted toward the camera by what the ray sees: an area
  light, the environment on a miss (both hidden by ``hide_emitters``, as in
  ``path_ref``), ``pbr``'s ``emissive`` (never hidden: a material);
- punctual lights (point, spot, directional, any delta emitter): exact, the
  light's own ``sample_direction`` (exact for a delta light) times the
  BSDF's ``eval``, visibility by a shadow ray (``shadows`` = raytraced) or
  none;
- area lights: by the ``area`` method (below);
- the environment: ``ibl_diffuse`` and ``ibl_specular`` (below), no
  visibility for the approximations (a real-time IBL has none; the error
  against path_ref includes it);
- ``ambient`` (RGB radiance) times the diffuse albedo: the seed's
  "Total Phong" L = ambient + diffuse + specular term.

Indirect light: none by default (``indirect_diffuse`` and
``indirect_specular`` = none: the direct terms above only).
``indirect_diffuse`` = probes adds the diffuse light of the paths with at
least one more surface bounce from irradiance probes baked by ``path_ref``
(:mod:`plugins.integrators.deferred.indirect`, Majercik et al. 2019);
``indirect_specular`` = probes adds the glossy and specular light of those
paths from one box-projected reflection probe (Lagarde & Zanuttini 2012),
``ssr`` from screen-space reflections of the frame's own colour (McGuire &
Mara 2014), falling back to the probe;
``mc`` (either term) adds it by ``path_ref``'s own estimator started at
the G-buffer hit, through the term's lobes.  Each path is counted once:
what arrives from the next surface is its radiance minus its emitter's
(tests/test_deferred_indirect.py: inside a closed emitting Lambert sphere
deferred gives L_e / (1 - rho), probes and mc).

Image-based lighting per material (identified by its attributes, the
structural options read from the instance, never by class name; the tables
name modules under shading.models (dfg, multiscatter) and shading.realtime
(ibl.*, area.*)):

=============  ==============================================  ==============================================
material       diffuse (sh / irradiance_map: E(n) from          specular (split_sum: prefiltered radiance
               ibl.sh / ibl.cubemap)                            P(r, roughness) at r = reflect(v, n))
=============  ==============================================  ==============================================
pbr            kd/pi (1 - F(mu_v)) (1 - F_avg(F0)) E(n),        P (F0 scale + bias), (scale, bias) =
               the BSDF's Fresnel-weighted diffuse integrated   dfg.dfg_scale_bias(mu_v, r_eq,
               over the hemisphere (exact for a uniform         geometry); multiscatter: P E_s(mu_v), the
               environment); multiscatter: kd/pi (1 - E_s(mu_v))  compensated albedo (multiscatter.
               E(n)                                            e_spec_ggx).  Anisotropic: the isotropic-
                                                                equivalent roughness r_eq (multiscatter.
                                                                roughness_isotropic_equivalent) in both
lambert,       rho/pi E(n) (subsurface: rho = its albedo)       none
subsurface
phong,         normalized: k_d/pi E(n); classic (f = k_d):      P(r, r_eq) k_s A(mu_v, n), A the lobe's own
blinn_phong    k_d E(n)                                         directional albedo (ibl.lobe_albedo: a
                                                                table over (mu, n) by importance sampling the
                                                                lobe), the prefiltered map read at the GGX
                                                                roughness of Walter et al. 2007, Sec. 5.2,
                                                                alpha = sqrt(2 / (n_b + 2)), n_b = n for
                                                                Blinn-Phong and 4 n for Phong (its lobe around
                                                                R is about twice as wide in angle as the
                                                                half-vector one): the lobe's shape is
                                                                approximated, its energy is not
any other      Monte Carlo of the whole BSDF with env_samples   (same)
=============  ==============================================  ==============================================

Area lights (``area``), per material:

=============  =================================================  =============================================
method         pbr / lambert / Phong family diffuse                specular
=============  =================================================  =============================================
ltc            E = pi L_e I(P), I the clamped cosine integrated     pbr: L_e I_ltc(P) (F0 scale + bias), I_ltc the
(default)      over the light's polygon clipped to the horizon     fitted LTC of the GGX lobe (area.ltc, our
               (area.polygon: exact for rectangles, disks and      own table, ``ltc_size`` nodes per axis) over
               spheres within 4e-5), times the split-sum diffuse   the polygon (Heitz et al. 2016, Eq. 2), the
               weight (pbr), rho/pi (lambert), k_d/pi (Phong)      magnitude and Fresnel the split-sum's (the DFG
                                                                   table; E_s with multiscatter).  Phong family:
                                                                   Monte Carlo (area_samples, glossy lobe only)
representative Karis 2013 / Lagarde & de Rousiers 2014 (see        the GGX lobe evaluated toward the most
_point         area.representative_point): exact form factors      representative point, energy-normalised
mc             the light's own sampling (area_samples per hit,     (same; exact in expectation)
               a shifted rank-1 lattice), the BSDF's eval: the
               same estimator as path_ref's emitter sampling
=============  =================================================  =============================================

The analytic methods take constant-radiance rectangles, disks and spheres
(one- or two-sided; a sphere is the disk of its silhouette); a textured
light, a mesh or any other shape is lit by Monte Carlo with an
``AreaFallbackWarning`` naming it (never silently), and so are BSDFs of no
known model.  Shadows of area lights: ``mc`` traces a shadow ray per
sample; ``ltc`` and ``representative_point`` multiply their unshadowed
result by the fraction of area_samples shadow rays that reach the light
(``shadows`` = raytraced) or by nothing (``none``: the analytic methods
alone, what their error maps measure).  With ``shadows`` = none ``mc`` has
no shadow rays either, so the methods compare like for like.

Shadows (``shadows``): ``raytraced`` casts a shadow ray per punctual
light and, for area lights, per Monte Carlo sample (the analytic methods
take the fraction of area_samples rays that reach the light); the real-time
techniques of plugins.integrators.shadows replace the ray per light:
``shadow_map`` (nearest texel), ``pcf`` (pcf_kernel^2 bilinear taps),
``pcss`` (Fernando 2005: blocker search, penumbra from the light's size;
hard on punctual lights), ``volume`` (silhouette extrusion of closed
meshes with depth-fail counting, Everitt & Kilgard 2002; other shapes by
ray tracing with a warning).  Maps and volumes are built once per scene and
light at each render, timed as precompute (``last_precompute_s``), as a
real-time renderer re-renders them every frame; area lights' maps are
rendered from their centre.  ``contact_shadows`` multiplies a screen-space
march toward each light over the camera's depth buffer (built per render).

Shading frequency (``shading``, the seed's "Shading Frequencies"): all of
the lighting above (punctual, area, environment, ambient) is evaluated
per pixel at the hit (``phong``: interpolated normals, what path_ref
does), once per triangle at its centroid with the face normal and given
to the whole face (``flat``), or at the triangle's three vertices with
their vertex normals and interpolated with the hit's barycentric
coordinates (``gouraud``); each point is seen along its own view
direction; emission stays per pixel.  The frequencies are simulated per
pixel (a vertex is lit once for every pixel that needs it), so their
images are a real-time renderer's, their cost is not.  Shapes without
vertices (Mitsuba's sphere, disk) are shaded per pixel with a
``ShadingFrequencyWarning`` naming them; ``scenes.icosphere`` is a
tessellated sphere.

Ambient occlusion (``ao``) multiplies the approximated environment terms
(sh, irradiance_map, split_sum: they have no visibility of their own) and
the ambient term, never punctual or area lights and never the Monte Carlo
environment (which traces its own shadow rays): ``material`` reads pbr's
``ao`` texture (1 on other materials), ``raytraced`` is the cosine-weighted
unoccluded fraction within ``ao_radius`` by ``ao_samples`` rays per pixel,
``ssao`` / ``gtao`` the screen-space images of the ambient_occlusion
integrator (Bavoil & Sainz 2008 style; Jimenez et al. 2016), computed from
one G-buffer of the camera per render.  It is computed once per pixel at
the pixel's hit (also under flat / gouraud shading), detached.

``mc`` computes that part (the BSDF restricted to its diffuse or glossy
lobes through the BSDFContext, or the whole BSDF when both parts are mc) by
Monte Carlo with ``env_samples`` samples per hit: emitter sampling and BSDF
sampling combined by the power heuristic, visibility ray-traced: with both
parts mc it is path_ref's direct lighting of the environment (the same
integral and estimators, other random numbers).  ``none`` switches a part
off (for every material).  Monte Carlo samples of a hit are a randomly
shifted rank-1 lattice (one shift per hit from the sampler): each sample is
uniformly distributed, so the estimate is unbiased, and the set is
stratified.

Environment precomputation (SH projection, irradiance map, prefiltered map)
depends only on the environment's parameter values and the settings; it is
cached between renders and timed apart: ``last_precompute_s`` (0 on a cache
hit), ``last_frame_s`` (the render without precompute), ``timings()``.

Differentiable (through ``mi.render``, ``dr.backward``/``dr.forward``): the
image is recomputed attached in the AD passes; material parameters (read
with ``eval_attribute_1/3`` and the BSDF's ``eval``), punctual light
parameters (intensity, position, direction through ``sample_direction``),
area and environment radiance where Monte Carlo or direct emission reads
it.  Precomputed environment data are detached (environment parameters get
no gradient through sh / irradiance_map / split_sum).  Detached sampling,
no geometry gradients (as path_ref).

Parameters
----------
(generated from plugins.integrators.deferred.settings.OPTIONS)

{parameters}

Subsurface scattering (``sss``, issue 14).  The ``subsurface`` material
(plugins/bsdfs/subsurface.py, identified by its attributes sss_sigma_t and
albedo: model key ('subsurface',)) is a medium behind a dielectric
boundary; its own eval/sample are the boundary, so deferred shades it as a
Lambert surface of its ``albedo`` through the Lambert code paths of every
light type (punctual, area ltc / representative_point / mc, environment
sh / irradiance_map / mc, ambient; the Monte Carlo paths use a Lambert
eval, pdf and cosine sampling on its lanes); it has no specular term.
``none``: that Lambert surface.  ``preintegrated`` (Penner & Borshukov
2011, "Pre-Integrated Skin Shading", Eq. 1): for punctual lights max(0,
N.L) is replaced by shading.realtime.screen_space.sss_screen.preintegrated_diffuse(N.L, k, mfp,
albedo), the table of the profile integrated around a ring of curvature k,
k = (|dn/du| / |dp/du| + |dn/dv| / |dp/dv|) / 2 from the G-buffer
(:func:`curvature_gbuffer`: 1/r on a sphere, 0 on flat faces), per pixel at
its hit; lanes lit past the terminator (N.L <= 0) get no shadow ray, map
or contact test (the surface itself would occlude them); area lights, the
environment and ambient are shaded as ``none``.  ``screen_space``
(Jimenez, Zsolnai, Jarabo, Freude, Auzinger, Wu, von der Pahlen, Wimmer &
Gutierrez 2015, "Separable Subsurface Scattering"): the subsurface lanes'
diffuse radiance at albedo 1 (every light type) is averaged into a
per-pixel image, blurred by shading.realtime.screen_space.sss_screen.blur_diffuse (the separable
projected-Burley kernel, its width from the mfp, the depth of a
pixel-centre G-buffer and the sensor's projection, following the surface;
perspective and orthographic sensors), gathered back per lane and
multiplied by the albedo (the specular, none here, is never blurred).
Budget knobs (the bench's): ``sss_taps``, the kernel's taps per pass
(shading.realtime.screen_space.sss_screen.kernel_burley_1d: the same 16 d reach, coarser cells
with fewer taps; the default 0 picks the count per image with
shading.realtime.screen_space.sss_screen.auto_taps so that taps are at most 2 pixels apart
within 10 d: 17 on narrow kernels, up to 255 on wide ones, where a fixed
17 leaves gaps of 10-20 pixels and the blur bands near shadow edges),
and ``sss_lut_size`` N, the pre-integrated table
resampled bilinearly to N x (2 N + 1) nodes (shading.realtime.screen_space.sss_screen.
preintegrated_lut; the defaults are the committed kernel and table).
Measured against path_ref's random walk on a sphere of radius 2-7 mfp
under a directional light (tests/test_deferred_sss.py): the light's shape
(images scaled to the walk's sum) is off by rel. L1 0.30 (none), 0.19
(preintegrated), 0.24 (screen_space); unscaled the images are ~3.2x the
walk's, which loses light at its rough ior-1.4 boundary.  Behind an index-matched
boundary (ior 1, where the material's albedo is defined;
tests/test_sss_spheres.py) the light is right within 1 % on a sphere of
32 mfp and 5 % at 8 (none, screen_space, preintegrated alike), 1.1x at 2
and 2.0-2.3x at 0.5 mfp (light the walk loses through the far side); the
shape errors there: none 0.56 / 0.37 / 0.17 / 0.08 at R/mfp 0.5 / 2 / 8
/ 32, screen_space 0.45 / 0.27 / 0.14 / 0.08, preintegrated 0.25 / 0.16
/ 0.12 / 0.07.

Where each part lives (plugins/integrators/deferred/): ``settings`` (the
parameter table), ``gbuffer`` (the record the parts read), ``materials``
(one adapter per material model), ``punctual``, ``area``, ``environment``,
``occlusion`` (AO and ambient), ``visibility`` (the ``shadows`` techniques
of plugins.integrators.shadows and contact shadows), ``subsurface``,
``frequency``; this module is the flow: G-buffer -> emission -> AO ->
lighting at the shading frequency -> the subsurface pass.  Adding a method
of a part is one class (or function) in its module and one line of that
module's registry (``METHODS``, ``DIFFUSE``, ``SPECULAR``); the settings'
choices come from the registries.

References: Karis 2013, "Real Shading in Unreal Engine 4" (split sum,
representative point); Heitz, Dupuy, Hill & Neubelt 2016, "Real-Time
Polygonal-Light Shading with Linearly Transformed Cosines"; Lagarde & de
Rousiers 2014, "Moving Frostbite to PBR";
Ramamoorthi & Hanrahan 2001 (SH irradiance); Křivánek & Colbert 2008
(filtered importance sampling, in shading.realtime.ibl.cubemap); Walter et al. 2007,
"Microfacet Models for Refraction through Rough Surfaces", Sec. 5.2 (Phong
exponent -> GGX alpha); Veach 1997, Eq. 9.13 (power heuristic); Kulla &
Conty 2017 (compensated albedo E_s); Penner & Borshukov 2011 and Jimenez
et al. 2015 (``sss``, above).
"""
from __future__ import annotations

import math
import time

import drjit as dr
import mitsuba as mi

from mitsuba.ad.integrators.common import ADIntegrator
from plugins.integrators._common import check_no_geometry_gradients, scene_has_emissive_bsdf
from plugins.integrators.deferred import area as _area
from plugins.integrators.deferred import environment as _environment
from plugins.integrators.deferred import frequency as _frequency
from plugins.integrators.deferred import indirect as _indirect
from plugins.integrators.deferred import occlusion as _occlusion
from plugins.integrators.deferred import punctual as _punctual
from plugins.integrators.deferred import subsurface as _subsurface
from plugins.integrators.deferred.gbuffer import GBuffer, RenderState
from plugins.integrators.deferred.materials import (MODEL_OTHER, MODEL_SUBSURFACE, Materials,
                                                    SceneMaterials)
from plugins.integrators.deferred.settings import PLUGIN, DeferredSettings, docstring_table
from plugins.integrators.deferred.subsurface import curvature_gbuffer
from plugins.integrators.deferred.visibility import LightVisibility
from shading.estimators import finite

__doc__ = __doc__.replace("{parameters}", docstring_table())

#: Surfaces a camera ray passes through at most in a ``mask``'s stochastic
#: transparency (beyond, the last surface is shaded as opaque): foliage
#: cards and hair rarely stack deeper in one pixel.
MASK_LAYERS = 8


def _emitters_by_kind(scene, state=None):
    """(punctual emitters as (index in scene.emitters(), emitter), area
    emitters): the render state's when it has them, else found now."""
    if state is not None and state.punctual is not None:
        return state.punctual, state.area
    punctual, area = [], []
    for i, e in enumerate(scene.emitters()):
        if _punctual.is_punctual(e):
            punctual.append((i, e))
        elif not e.is_environment():
            area.append(e)
    return punctual, area


class DeferredIntegrator(ADIntegrator):
    __doc__ = __doc__

    def __init__(self, props):
        self.s = DeferredSettings.from_props(props)
        self._state = None              # the RenderState of the current render
        self._materials = None          # the SceneMaterials of the last scene rendered
        self._warned = set()            # (emitter, reason) pairs of AreaFallbackWarning
        self._warned_shapes = set()     # shapes of ShadingFrequencyWarning
        # Skip ADIntegrator.__init__ (max_depth/rr_depth mean nothing here);
        # the C++ base reads 'hide_emitters'.
        mi.CppADIntegrator.__init__(self, props)
        self._cache_key = None
        self._cache_fingerprint = None
        self._indirect, self._indirect_key = None, None
        self._reflection, self._reflection_key = None, None
        self._cache = {}
        self.last_precompute_s = 0.0
        self.last_precompute_cached = False
        self.last_frame_s = 0.0
        self.last_bake_source = None

    def to_string(self):
        return self.s.to_string()

    def aov_names(self):
        return []

    def timings(self) -> dict:
        """Seconds of the last render: 'precompute' (0 when the cache
        served it; 'cached' says so) and 'frame' (the render without it);
        'probes': where the irradiance probes came from ('baked', 'disk':
        the user cache, 'memory': this integrator's; None without probes)."""
        return {"precompute": self.last_precompute_s, "frame": self.last_frame_s,
                "cached": self.last_precompute_cached, "probes": self.last_bake_source}

    # ------------------------------------------------------------ precompute
    def _scene_materials(self, scene) -> SceneMaterials:
        """The scene's materials, found again only when its BSDFs change."""
        if self._materials is None or not self._materials.matches(scene):
            self._materials = SceneMaterials(scene, self._warned)
        return self._materials

    def _render_state(self, scene):
        if self._state is None:         # called through a wrapper (aov) without render()
            mats = self._scene_materials(scene)
            self._state = RenderState(visibility=LightVisibility(self.s, scene),
                                      surfaces=mats.surfaces, models=mats.models)
        return self._state

    def precompute(self, scene) -> float:
        """Compute (or take from the cache) what depends only on the scene,
        not the camera: SH irradiance coefficients, irradiance map,
        prefiltered map of the environment, and the shadow maps / volumes
        of ``shadows``.  Returns the seconds spent (0 on cache hits)."""
        t_env = self._precompute_environment(scene)
        t_sh = self._render_state(scene).visibility.precompute(scene)
        t_ind = self._precompute_indirect(scene)
        self.last_precompute_s = t_env + t_sh + t_ind
        self.last_precompute_cached = self.last_precompute_s == 0.0
        return self.last_precompute_s

    def _release(self):
        """Forget what holds the scene (shadow maps and volumes keep their
        scene; held by the integrator, which the scene holds, they would
        form a cycle through C++ that Python's collector cannot free, and
        the leaked scene's emitters stayed registered: Mitsuba's particle
        tracer on a later scene then dispatched to one of them).  Maps are
        therefore rebuilt at each render, as a real-time renderer re-renders
        its shadow maps every frame; the build is timed as precompute."""
        self._state = None

    def _precompute_indirect(self, scene) -> float:
        """Bake the probes of ``indirect_diffuse`` (once per scene and
        settings: the scene is keyed by its identity and bounds, never
        held, see :meth:`_release`)."""
        bb = scene.bbox()
        scene_key = (id(scene), tuple(bb.min), tuple(bb.max), len(scene.shapes()),
                     len(scene.emitters()))
        seconds, sources = 0.0, []
        for attr, method, bake in (
                ("_indirect", _indirect.METHODS[self.s.indirect_diffuse], _indirect.bake),
                ("_reflection", _indirect.SPECULAR[self.s.indirect_specular],
                 _indirect.bake_reflection)):
            if not method.bakes(self.s):
                setattr(self, attr, None)
                setattr(self, attr + "_key", None)
                continue
            key = scene_key + (method.key(self.s),)
            if key == getattr(self, attr + "_key"):
                sources.append("memory")
                continue
            value, t, source = bake(scene, self.s)
            setattr(self, attr, value)
            setattr(self, attr + "_key", key)
            seconds += t
            sources.append(source)
        # where the probes came from: the least cached of them
        order = ("baked", "disk", "memory")
        self.last_bake_source = min(sources, key=order.index) if sources else None
        return seconds

    def _precompute_environment(self, scene) -> float:
        env = scene.environment()
        settings = _environment.settings_key(self.s)
        if env is None or not settings:
            self._cache, self._cache_key, self._cache_fingerprint = {}, None, None
            return 0.0
        # The fingerprint (which variables the parameters are) spares reading
        # the texels every frame; the digest (their bytes) recognises equal
        # values in new variables.
        fingerprint = (_environment.Fingerprint(env), settings)
        if fingerprint == self._cache_fingerprint:
            return 0.0
        key = (_environment.digest(env), settings)
        self._cache_fingerprint = fingerprint
        if key == self._cache_key:
            return 0.0
        t0 = time.perf_counter()
        self._cache, self._cache_key = _environment.precompute(self.s, env), key
        return time.perf_counter() - t0

    # ------------------------------------------------------------ rendering
    def _use_sensor(self, scene, sensor):
        """The render's state: the sensor, whether it is orthographic (the
        view direction of a vertex under flat / gouraud shading is then the
        ray's), the lights' visibility (contact shadows need the sensor)."""
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        mats = self._scene_materials(scene)
        punctual, area = _emitters_by_kind(scene)
        self._state = RenderState(sensor=sensor,
                                  orthographic=str(sensor).startswith("OrthographicCamera"),
                                  visibility=LightVisibility(self.s, scene, sensor),
                                  surfaces=mats.surfaces, models=mats.models,
                                  clusters=self._clusters(scene, sensor, punctual),
                                  punctual=punctual, area=area)
        #: the last render's light clusters (None: not culled)
        self.last_clusters = self._state.clusters

    def _clusters(self, scene, sensor, punctual):
        """The punctual lights' clusters for this camera
        (plugins.integrators.deferred.clustered), or None: culling off, no
        light with a finite radius, a shadow technique or contact shadows
        (they are per light object, outside the clusters' loop), or a
        sensor the screen-space camera does not model."""
        from plugins.integrators.deferred import clustered as _clustered
        from plugins.integrators import screen_space as _ss
        s = self.s
        if s.light_culling != "clustered" or s.shadows not in ("raytraced", "none") \
                or s.contact_shadows or not punctual:
            return None
        try:
            cam = _ss.camera_from_sensor(sensor, PLUGIN)
        except ValueError:
            return None
        if getattr(self, "_light_table", None) is None:
            self._light_table = _clustered.TableCache()
        return _clustered.build(scene, cam, s.cluster_tile, s.cluster_slices, self._light_table,
                                punctual)

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        t0 = time.perf_counter()
        try:
            img = super().render(scene, sensor, seed, spp, develop, evaluate)
            dr.eval(img)
            dr.sync_thread()
        finally:
            self._release()
        self.last_frame_s = time.perf_counter() - t0
        return img

    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        try:
            return super().render_forward(scene, params, sensor, seed, spp)
        finally:
            self._release()

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        self._use_sensor(scene, sensor)
        self.precompute(scene)
        try:
            return super().render_backward(scene, params, grad_in, sensor, seed, spp)
        finally:
            self._release()

    def sample_rays(self, scene, sensor, sampler):
        """ADIntegrator.sample_rays with the pixel offsets stratified: the
        spp samples of a pixel fill an nx x ny grid of cells (nx ny = spp,
        ny the largest divisor <= sqrt(spp)), each jittered by the
        sampler's 2-D sample; at spp = 1 this is exactly the base class's
        ray (the same sampler draw)."""
        film = sensor.film()
        film_size = film.crop_size()
        rfilter = film.rfilter()
        border_size = rfilter.border_size()
        if film.sample_border():
            film_size += 2 * border_size
        spp = sampler.sample_count()
        ny = max(d for d in range(1, int(math.isqrt(spp)) + 1) if spp % d == 0)
        nx = spp // ny

        idx_sample = dr.arange(mi.UInt32, dr.prod(film_size) * spp)
        idx = idx_sample // dr.opaque(mi.UInt32, spp) if spp > 1 else idx_sample
        k = idx_sample - idx * spp                      # sample index within the pixel
        pos = mi.Vector2i()
        pos.y = idx // film_size[0]
        pos.x = dr.fma(mi.UInt32(mi.Int32(-film_size[0])), pos.y, idx)
        if film.sample_border():
            pos -= border_size
        pos += mi.Vector2i(film.crop_offset())

        jitter = sampler.next_2d()
        if spp > 1:
            cell = mi.Vector2f(mi.Float(k % nx), mi.Float(k // nx))
            jitter = (cell + jitter) * mi.ScalarVector2f(1.0 / nx, 1.0 / ny)
        pos_f = mi.Vector2f(pos) + jitter

        scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
        offset = -mi.ScalarVector2f(film.crop_offset()) * scale
        pos_adjusted = dr.fma(pos_f, scale, offset)

        aperture_sample = mi.Vector2f(0.0)
        if sensor.needs_aperture_sample():
            aperture_sample = sampler.next_2d()
        time_ = sensor.shutter_open()
        if sensor.shutter_open_time() > 0:
            time_ += sampler.next_1d() * sensor.shutter_open_time()
        wavelength_sample = 0
        if mi.is_spectral:
            wavelength_sample = sampler.next_1d()
        with dr.resume_grad():
            ray, weight = sensor.sample_ray_differential(
                time=time_, sample1=wavelength_sample, sample2=pos_adjusted,
                sample3=aperture_sample)
        splatting_pos = mi.Vector2f(pos) if rfilter.is_box_filter() else pos_f
        # the lanes' pixels, for the screen-space passes (AO, subsurface)
        self._render_state(scene).pixel = mi.Vector2f(pos)
        return ray, weight, splatting_pos

    # ------------------------------------------------------------ shading
    def _first_hit(self, scene, ray, active, sampler, surfaces):
        """The surface the camera ray sees (behind area emitters when they
        are hidden, through the lanes a ``mask`` lets pass), as path_ref
        finds it."""
        pi = self._first_preliminary(scene, ray, active)
        flags = self._hit_flags()
        si = pi.compute_surface_interaction(ray, ray_flags=flags)
        if surfaces.has_mask:
            si, pi = self._through_masks(scene, ray, si, pi, active, sampler, surfaces, flags)
        return si, pi

    def _first_preliminary(self, scene, ray, active):
        """The camera ray's preliminary hit, behind area emitters when they
        are hidden."""
        pi = scene.ray_intersect_preliminary(ray, coherent=True, active=active)
        if self.s.hide_emitters:
            skip = active & pi.is_valid() & (pi.shape.emitter() != None)  # noqa: E711
            si_skip = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal, skip)
            pi_behind = self.skip_area_emitters(scene, si_skip.spawn_ray(ray.d), True, skip)
            pi[skip] = pi_behind
        return pi

    def _hit_flags(self):
        flags = mi.RayFlags.All
        if self.s.sss == "preintegrated":
            flags = flags | mi.RayFlags.dNSdUV          # the curvature's dn/du, dn/dv
        return flags

    def _through_masks(self, scene, ray, si, pi, active, sampler, surfaces, flags):
        """Stochastic transparency: a lane whose hit has opacity alpha
        passes through it with probability 1 - alpha (Mitsuba's ``mask``
        as path_ref samples it), up to MASK_LAYERS surfaces deep."""
        pending = mi.Bool(active)       # lanes whose current hit is yet to be tested
        for _ in range(MASK_LAYERS):
            valid = pending & si.is_valid()
            alpha = surfaces.opacity(si, si.bsdf(ray), valid)
            through = valid & (sampler.next_1d(valid) >= alpha)
            pending = through
            if not dr.any(through):
                break
            ray_k = si.spawn_ray(ray.d)
            pi_k = scene.ray_intersect_preliminary(ray_k, coherent=True, active=through)
            si_k = pi_k.compute_surface_interaction(ray_k, ray_flags=flags)
            si = dr.select(through, si_k, si)
            pi = dr.select(through, pi_k, pi)
        return si, pi

    def sample(self, mode, scene, sampler, ray, δL=None, state_in=None, active=True, **kwargs):
        """Shade one camera ray per lane; see ADIntegrator.sample.  Every
        mode computes the radiance; the differential modes compute it
        attached (the base class splats it and propagates the film's
        gradient), with detached sampling."""
        ad = mode != dr.ADMode.Primal
        if self._cache_key is None and _environment.settings_key(self.s) \
                and scene.environment() is not None:
            self.precompute(scene)      # called through a wrapper (aov) without render()
        ray = mi.Ray3f(dr.detach(ray))
        active = mi.Bool(active)
        with dr.resume_grad(when=ad):
            L, valid = self._shade(scene, sampler, ray, active, ad)
        return L, valid, [], L

    def _shade(self, scene, sampler, ray, active, ad):
        """G-buffer -> emission -> AO -> lighting at the shading frequency
        -> the subsurface pass."""
        state = self._render_state(scene)
        if not ad and self._per_pixel(scene, state):
            return self._shade_branched(scene, sampler, ray, active, state)
        si, pi = self._first_hit(scene, ray, active, sampler, state.surfaces)
        return self._shade_hits(scene, sampler, ray, active, ad, state, si, pi, nested=not ad)

    def _per_pixel(self, scene, state) -> bool:
        """Whether each lane's shading reads nothing but its own hit, so
        that it can run inside one conditional: no screen-space pass
        (SSAO / GTAO, screen-space subsurface, SSR), no mask (its layers
        are peeled while any lane passes), and none of the estimators that
        widen the wavefront with n copies of each hit
        (GBuffer.replicated: ray-traced AO, area lights' samples and
        stochastic shadows, the environment's Monte Carlo parts, which
        also light the BSDFs no real-time model covers)."""
        s = self.s
        if s.ao in ("ssao", "gtao", "raytraced") or s.sss == "screen_space" \
                or _indirect.SPECULAR[s.indirect_specular].screen_space \
                or (state.surfaces and state.surfaces.has_mask):
            return False
        if _emitters_by_kind(scene, state)[1]:
            return False
        if scene.environment() is not None and (
                _environment.DIFFUSE[s.ibl_diffuse].monte_carlo
                or _environment.SPECULAR[s.ibl_specular].monte_carlo
                or MODEL_OTHER in state.models):
            return False
        return True

    def _shade_branched(self, scene, sampler, ray, active, state):
        """Primal frames shaded per pixel: every hit's shading (its
        interaction, wrappers, emission, lighting) in one symbolic
        conditional on the lanes with a surface, so that Dr.Jit's LLVM
        backend skips the SIMD packets of background (most of an asset's
        frame) instead of computing them masked; the background lanes
        evaluate the environment's emission alone.  The same values as
        the plain form (nothing inside evaluates eagerly)."""
        pi = self._first_preliminary(scene, ray, active)
        hit = active & pi.is_valid()
        flags = self._hit_flags()

        def surface(sampler, pi):
            si = pi.compute_surface_interaction(ray, ray_flags=flags)
            L, _ = self._shade_hits(scene, sampler, ray, hit, False, state, si, pi,
                                    nested=False)
            return sampler, L

        def background(sampler, pi):
            si = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal)
            return sampler, self._camera_emission(scene, si, active)

        _, L = dr.if_stmt((sampler, pi), hit, surface, background, mode="symbolic",
                          label="deferred surfaces")
        return L, hit

    def _camera_emission(self, scene, si, active):
        """The emitters' radiance toward the camera (0 for a hidden
        environment; hidden area emitters were skipped).  Without area
        emitters only the environment can be seen: it is evaluated alone,
        not through a call over every emitter (each of a thousand lights'
        code traced every frame)."""
        show = mi.Bool(active)
        if self.s.hide_emitters:
            show &= si.is_valid()
        if not _emitters_by_kind(scene, self._state)[1]:
            env = scene.environment()
            if env is None:
                return dr.zeros(mi.Spectrum, dr.width(show))
            miss = show & ~si.is_valid()
            return mi.Spectrum(finite(dr.select(miss, env.eval(si, miss), 0.0)))
        return mi.Spectrum(finite(si.emitter(scene).eval(si, show)))

    def _shade_hits(self, scene, sampler, ray, active, ad, state, si, pi, nested):
        """The radiance toward the camera of the hits ``si`` / ``pi``;
        ``nested``: the parts run in symbolic conditionals of their own on
        their lanes (primal frames not shaded per pixel)."""
        s = self.s
        valid = active & si.is_valid()
        bsdf = si.bsdf(ray)
        resolved = None
        if state.surfaces:              # normal maps, two-sided, masks: the material inside
            resolved = state.surfaces.resolve(si, bsdf, valid, symbolic=nested)
            si, bsdf = resolved.si, resolved.bsdf
        env_cache = self._cache
        env = scene.environment()
        if ad and env_cache and env is not None and _environment.needs_gradients(env):
            env_cache = _environment.attached(env_cache, s, env)   # the texels' gradients
        g = GBuffer(scene=scene, sampler=sampler, settings=s, state=state,
                    ray=ray, pi=pi, si=si, bsdf=bsdf, valid=valid,
                    materials=Materials(scene, bsdf, state.models), ad=ad,
                    env_cache=env_cache,
                    indirect=self._indirect, reflection=self._reflection,
                    warned=self._warned, resolved=resolved, nested=nested,
                    per_pixel=not nested and not ad)

        # ---------------------- Emission toward the camera ----------------------
        Le = self._camera_emission(scene, si, active)
        L = dr.zeros(mi.Spectrum, dr.width(valid))     # all but the emitters' emission
        if scene_has_emissive_bsdf(scene):
            front = valid & (mi.Frame3f.cos_theta(si.wi) > 0)

            def emission(si, bsdf):
                return finite(dr.select(front, mi.Spectrum(
                    bsdf.eval_attribute_3("emissive", si, front)), 0.0))
            if nested:          # the emissive texture read on the front lanes only
                L += dr.if_stmt((si, bsdf), front, emission,
                                lambda si, bsdf: dr.zeros(mi.Spectrum, dr.width(valid)),
                                mode="symbolic", label="deferred emission")
            else:
                L += emission(si, bsdf)

        # ------------------- Lighting, at the shading frequency -----------------
        occ = _occlusion.occlusion(g)
        has_sub = g.materials.has(MODEL_SUBSURFACE)
        if s.sss == "preintegrated" and has_sub:
            g.curvature = dr.detach(curvature_gbuffer(si))   # per pixel, at the pixel's hit
        screen_sss = s.sss == "screen_space" and has_sub
        points = _frequency.points(g, self._warned_shapes)
        if points[0][1] is None:                        # phong: the hit itself
            lit = self._lighting(g, si, occ)
            L += _subsurface.screen_space(g, lit) if screen_sss else lit
        else:
            lit = dr.zeros(mi.Spectrum, dr.width(valid))
            for si_k, weight in points:
                c = weight * self._lighting(g, si_k, occ)
                if screen_sss:
                    lit += c                # blurred together, then added
                else:
                    L += c
            if screen_sss:
                L += _subsurface.screen_space(g, lit)

        # ------------- Screen-space reflections of the frame's colour -----------
        if _indirect.SPECULAR[s.indirect_specular].screen_space:
            L += _indirect.shade_ssr(g, L)
        return Le + L, valid

    def _lighting(self, g, si, occ):
        """The light the shading point ``si`` reflects toward si.wi:
        punctual lights, area lights, the environment, ambient (no
        emission); ``occ`` (the ambient occlusion) multiplies the
        approximated environment and the ambient term."""
        s = self.s
        scene = g.scene
        env = scene.environment()
        punctual, area = _emitters_by_kind(scene, g.state)
        sub = _subsurface.SubsurfacePoint(g, si)
        L = _punctual.shade(g, si, punctual, sub)
        if area:
            L += _area.shade(g, si, area)
        if env is not None and not (s.ibl_diffuse == "none" and s.ibl_specular == "none"):
            L += _environment.shade(g, si, env, occ)
        if g.indirect is not None:
            L += _indirect.shade(g, si, g.indirect)
        if g.reflection is not None and not _indirect.SPECULAR[s.indirect_specular].screen_space:
            L += _indirect.shade_reflection(g, si, g.reflection)
        if _indirect.mc_lobes(s):
            L += _indirect.shade_mc(g, si)
        amb = _occlusion.ambient(g, si, occ)
        if amb is not None:
            L += amb
        return L

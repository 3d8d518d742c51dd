"""``path_ref``: the project's reference path tracer, differentiable by path
replay backpropagation.

Unidirectional path tracing with next-event estimation (emitter sampling),
both strategies combined by multiple importance sampling with the power
heuristic, Russian roulette after ``rr_depth`` bounces, and a sampling loop
that Dr.Jit records symbolically, so that a whole render is one megakernel.

References
----------
- Veach 1997, "Robust Monte Carlo Methods for Light Transport Simulation",
  Ch. 9 (multiple importance sampling, power heuristic with beta = 2, Eq. 9.13).
- Vicini, Speierer, Jakob 2021, "Path Replay Backpropagation: Differentiating
  Light Paths using Constant Memory and Linear Time", Sec. 4 (Alg. 2: replay
  of the primal path, with the remaining radiance L carried along the path
  and the detached sample weights).
- Zeltner, Speierer, Georgiev, Jakob 2021, "Monte Carlo Estimators for
  Differential Light Transport", Sec. 4 (detached sampling: sample
  directions carry no derivative, the integrand is re-evaluated attached).

Contract
--------
The class builds on Mitsuba's ``mitsuba.ad.integrators.common.RBIntegrator``,
which seeds the sampler, generates camera rays and calls :meth:`sample` once
in primal mode and, for ``mi.render(..., params)`` / ``dr.backward`` /
``dr.forward``, a second time in forward or backward mode with the same
sampler state: the second call replays the same path and differentiates
each vertex's local contribution (emission, emitter sampling, and the
remaining radiance through the BSDF value), so that memory does not grow
with path length.

Gradients are those of detached sampling: BSDF, texture and emitter
parameters (reflectance, roughness, radiance, intensity) and the position
and direction of delta lights are differentiated; the shading point does not
move (no geometry or shape gradients, no visibility discontinuities: use a
projective integrator for those), and the sampled directions of delta BSDFs
carry no derivative (the IOR of a glass cannot be optimised).

Subsurface media (the ``subsurface`` BSDF, issue 14): where a path refracts
into such a shape it performs a volumetric random walk (hero-channel free
flights with spectral MIS over the walk, Henyey-Greenstein phase function,
the boundary BSDF on every hit from inside), then continues outside.
Scattering events do not count toward ``max_depth``; inside, Russian
roulette is by throughput only (cap 1).  The medium is read at the entry
point; its ``albedo`` is differentiated (the single-scattering albedo is
re-evaluated attached at each scattering vertex), ``mfp`` is not; the
detached albedo is floored at SSS_ALBEDO_FLOOR = 1e-6 so that the gradient
at albedo exactly 0 is the derivative (not 0), at a primal bias below 1e-6
of a black medium's scattered light.  Behind an index-matched (``null``,
ior = 1) boundary every scattering vertex samples an emitter, as Mitsuba's
``volpath`` does: the shadow segment leaves the medium in a straight line
with transmittance exp(-sigma_t t_exit) per channel (the walk's spectral
MIS density of the prefix, already in the throughput, is all it is divided
by), times the HG phase value, then needs an unoccluded line outside (any
surface blocks it, another null or subsurface shape too: delta lights
behind one are missed, which volpath would attenuate instead; the first hit
from inside must be a null subsurface boundary, so an object inside the
medium blocks).  Non-delta emitters combine it with the escaping path that
finds them just past the boundary by the power heuristic, the escape's
density being the phase value times the walk's channel-averaged chance of
crossing its last segment unscattered; an escape that meets any other
surface first keeps weight 1 (emitter sampling cannot produce it).  Behind
a rough dielectric boundary light is sampled at the exit vertex through the
boundary BSDF (ordinary surface NEE, MIS with its glossy transmission); a
smooth dielectric boundary gets no delta light (as in volpath).  Measured
(64 x 64, 64 spp, unit sphere, mfp 0.3): the index-matched walk costs 2.4x
under a sky and 1.7x under a point light what it cost without (two more
rays per scattering vertex), ior 1.4 1.0x; per unit time it is 2.2x as
efficient (1 / (variance x time)) under the sky with a sun of
tests/test_subsurface.sky(), but 15x less under a constant sky, where a
grey walk without it was nearly noise-free (every escape weighs 1).  The kernel has none of this in
scenes without a subsurface shape (the image is bit-identical).
With ``method = burley`` the walk is replaced by the Christensen-Burley
normalized diffusion profile (Christensen & Burley 2015) sampled by probe
rays against the same shape (King, Kulla, Conty & Fajardo 2013, "BSSRDF
Importance Sampling": axis normal 1/2, tangents 1/4 each, channel 1/3
each, one hit of the probe chosen uniformly, weight R(r) N_hits /
sum_b P(b) q_b(x_o), :func:`burley_probe`), leaving through a cosine lobe
times Fresnel transmission normalised by 1 - F_avg, with next-event
estimation at the exit point; its ``albedo`` is differentiated through the
profile R(r; d(A), A) at the entry.  Measured against the walk on a unit
sphere (albedo (0.8, 0.6, 0.4), image means inside the disc, 4 x 512 spp):
index-matched under a sky, -4..-6 % at mfp 0.1, -13..-24 % at mfp 0.3,
-34..-50 % at mfp 1 (light through the sphere, which a profile fitted to a
half-space misses); ior 1.4 under the sky +11..+59 % at mfp 0.1 (the
profile keeps albedo A behind a Fresnel boundary, where the walk loses
light to internal reflection) and -28..-39 % at mfp 1.

Parameters
----------
============== ======= ======================= =================================
name           default allowed                 meaning
============== ======= ======================= =================================
max_depth      -1      integer >= -1           longest path, in vertices after
                                               the camera: 1 = emitters seen
                                               directly, 2 = direct lighting,
                                               ...; -1 = no limit (Russian
                                               roulette ends the path)
rr_depth       5       integer >= 1            bounce count from which Russian
                                               roulette may end a path
hide_emitters  false   boolean                 camera rays see neither the
                                               environment nor area emitters
                                               (they pass through the latter)
light_sampler  uniform uniform, power, bvh     how a vertex chooses the light
                                               it samples: Mitsuba's choice
                                               (uniform, or by the emitters'
                                               sampling_weight), by power, or
                                               by a light BVH that bounds the
                                               lights' power, position,
                                               orientation and windowed radius
                                               (plugins.integrators.
                                               light_sampler); any choice is
                                               unbiased, bvh is the one for
                                               many lights
============== ======= ======================= =================================
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

from plugins.common import check_keys, get_bool, get_choice, get_int
from plugins.integrators._common import check_no_geometry_gradients, scene_has_emissive_bsdf
from plugins.integrators.light_sampler import KINDS as LIGHT_SAMPLERS, ChoiceCache
from plugins.integrators.surfaces import Surfaces
from shading.estimators import finite, mis_weight_power, relative_grad
from mitsuba.ad.integrators.common import RBIntegrator
from plugins.bsdfs import describe as describe_material
from plugins.bsdfs.subsurface import subsurface_shapes
from shading.models import sss as sss_math

PLUGIN = "path_ref"

#: max_depth = -1 is stored as the largest 32-bit depth, so that the loop
#: condition ``depth + 1 < max_depth`` never ends a path.
INFINITE_DEPTH = 0xFFFFFFFF

#: Russian roulette never continues with probability above this, so that even
#: a path whose throughput does not fall (total internal reflection in a
#: white furnace) ends with probability >= 5 % per bounce.
RR_MAX_PROB = 0.95

#: ... except inside a subsurface medium, where the cap is 1 (roulette by
#: throughput only): a walk at albedo 1 takes hundreds of steps, and a 0.95
#: cap would weight its survivors by 0.95^-n (variance exploding with n).
#: The walk still ends: a closed, finite shape is left with probability 1.
RR_MAX_PROB_MEDIUM = 1.0

#: Floor of the *detached* single-scattering albedo (and of the Burley
#: profile's albedo) that the walk's throughput carries.  At albedo 0 every
#: scattered path would carry zero throughput, so path replay, which
#: differentiates a vertex through the radiance L that its path carries
#: (L dw / w), would return 0 where the image's derivative is dw times the
#: radiance of single-scattering paths (measured before: gradient 0 at
#: albedo 0).  With the floor the primal image of a black medium gains at
#: most 1e-6 of its scattered light (a bias far below any noise), and
#: L dw / max(w, floor) is the derivative.
SSS_ALBEDO_FLOOR = 1e-6


def _floored_relative_grad(x):
    """Like relative_grad(x), but dividing by max(detach(x), SSS_ALBEDO_FLOOR):
    the factor for a radiance L that carries the floored value."""
    xd = dr.detach(x)
    return 1.0 + (x - xd) / dr.maximum(xd, SSS_ALBEDO_FLOOR)


def _channel(spectrum, index):
    """The entry ``index`` (UInt32 in {0, 1, 2}) of an RGB spectrum."""
    return dr.select(index == 0, spectrum[0], dr.select(index == 1, spectrum[1], spectrum[2]))


def _pick_channel(u):
    """An RGB channel index (UInt32 in {0, 1, 2}) drawn uniformly by the
    uniform ``u`` in [0, 1) (clamped: in float32, u just below 1 times 3
    can round to 3)."""
    return dr.minimum(mi.UInt32(u * 3.0), 2)


def _attached_emitter_sample(scene, ref, ds, em_weight, sample_em, active):
    """The emitter sample (weight, direction) of ``ds`` drawn detached at
    ``ref`` with ``sample_em``, made attached (call under dr.resume_grad):
    area and environment emitters keep the detached sample and re-evaluate
    their radiance attached (Zeltner et al. 2021, Sec. 4); delta emitters
    are re-sampled attached (the sample is the light itself: intensity,
    position and direction are differentiated; they ignore the 2D sample).
    Returns (em_weight, d_em)."""
    smooth_em = active & ~ds.delta
    em_val = scene.eval_emitter_direction(ref, ds, smooth_em)
    inv_pdf = dr.select(ds.pdf != 0, dr.rcp(dr.select(ds.pdf != 0, ds.pdf, 1.0)), 0.0)
    w_smooth = dr.replace_grad(em_weight, em_val * inv_pdf)
    delta_em = active & ds.delta
    ds_att, w_att = ds.emitter.sample_direction(ref, sample_em, delta_em)
    w_delta = em_weight * relative_grad(w_att)
    return (dr.select(delta_em, w_delta, w_smooth),
            dr.select(delta_em, dr.replace_grad(ds.d, ds_att.d), ds.d))


def _sample_emitter(scene, choice, ref, n, u_pick, sample_em, active, ad):
    """Emitter sampling at ``ref`` (a surface of normal ``n``, or a
    scattering vertex: n = 0) without visibility, the light chosen by
    ``choice`` (plugins.integrators.light_sampler) with ``u_pick``: the
    caller casts the shadow ray only where the contribution is non-zero.
    In the differential modes (``ad``) the weight and direction are made
    attached by _attached_emitter_sample.  Returns (ds, em_weight, d_em,
    active where ds.pdf != 0)."""
    ds, em_weight = choice.sample_direction(ref, n, u_pick, sample_em, False, active)
    active = active & (ds.pdf != 0)
    d_em = ds.d
    if ad:
        with dr.resume_grad():
            em_weight, d_em = _attached_emitter_sample(scene, ref, ds, em_weight,
                                                       sample_em, active)
    return ds, em_weight, d_em, active


#: Most probe-ray intersections kept per Burley probe (King et al. 2013):
#: hits beyond this along one probe segment are not found (a shape folded
#: more than 8 times within 27 d).
PROBE_MAX_HITS = 8

#: A probe continues this fraction of r_max past each hit (Mitsuba's rays
#: have no minimum distance, so the next query would find the same hit).
PROBE_STEP = 1e-4


def _rgb(spectrum):
    return mi.Color3f(spectrum[0], spectrum[1], spectrum[2])


@dr.syntax
def burley_probe(scene, si, d_rgb, u_axis, u_channel, u_disk, u_pick, active):
    """Find the exit point of a Christensen-Burley BSSRDF at the entry
    ``si`` by a probe ray (King, Kulla, Conty & Fajardo 2013, "BSSRDF
    Importance Sampling", Sec. 3): an axis of si's shading frame (normal
    1/2, each tangent 1/4) and a channel (1/3 each) are drawn, a radius r
    from that channel's profile (shading.models.sss.burley_sample_r) and an angle
    uniformly; the probe segment through the disk point, parallel to the
    axis and inside the sphere of radius r_max around si.p, collects up to
    PROBE_MAX_HITS hits on si's own shape, one chosen uniformly (reservoir
    sampling with the single uniform ``u_pick``).

    Returns (si_o, found, n_hits): the chosen hit (a full interaction), a
    mask, and the number of hits on the chosen probe.
    """
    n, s, t = si.sh_frame.n, si.sh_frame.s, si.sh_frame.t
    pa = sss_math.PROBE_AXIS_PROB
    axis = dr.select(u_axis < pa[0], n, dr.select(u_axis < pa[0] + pa[1], s, t))
    e1 = dr.select(u_axis < pa[0], s, dr.select(u_axis < pa[0] + pa[1], t, n))
    e2 = dr.select(u_axis < pa[0], t, dr.select(u_axis < pa[0] + pa[1], n, s))
    channel = _pick_channel(u_channel)
    d_c = _channel(d_rgb, channel)
    r = sss_math.burley_sample_r(d_c, u_disk.x)
    r_max = sss_math.burley_r_max(dr.max(d_rgb))
    half = dr.safe_sqrt(r_max * r_max - r * r)
    sin_phi, cos_phi = dr.sincos(dr.two_pi * u_disk.y)
    origin = si.p + e1 * (r * cos_phi) + e2 * (r * sin_phi) + axis * half
    probe = mi.Ray3f(origin, -axis)
    probe.maxt = 2.0 * half
    active = mi.Bool(active) & (r < r_max)

    n_hits = mi.UInt32(0)
    chosen = dr.zeros(mi.PreliminaryIntersection3f)
    chosen_ray = mi.Ray3f(probe)
    u = mi.Float(u_pick)
    i = mi.UInt32(0)
    while active & (i < PROBE_MAX_HITS):
        pi = scene.ray_intersect_preliminary(probe, coherent=False, active=active)
        hit = active & pi.is_valid()
        mine = hit & (pi.shape == si.shape)
        n_hits[mine] += 1
        # reservoir of size one: the k-th hit replaces the choice with
        # probability 1/k (u rescaled to stay uniform)
        k = mi.Float(n_hits)
        take = mine & (u * k < 1.0)
        chosen[take] = pi
        chosen_ray[take] = mi.Ray3f(probe)
        u = dr.select(mine, dr.select(take, u * k, (u * k - 1.0) / dr.maximum(k - 1.0, 1.0)), u)
        # continue past this hit along the remaining segment
        step = dr.select(hit, pi.t, 0.0)
        eps = dr.maximum(PROBE_STEP * r_max, 1e-6)
        remaining = probe.maxt - step - eps
        probe = mi.Ray3f(probe(step) - axis * eps, -axis)
        probe.maxt = dr.maximum(remaining, 0.0)
        active = hit & (remaining > 0)
        i += 1
    found = n_hits > 0
    si_o = chosen.compute_surface_interaction(chosen_ray, mi.RayFlags.All, found)
    return si_o, found, n_hits


class PathRefIntegrator(RBIntegrator):
    __doc__ = __doc__

    ALLOWED = ("max_depth", "rr_depth", "hide_emitters", "light_sampler")

    def __init__(self, props):
        check_keys(PLUGIN, props, self.ALLOWED)
        max_depth = get_int(PLUGIN, props, "max_depth", -1, -1)
        rr_depth = get_int(PLUGIN, props, "rr_depth", 5, 1)
        hide = get_bool(PLUGIN, props, "hide_emitters", False)
        self.light_sampler = get_choice(PLUGIN, props, "light_sampler", "uniform",
                                        LIGHT_SAMPLERS)
        self._choices = ChoiceCache()
        # Skip ADIntegrator.__init__ (it re-reads and re-checks the depths
        # with its own messages); the C++ base reads 'hide_emitters'.
        mi.CppADIntegrator.__init__(self, props)
        self.max_depth = INFINITE_DEPTH if max_depth == -1 else max_depth
        self.rr_depth = rr_depth
        self.hide = hide
        #: Benchmarks only: a 2-element mi.UInt32 array that, when set,
        #: receives the number of [intersection, shadow] rays cast.
        self.ray_counter = None

    def to_string(self):
        depth = -1 if self.max_depth == INFINITE_DEPTH else self.max_depth
        return ("PathRefIntegrator[max_depth=%d, rr_depth=%d, hide_emitters=%s, "
                "light_sampler=%s]" % (depth, self.rr_depth, self.hide, self.light_sampler))

    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        return super().render_forward(scene, params, sensor, seed, spp)

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        check_no_geometry_gradients(PLUGIN, params)
        return super().render_backward(scene, params, grad_in, sensor, seed, spp)

    def _count(self, slot, mask):
        dr.scatter_reduce(dr.ReduceOp.Add, self.ray_counter, mi.UInt32(1),
                          mi.UInt32(slot), mask)

    @dr.syntax
    def sample(self, mode, scene, sampler, ray, δL, state_in, active, **kwargs):
        """One path per lane; see ``ADIntegrator.sample`` for the contract.

        Primal mode returns the radiance estimate L.  Forward mode returns
        dL/dθ along the tangent set on the parameters; backward mode
        accumulates δL · dL/dθ into their gradients.  The differential modes
        expect ``state_in`` = the primal L of the same path (same sampler
        state), which they consume vertex by vertex (Vicini et al. 2021,
        Alg. 2): after vertex k, L holds the radiance that reaches the camera
        through vertices > k.
        """
        primal = mode == dr.ADMode.Primal
        ad = not primal
        ctx = mi.BSDFContext()
        # Emissive materials (pbr's emissive): looked up only in scenes that
        # have one (a Python check, so other scenes' kernels do not change).
        emissive = scene_has_emissive_bsdf(scene)
        # normalmap and bumpmap hide the emissive attribute of the material
        # they wrap: read it on the material inside (plugins.integrators.surfaces)
        surfaces = Surfaces(scene) if emissive else None
        # Subsurface media (the subsurface BSDF): the random walk is added to
        # the kernel only for scenes that have one (issue 14).
        sss_shapes = subsurface_shapes(scene, PLUGIN)
        sss = len(sss_shapes) > 0
        # ... and the Burley probe only for scenes with a burley one
        burley_scene = any(describe_material(s.bsdf()).get("method") == "burley"
                           for s in sss_shapes)
        # The light choice of emitter sampling (light_sampler): one more
        # random number per vertex unless it is Mitsuba's own.
        choice = self._choices.get(scene, self.light_sampler)
        own_choice = self.light_sampler != "uniform"

        # ----------------------------- Path state -----------------------------
        ray = mi.Ray3f(dr.detach(ray))
        depth = mi.UInt32(0)                        # vertices scattered so far
        L = mi.Spectrum(0 if primal else state_in)  # radiance (primal) / remaining radiance
        δL = mi.Spectrum(δL if δL is not None else 0)
        β = mi.Spectrum(1)                          # throughput, detached
        η = mi.Float(1)                             # relative IOR along the path
        active = mi.Bool(active)

        pi = scene.ray_intersect_preliminary(ray, coherent=True, active=active)

        # Hidden emitters: camera rays pass through area emitters.
        if dr.hint(self.hide, mode="scalar"):
            skip = active & pi.is_valid() & (pi.shape.emitter() != None)  # noqa: E711
            si_skip = pi.compute_surface_interaction(ray, mi.RayFlags.Minimal, skip)
            pi_behind = self.skip_area_emitters(scene, si_skip.spawn_ray(ray.d), True, skip)
            pi[skip] = pi_behind

        valid = active & pi.is_valid()              # alpha: the camera ray hit a surface
        counting = self.ray_counter is not None
        if dr.hint(counting, mode="scalar"):
            self._count(0, active)

        # The previous vertex, for the MIS weight of BSDF-sampled emission.
        prev = dr.zeros(mi.Interaction3f)
        prev_pdf = mi.Float(1)                      # BSDF density of the last bounce
        prev_delta = mi.Bool(True)                  # ... was it a delta lobe (or the camera)?

        # Subsurface walk state: inside a medium?  Its extinction sigma_t,
        # single-scattering albedo omega (detached) and HG g, read at the
        # entry point; the entry interaction itself (replay only: omega is
        # re-evaluated attached from it at each scattering vertex).
        inside = mi.Bool(False)
        σ_t = mi.Spectrum(0)
        ω = mi.Spectrum(0)
        g_hg = mi.Float(0)
        si_entry = dr.zeros(mi.SurfaceInteraction3f)
        scatter = mi.Bool(False)
        p_walk = mi.Spectrum(1)                     # spectral MIS densities of the walk
        rr_inside = mi.Bool(False)
        φ_rr = mi.Float(1)                          # the albedo floor, hidden from roulette
        hero = mi.UInt32(0)                         # the walk's sampling channel
        # Emitter sampling at scattering vertices (index-matched boundaries
        # only): is the medium's boundary null?  The last scattering vertex
        # and its phase density, for the MIS weight of the emitter that the
        # escaping path finds just past the boundary.
        matched = mi.Bool(False)
        after_scatter = mi.Bool(False)
        it_scatter = dr.zeros(mi.Interaction3f)
        pdf_scatter = mi.Float(0)

        while dr.hint(active, max_iterations=self.max_depth,
                      label="path_ref (%s)" % mode.name):

            # ---------------- Subsurface: free flight inside a medium ------------
            # Spectral MIS over the whole walk (one-sample balance heuristic
            # over the channels, Pharr et al. 2016 Sec. 15.2.2; Wilkie et al.
            # 2014 "Hero Wavelength Spectral Sampling"): a hero channel c,
            # drawn uniformly at the entry, samples every distance of the
            # walk from sigma_t[c]; the walk's weight is f(walk) / mean_c
            # p_c(walk), p_c the density of the walk had it used channel c
            # (p_walk: those densities, rescaled to max 1 each step; only
            # their ratios matter).  A channel drawn per step with a per-step
            # mean (tried first) is unbiased too but compounds a factor up to
            # 3 per step: 7x the standard error on a red-mfp furnace.  A
            # scattering event before the boundary hides the hit (pi.t =
            # inf) from the surface code below.
            if dr.hint(sss, mode="scalar"):
                u_channel = sampler.next_1d()
                u_flight = sampler.next_1d()
                u_phase = sampler.next_2d()
                in_medium = active & inside
                t_flight = sss_math.sample_free_flight(_channel(σ_t, hero), u_flight)
                scatter = in_medium & (t_flight < pi.t) & pi.is_valid()
                t_seg = dr.select(scatter, t_flight, pi.t)
                tr = dr.exp(-σ_t * dr.select(in_medium, t_seg, 0.0))
                p_next = p_walk * dr.select(scatter, σ_t * tr, tr)
                mean_next = (p_next[0] + p_next[1] + p_next[2]) / 3.0
                mean_prev = (p_walk[0] + p_walk[1] + p_walk[2]) / 3.0
                w_flight = dr.select(scatter, ω * σ_t * tr, tr) * (mean_prev / mean_next)
                # the walk's (channel-averaged, relative) chance of crossing
                # this segment unscattered: the escape's density factor in
                # the MIS weight against emitter sampling at its start
                t_bar = dr.select(mean_prev > 0, mean_next / dr.select(mean_prev > 0, mean_prev,
                                                                       1.0), 0.0)
                β[in_medium] *= dr.select(mean_next > 0, finite(w_flight), 0.0)
                # the first scattering at a floored (black) albedo: roulette
                # sees the throughput without the floor, so that path replay
                # gets the single-scattering paths that carry dw (later ones
                # carry floor^2 and end by roulette)
                first_floor = scatter & (dr.max(ω) <= SSS_ALBEDO_FLOOR) & (φ_rr == 1.0)
                φ_rr[first_floor] = SSS_ALBEDO_FLOOR
                p_max = dr.max(p_next)
                p_walk[in_medium] = p_next / dr.select(p_max > 0, p_max, 1.0)
                # a path inside that finds no boundary (an open shape, a
                # numerical miss, a camera inside the shape) is dropped
                active &= ~(in_medium & ~pi.is_valid())
                p_scatter = ray(t_flight)
                pi.t[scatter] = dr.inf

            # ------------------------ Surface interaction ------------------------
            si = pi.compute_surface_interaction(ray, ray_flags=mi.RayFlags.All)

            # ------------------- Emission found by BSDF sampling -----------------
            # Emitter hit by the last bounce (or the camera ray): weight it
            # against the chance that emitter sampling at `prev` finds it.
            ds_hit = mi.DirectionSample3f(scene, si=si, ref=prev)
            em_pdf = choice.pdf_direction(prev, prev.n, ds_hit, ~prev_delta)
            mis_hit = dr.select(prev_delta, 1.0, mis_weight_power(prev_pdf, em_pdf))
            show = prev_pdf > 0
            if dr.hint(sss, mode="scalar"):
                show &= ~scatter                            # a medium vertex: no surface
            if dr.hint(self.hide, mode="scalar"):
                show &= ~((depth == 0) & ~si.is_valid())   # hidden environment
            with dr.resume_grad(when=ad):
                Le = finite(β * mis_hit * choice.eval_hit(ds_hit.emitter, si, show))

            # ------------------------- Continue the path? ------------------------
            active_next = (depth + 1 < self.max_depth) & si.is_valid()
            bsdf = si.bsdf(ray)

            # ----------------- Emission of the material (emissive) ----------------
            # A Mitsuba BSDF cannot emit, so the material's emission is an
            # attribute (0 for BSDFs without it), seen from its front side at
            # every hit of camera and BSDF-sampled rays, with MIS weight 1: no
            # light-sampling strategy can find it (it is not an emitter).
            if dr.hint(emissive, mode="scalar"):
                front = show & si.is_valid() & (mi.Frame3f.cos_theta(si.wi) > 0)
                with dr.resume_grad(when=ad):
                    b_e = surfaces.emitting(bsdf) if surfaces else bsdf
                    Le_mat = mi.Spectrum(b_e.eval_attribute_3("emissive", si, front))
                    Le = Le + finite(β * dr.select(front, Le_mat, 0.0))

            # -------------------------- Emitter sampling -------------------------
            # Sampled without visibility: the shadow ray is cast below only
            # where the contribution is non-zero (not for lights behind the
            # surface or outside the BSDF's support).
            active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            u_pick = sampler.next_1d() if own_choice else mi.Float(0.0)
            sample_em = sampler.next_2d()
            ds, em_weight, d_em, active_em = _sample_emitter(scene, choice, si, si.n, u_pick,
                                                             sample_em, active_em, ad)

            # ---------------- BSDF evaluation and direction sampling -------------
            sample_1 = sampler.next_1d()
            sample_2 = sampler.next_2d()
            if dr.hint(primal, mode="scalar"):
                wo_em = si.to_local(d_em)
                f_em, pdf_em, bs, bsdf_weight = bsdf.eval_pdf_sample(
                    ctx, si, wo_em, sample_1, sample_2, active_next)
            else:
                bs, bsdf_weight = bsdf.sample(ctx, si, sample_1, sample_2, active_next)
                with dr.resume_grad():
                    wo_em = si.to_local(d_em)
                    f_em, pdf_em = bsdf.eval_pdf(ctx, si, wo_em, active_em)

            # ------------------- Emitter sampling contribution -------------------
            with dr.resume_grad(when=ad):
                mis_em = dr.select(ds.delta, 1.0, mis_weight_power(ds.pdf, pdf_em))
                Lr_dir = finite(β * mis_em * f_em * em_weight)
            # One shadow ray, only where it can change the result.
            test = active_em & (dr.max(dr.detach(Lr_dir)) > 0)
            occluded = scene.ray_test(si.spawn_ray_to(ds.p), test)
            with dr.resume_grad(when=ad):
                Lr_dir = dr.select(test & ~occluded, Lr_dir, 0.0)
            if dr.hint(counting, mode="scalar"):
                self._count(1, test)

            if dr.hint(sss, mode="scalar"):
                # ------ Subsurface: emitter sampling at a scattering vertex ------
                # Only behind an index-matched (null) boundary, as Mitsuba's
                # volpath: the shadow segment leaves the medium in a straight
                # line, attenuated by exp(-sigma_t t_exit) per channel (the
                # segment is not sampled, so the walk's spectral MIS density
                # of the prefix, in beta, is all it is divided by), then must
                # be unoccluded outside.  The first hit must be a null
                # subsurface boundary seen from inside (nested shapes, or an
                # object inside the medium, block); outside, any surface
                # blocks (another null or subsurface shape too: the escaping
                # path that crosses it keeps MIS weight 1, so non-delta
                # emitters stay unbiased; delta lights behind it are missed).
                # MIS (power heuristic) against the escape, whose density is
                # the phase function times t_bar of its final segment.
                it_sc = dr.zeros(mi.Interaction3f)
                it_sc.t = mi.Float(0.0)
                it_sc.p = p_scatter
                it_sc.time = ray.time
                it_sc.wavelengths = ray.wavelengths
                nee_sc = scatter & matched & (depth + 1 < self.max_depth)
                ds_sc, em_sc, d_sc, nee_sc = _sample_emitter(scene, choice, it_sc, it_sc.n,
                                                             u_pick, sample_em, nee_sc, ad)
                ray_sc = mi.Ray3f(p_scatter, ds_sc.d, ray.time, ray.wavelengths)
                pi_sc = scene.ray_intersect_preliminary(ray_sc, coherent=False, active=nee_sc)
                si_sc = pi_sc.compute_surface_interaction(ray_sc, mi.RayFlags.Minimal,
                                                          nee_sc & pi_sc.is_valid())
                bsdf_sc = si_sc.bsdf(ray_sc)
                exits = (nee_sc & si_sc.is_valid() & (pi_sc.t < ds_sc.dist)
                         & (dr.dot(si_sc.n, ds_sc.d) > 0)
                         & mi.has_flag(bsdf_sc.flags(), mi.BSDFFlags.Null)
                         & bsdf_sc.has_attribute("sss_sigma_t", nee_sc))
                tr_sc = dr.exp(-σ_t * dr.select(exits, pi_sc.t, 0.0))
                p_tr = p_walk * tr_sc
                t_bar_sc = (p_tr[0] + p_tr[1] + p_tr[2]) / dr.maximum(
                    p_walk[0] + p_walk[1] + p_walk[2], 1e-30)
                with dr.resume_grad(when=ad):
                    ph_sc = sss_math.phase_hg(dr.dot(ray.d, d_sc), g_hg)
                    mis_sc = dr.select(ds_sc.delta, 1.0,
                                       mis_weight_power(ds_sc.pdf, dr.detach(ph_sc) * t_bar_sc))
                    Lr_sc = finite(β * tr_sc * ph_sc * mis_sc * em_sc)
                test_sc = exits & (dr.max(dr.detach(Lr_sc)) > 0)
                occluded_sc = scene.ray_test(si_sc.spawn_ray_to(ds_sc.p), test_sc)
                with dr.resume_grad(when=ad):
                    Lr_sc = dr.select(test_sc & ~occluded_sc, Lr_sc, 0.0)
                if dr.hint(counting, mode="scalar"):
                    self._count(0, nee_sc)
                    self._count(1, test_sc)
                with dr.resume_grad(when=ad):
                    Lr_dir = Lr_dir + Lr_sc

                # a scattering vertex has no surface: its bounce is the phase
                # function's (set below), not the (inactive) BSDF sample's
                bsdf_weight[scatter] = 1.0
                bs.eta[scatter] = 1.0

            # -------------------- Update the path (detached) ---------------------
            if dr.hint(primal, mode="scalar"):
                L = L + Le + Lr_dir
            else:
                L = L - dr.detach(Le) - dr.detach(Lr_dir)
            ray_next = si.spawn_ray(si.to_world(bs.wo))
            β *= finite(bsdf_weight)
            η *= bs.eta
            prev = mi.Interaction3f(si)
            prev_pdf = bs.pdf
            prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            depth[si.is_valid()] += 1

            # ------------------ Subsurface: enter, leave, scatter -----------------
            rr_max = RR_MAX_PROB
            if dr.hint(sss, mode="scalar"):
                # A transmission through a subsurface boundary enters or
                # leaves its medium; entering reads the medium at the entry.
                crossing = (active_next & bsdf.has_attribute("sss_sigma_t", active_next)
                            & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Transmission))
                entering = crossing & ~inside
                σ_t[entering] = bsdf.eval_attribute_3("sss_sigma_t", si, entering)
                ω[entering] = dr.maximum(bsdf.eval_attribute_3("sss_albedo", si, entering),
                                         SSS_ALBEDO_FLOOR)
                g_hg[entering] = bsdf.eval_attribute_1("sss_g", si, entering)
                p_walk[entering] = 1.0
                φ_rr[entering] = 1.0
                hero[entering] = _pick_channel(u_channel)
                if dr.hint(ad, mode="scalar"):
                    si_entry[entering] = si
                matched[entering] = mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
                after_scatter[entering] = False
                # leaving an index-matched medium straight after a scattering
                # vertex: the emitter this ray may find is weighted against
                # emitter sampling at that vertex (density: phase x t_bar)
                escape = crossing & inside & matched & after_scatter
                prev[escape] = it_scatter
                prev_pdf[escape] = pdf_scatter * t_bar
                prev_delta[escape] = False
                inside = dr.select(crossing, ~inside, inside)
                # A scattering vertex: the next direction from HG (the phase
                # function is its own density: weight 1).  Emission found
                # inside gets MIS weight 1 (prev_delta); only the escape
                # through a null boundary is weighted against the emitter
                # sampling above (`escape`: prev becomes this vertex).
                d_scatter, pdf_phase = sss_math.sample_hg(ray.d, g_hg, u_phase)
                ray_next[scatter] = mi.Ray3f(p_scatter, d_scatter)
                active_next |= scatter
                prev_pdf[scatter] = pdf_phase
                prev_delta |= scatter
                after_scatter |= scatter
                it_scatter[scatter] = it_sc
                pdf_scatter[scatter] = pdf_phase
                if dr.hint(burley_scene, mode="scalar"):
                    # ----------- Subsurface (burley): probe, exit, NEE -----------
                    # Christensen & Burley 2015's profile replaces the walk:
                    # S = Ft(entry) R(|x_o - x_i|) Sw(w_o), the exit point found
                    # by a probe ray (King et al. 2013), weighted by
                    # R N_hits / sum_b P(b) q_b(x_o) (one-sample MIS over axes
                    # and channels); the exit lobe Sw = (1 - F(mu_o)) / (pi
                    # (1 - F_avg)) integrates to 1 against mu_o.
                    u_axis = sampler.next_1d()
                    u_bch = sampler.next_1d()
                    u_disk = sampler.next_2d()
                    u_pick = sampler.next_1d()
                    u_exit = sampler.next_2d()
                    u_em_exit = sampler.next_2d()
                    u_pick_exit = sampler.next_1d() if own_choice else mi.Float(0.0)
                    burley = entering & (bsdf.eval_attribute_1("sss_method", si, entering) > 0.5)
                    inside[burley] = False
                    A_b = bsdf.eval_attribute_3("albedo", si, burley)
                    d_rgb = sss_math.burley_d(bsdf.eval_attribute_3("mfp", si, burley), A_b)
                    d_rgb = dr.select(burley, d_rgb, 1.0)
                    si_o, found, n_hits = burley_probe(scene, si, d_rgb, u_axis, u_bch, u_disk,
                                                       u_pick, burley)
                    ok = burley & found
                    active_next &= ~(burley & ~found)       # no exit point: the path ends
                    dp = si_o.p - si.p
                    r_b = dr.norm(dp)
                    q_b = sss_math.burley_probe_pdf(dp, si_o.sh_frame.n, si.sh_frame.n,
                                                    si.sh_frame.s, si.sh_frame.t, d_rgb)
                    q_b = q_b / dr.maximum(mi.Float(n_hits), 1.0)
                    R_b = sss_math.burley_profile(r_b, d_rgb, dr.maximum(A_b, SSS_ALBEDO_FLOOR))
                    w_sp = dr.select(ok & (q_b > 0), R_b / dr.select(q_b > 0, q_b, 1.0), 0.0)
                    # the entry refraction scaled radiance by 1/eta^2: undone
                    # where the path leaves (pbrt's SeparableBSSRDFAdapter)
                    β[ok] *= finite(mi.Spectrum(w_sp)) * dr.square(bs.eta)
                    η[ok] = η / bs.eta
                    ior_b = bsdf.eval_attribute_1("sss_ior", si, ok)
                    c_b = 1.0 - bsdf.eval_attribute_1("sss_fresnel_avg", si, ok)
                    # next-event estimation at the exit point
                    ds_o, em_o = choice.sample_direction(si_o, si_o.n, u_pick_exit, u_em_exit,
                                                         True, ok)
                    mu_l = dr.dot(si_o.sh_frame.n, ds_o.d)
                    lobe_l = dr.select(mu_l > 0, (1.0 - mi.fresnel(mu_l, ior_b)[0])
                                       / dr.maximum(c_b, 1e-6), 0.0)
                    pdf_l = dr.maximum(mu_l, 0.0) * dr.inv_pi
                    mis_l = dr.select(ds_o.delta, 1.0, mis_weight_power(ds_o.pdf, pdf_l))
                    Lr_exit = finite(dr.select(ok & (ds_o.pdf > 0),
                                               β * lobe_l * pdf_l * mis_l * em_o, 0.0))
                    if dr.hint(primal, mode="scalar"):
                        L = L + Lr_exit
                    else:
                        L = L - Lr_exit
                    # the continuation: a cosine lobe around the exit normal
                    wo_exit = mi.warp.square_to_cosine_hemisphere(u_exit)
                    mu_o = mi.Frame3f.cos_theta(wo_exit)
                    β[ok] *= finite((1.0 - mi.fresnel(mu_o, ior_b)[0]) / dr.maximum(c_b, 1e-6))
                    ray_next[ok] = si_o.spawn_ray(si_o.to_world(wo_exit))
                    prev[ok] = mi.Interaction3f(si_o)
                    prev_pdf[ok] = mu_o * dr.inv_pi
                    prev_delta[ok] = False
                rr_max = dr.select(inside, RR_MAX_PROB_MEDIUM, RR_MAX_PROB)
                # scattering events do not count as depth: roulette applies
                # inside at any depth (by throughput), so absorption ends walks
                rr_inside = inside

            # ------------------------- Russian roulette --------------------------
            # Continue with probability ~ throughput (times eta^2, which
            # cancels the radiance scaling at refractive boundaries).
            β_max = dr.max(β)
            active_next &= β_max != 0
            if dr.hint(sss, mode="scalar"):
                β_max = β_max / φ_rr
            rr_prob = dr.minimum(β_max * dr.square(η), rr_max)
            rr_active = depth >= self.rr_depth
            if dr.hint(sss, mode="scalar"):
                rr_active |= rr_inside
            β[rr_active] *= dr.rcp(dr.select(rr_prob > 0, rr_prob, 1.0))
            rr_continue = sampler.next_1d() < rr_prob
            active_next &= ~rr_active | rr_continue

            # ---------------------- Find the next vertex -------------------------
            pi_next = scene.ray_intersect_preliminary(ray_next, coherent=False,
                                                      active=active_next)
            if dr.hint(counting, mode="scalar"):
                self._count(0, active_next)

            # ------------------ Differential phase (replay only) -----------------
            if dr.hint(ad, mode="scalar"):
                with dr.resume_grad():
                    # Remaining radiance through the detached bounce direction:
                    # L * df/f (Vicini et al. 2021, Alg. 2, line "Lr").
                    f_bounce = bsdf.eval(ctx, si, bs.wo, active_next)
                    Lr_ind = L * relative_grad(f_bounce)
                    if dr.hint(sss, mode="scalar"):
                        # a scattering vertex multiplies the path by omega
                        ω_att = si_entry.bsdf().eval_attribute_3("sss_albedo", si_entry,
                                                                 scatter)
                        # (L + Lr_sc: the emitter sampled at this vertex
                        # carries this vertex's omega too)
                        Lr_ind = dr.select(scatter, (L + dr.detach(Lr_sc))
                                           * _floored_relative_grad(mi.Spectrum(ω_att)),
                                           Lr_ind)
                    if dr.hint(burley_scene, mode="scalar"):
                        # the profile R(r; d(A), A) re-evaluated attached to
                        # the albedo at the entry: its derivative over the
                        # carried R_b (albedo floored) scales everything
                        # beyond the entry (the exit's NEE included)
                        A_att = bsdf.eval_attribute_3("albedo", si, ok)
                        d_att = sss_math.burley_d(bsdf.eval_attribute_3("mfp", si, ok), A_att)
                        R_att = sss_math.burley_profile(r_b, dr.select(ok, d_att, 1.0), A_att)
                        R_att = mi.Spectrum(R_att)
                        R_carried = mi.Spectrum(dr.select(R_b > 0, R_b, 1.0))
                        grad_R = 1.0 + (R_att - dr.detach(R_att)) / R_carried
                        Lr_ind = dr.select(ok, (L + Lr_exit) * grad_R, Lr_ind)
                    Lo = Le + Lr_dir + Lr_ind
                    if dr.hint(mode == dr.ADMode.Backward, mode="scalar"):
                        dr.backward_from(δL * Lo)
                    else:
                        δL += finite(dr.forward_to(Lo))

            active = active_next
            pi = pi_next
            ray = ray_next

        return (L if primal else δL, valid, [], L)


PLUGINS = {PLUGIN: PathRefIntegrator}

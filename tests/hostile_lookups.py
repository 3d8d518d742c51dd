"""Every lookup of the math layer called with hostile inputs under Dr.Jit's
bounds checks (JitFlag.Debug), in this process:

    python tests/hostile_lookups.py [--width 8] [--plant]

Prints one JSON line per lookup, {"lookup", "finite", "n"}: whether every
value it returned is finite (its documented result for a non-finite input:
0, the table's edge, or a lit / unoccluded default).  Dr.Jit prints any
out-of-bounds gather or scatter on file descriptor 2 ("drjit.gather():
out-of-bounds read from position ..."); tests/test_hostile_inputs.py fails
on any such line.  ``--plant`` adds one deliberately out-of-bounds gather,
the control that proves the check reports what it should.

Hostile inputs: NaN, +-Inf, +-0, +-1e30, 1e-30, values outside each
table's axes, zero and non-finite direction vectors, and masked-off lanes.
"""
import argparse
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

NAN, INF = float("nan"), float("inf")
#: Scalars every coordinate takes.
SCALARS = [NAN, INF, -INF, 0.0, -0.0, 1e30, -1e30, 1e-30, -1e-30, 0.5, -1.0, 2.0, 1.0]


def report(name, *values):
    import drjit as dr
    import numpy as np
    dr.eval(*values)
    dr.sync_thread()
    arrs = [np.asarray(v, dtype=np.float64).ravel() for v in values]
    flat = np.concatenate(arrs) if arrs else np.zeros(0)
    print(json.dumps({"lookup": name, "finite": bool(np.isfinite(flat).all()),
                      "n": int(flat.size)}), flush=True)


def inputs(m):
    """(Float scalars s, Array3f directions d) of backend module m: every
    pair of SCALARS as a coordinate list, and directions from every triple
    of a shorter list (zero vector included)."""
    import itertools
    import numpy as np
    few = [NAN, INF, -INF, 0.0, 1e30, 1e-30, -1.0, 0.5]
    dirs = np.array(list(itertools.product(few, repeat=3)), dtype=np.float32).T
    d = m.Array3f(*(m.Float(c) for c in dirs))
    return m.Float(SCALARS), d


def grid2(m):
    """Two Floats covering every pair of SCALARS."""
    import numpy as np
    a, b = np.meshgrid(np.array(SCALARS, np.float32), np.array(SCALARS, np.float32))
    return m.Float(a.ravel()), m.Float(b.ravel())


def run_math(m):
    import drjit as dr
    import numpy as np
    from shading.realtime.ibl import cubemap, lobe_albedo, sh
    from shading.models import dfg, multiscatter_tabulated, sss
    from shading import lut
    from shading.realtime.area import ltc
    from shading.realtime.shadows import shadowmap
    from shading.realtime.screen_space import sss_screen
    s, d = inputs(m)
    a, b = grid2(m)
    sky = lambda w: m.Array3f(dr.maximum(w.z, 0.0), 0.5 + 0.0 * w.x, 1.0 + 0.0 * w.y)

    # ---------------- cube maps: seamless lookup, irradiance, prefiltered ----------
    cm = cubemap.CubeMap.from_radiance(sky, 4, like=m)
    report("cubemap.CubeMap.lookup", cm.lookup(d))
    report("cubemap.irradiance_map.lookup", cubemap.irradiance_map(sky, 4, n=4, like=m).lookup(d))
    pf = cubemap.prefilter_map(sky, res=8, levels=5, samples=4, like=m)
    n_d = dr.width(d)
    rough = m.Float(np.resize(np.array(SCALARS, np.float32), n_d))
    report("cubemap.PrefilteredMap.lookup", pf.lookup(d, rough))
    report("cubemap.PrefilteredMap.lookup(nan roughness)", pf.lookup(m.Array3f(0, 0, 1), NAN))
    # the environment sampler of a bright excess: its density at hostile
    # directions, its samples from hostile uniforms
    sun = lambda w: sky(w) + m.Array3f(dr.select(w.z > 0.95, 50.0, 0.0))
    es = cubemap.EnvSampler(cubemap.CubeMap.from_radiance(sun, 8, like=m).texels, m)
    report("cubemap.EnvSampler.pdf", es.pdf(d))
    report("cubemap.EnvSampler.sample", *es.sample(rough, rough, rough))

    # ---------------- spherical harmonics -----------------------------------------
    coeffs = sh.sh_irradiance_coeffs(sh.sh_project(sky, 2, like=m))
    # sh_eval takes unit directions: the hostile ones normalised (NaN where
    # zero or infinite), and the zero vector itself
    unit = dr.normalize(d)
    zero = m.Array3f(0.0, 0.0, 0.0)
    for clamp in (True, False):
        report("sh.sh_eval(clamp=%s)" % clamp, sh.sh_eval(coeffs, unit, clamp=clamp),
               sh.sh_eval(coeffs, zero, clamp=clamp))

    # ---------------- every committed table, every field ---------------------------
    for name in lut.names():
        t = lut.table(name)
        for field, axes in sorted(t.fields.items()):
            coords = [a, b, a * 0.5 + b][:len(axes)]
            report("lut %s.%s" % (name, field), t.lookup(field, *coords))
    for geometry in dfg.GEOMETRIES:
        report("dfg.dfg_scale_bias(%s)" % geometry, *dfg.dfg_scale_bias(a, b, geometry))
    for size in (None, 8):
        report("ltc.ltc_inverse(size=%s)" % size, *ltc.ltc_inverse(a, b, size=size))
    report("multiscatter_tabulated.f_ms_tabulated",
           multiscatter_tabulated.f_ms_tabulated(a, b, a * b, m.Array3f(b, 0.5, a)))
    for lobe in ("phong", "blinn_phong"):
        report("lobe_albedo.albedo_lobe(%s)" % lobe,
               lobe_albedo.albedo_lobe(lobe, True, a, b * 100.0))

    # ---------------- shadow maps --------------------------------------------------
    res = 8
    depth_map = m.Float(np.linspace(0.5, 2.0, 6 * res * res).astype(np.float32))
    x, y = a * res, b * res
    for face in (0, 5):
        report("shadowmap.lookup_nearest(face %d)" % face,
               shadowmap.lookup_nearest(depth_map, res, face, x, y, a, 0.01))
        report("shadowmap.lookup_bilinear(face %d)" % face,
               shadowmap.lookup_bilinear(depth_map, res, face, x, y, a, 0.01))
        report("shadowmap.lookup_pcf(face %d)" % face,
               shadowmap.lookup_pcf(depth_map, res, face, x, y, a, 0.01, 3))
        report("shadowmap.lookup_pcss(face %d)" % face,
               *shadowmap.lookup_pcss(depth_map, res, face, x, y, a, 0.01, 0.01, 0.5, 0.1,
                                      0.1)[:1])
    cube = shadowmap.CubeProjection((0.0, 0.0, 0.0), res)
    persp = shadowmap.PerspectiveProjection((0, 0, 0), (0, 0, 1), (1, 0, 0), (0, 1, 0), 1.0, res)
    ortho = shadowmap.OrthoProjection((0, 0, -1), (1, 0, 0), (0, 1, 0), (0, 0, 0), 2.0, -1.0, res)
    for name, proj in (("cube", cube), ("perspective", persp), ("ortho", ortho)):
        face, px, py, dist, _, inside = proj.locate(d)
        report("shadowmap.%s.locate+lookup_pcf" % name,
               shadowmap.lookup_pcf(depth_map, res, face, px, py, dist, 0.01, 3, inside))
        report("shadowmap.%s.locate+lookup_nearest(unmasked)" % name,
               shadowmap.lookup_nearest(depth_map, res, face, px, py, dist, 0.01))

    # ---------------- subsurface tables --------------------------------------------
    report("sss.single_scattering_albedo", sss.single_scattering_albedo(a))
    rgb = m.Array3f(b, b, b)
    for size in (None, 4):
        report("sss_screen.preintegrated_diffuse(lut_size=%s)" % size,
               sss_screen.preintegrated_diffuse(a, b, rgb, m.Array3f(a, a, a), lut_size=size))

    # ---------------- irradiance probes -------------------------------------------
    from shading.realtime.indirect import probes
    grid = probes.ProbeGrid((-1.0, 0.0, -1.0), (1.0, 1.0, 1.0), (3, 2, 2))
    coeffs = np.ones((grid.count, 9, 3))
    moments = np.stack([np.full((grid.count, 4, 4), 0.5), np.full((grid.count, 4, 4), 0.3)], -1)
    field = probes.ProbeField(grid, coeffs, moments, like=m)
    report("probes.ProbeField.irradiance", field.irradiance(d, d, d))
    report("probes.ProbeField.irradiance(no visibility)",
           field.irradiance(d * 1e30, d, None, visibility=False))
    report("probes.octahedral_encode", probes.octahedral_encode(d))

    # ---------------- reflection probe --------------------------------------------
    from shading.realtime.ibl import cubemap as _cube
    from shading.realtime.indirect import reflection
    pref = _cube.PrefilteredMap([np.ones((6, 8, 8, 3)), np.ones((6, 4, 4, 3))], m)
    probe = reflection.ReflectionProbe(pref, (0.0, 0.5, 0.0), (-1.0, 0.0, -1.0), (1.0, 1.0, 1.0))
    report("reflection.ReflectionProbe.at.lookup", probe.at(d).lookup(d, d.x))
    report("reflection.ReflectionProbe.at.lookup(far points)", probe.at(d * 1e30).lookup(d, d.y))
    report("reflection.box_projected_direction",
           *reflection.box_projected_direction(d, d, (-1.0, 0.0, -1.0), (1.0, 1.0, 1.0),
                                               (0.0, 0.5, 0.0))[:1])


def screen_buffers(m, W=6, H=5):
    """A ScreenCamera and G-buffers with NaN, Inf and zero depths and
    normals, some pixels invalid."""
    import numpy as np
    from shading.realtime.screen_space.screen import ScreenCamera
    cam = ScreenCamera(rotation=((1, 0, 0), (0, 1, 0), (0, 0, 1)), translation=(0, 0, 0),
                       scale=(1, 1, 1), orthographic=False, tan_half_fov_x=0.5,
                       film_size=(W, H))
    n = W * H
    vals = np.resize(np.array(SCALARS, np.float32), n)
    depth = m.Float(np.where(np.isfinite(vals), np.abs(vals) + 1.0, vals).astype(np.float32))
    nrm = m.Array3f(m.Float(np.resize(np.array([0, NAN, 0, INF, 0], np.float32), n)),
                    m.Float(np.resize(np.array([0, 0, 1e-30, 0, 0], np.float32), n)),
                    m.Float(np.resize(np.array([-1, -1, 0, -1, 0], np.float32), n)))
    valid = m.Bool(np.resize(np.array([True, True, False, True], bool), n))
    return cam, depth, nrm, valid


def run_screen(m):
    import drjit as dr
    import numpy as np
    from shading.realtime.screen_space import ao, sss_screen
    from shading.realtime.shadows import contact_shadow
    cam, depth, nrm, valid = screen_buffers(m)
    W, H = cam.size
    for method in ("ssao", "gtao"):
        report("ao.ambient_occlusion_screen(%s)" % method,
               ao.ambient_occlusion_screen(method, depth, nrm, valid, cam, 0.5, samples=4,
                                           slices=2, steps=3, thickness=0.5, blur=1))
        report("ao.ambient_occlusion_screen(%s, nan radius)" % method,
               ao.ambient_occlusion_screen(method, depth, nrm, valid, cam, NAN, samples=2,
                                           slices=1, steps=2, blur=0))
    _, p = inputs(m)
    report("contact_shadow.contact_shadow",
           contact_shadow.contact_shadow(cam, depth, nrm, valid, p, m.Array3f(0, 0, 1), 0.5, 4,
                                         0.1))
    report("contact_shadow.contact_shadow(nan direction)",
           contact_shadow.contact_shadow(cam, depth, nrm, valid, p, m.Array3f(NAN, 0, INF),
                                         NAN, 3, 0.1))
    from shading.realtime.screen_space import ssr
    for name, dvec, dist in (("", m.Array3f(0.1, -0.2, 1.0), 5.0),
                             ("(nan, inf, zero direction)", m.Array3f(NAN, 0.0, INF), NAN),
                             ("(zero direction)", m.Array3f(0.0, 0.0, 0.0), INF)):
        hit = ssr.trace(cam, depth, nrm, valid, p, dvec, dist, steps=6, thickness=0.5,
                        refine=2)
        report("ssr.trace" + name, m.Float(hit.index), hit.distance, hit.u, hit.v)
    img = m.Array3f(depth, depth * 0.5, 1.0 + 0.0 * depth)
    mfp = m.Array3f(m.Float(np.resize(np.array([0.1, NAN, 0.0, INF, 1e30], np.float32),
                                      W * H)), 0.1, 0.2)
    out = sss_screen.blur_diffuse(img, depth, valid, mfp, 3.0, width=W, height=H,
                                  albedo_rgb=m.Array3f(0.5, NAN, 1.0), n_taps=7)
    # a pixel whose irradiance is not finite keeps it; every other is finite
    keep = dr.isfinite(img[0]) & dr.isfinite(img[1]) & dr.isfinite(img[2])
    report("sss_screen.blur_diffuse", *(dr.select(keep, c, 0.0) for c in out))


def run_plugins():
    """Lookups that take Mitsuba objects: the AO image read per sample, the
    shadow pass-through table, and the glTF asset's textures (Mitsuba's
    bitmap, read through our pbr's attributes) at hostile uv."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    from plugins.integrators import screen_space as _screen_space
    film = mi.load_dict({"type": "hdrfilm", "width": 5, "height": 4,
                         "crop_offset_x": 1, "crop_width": 3})
    s = mi.Float(SCALARS)
    pos = mi.Point2f(s, mi.Float(SCALARS[::-1]))
    ao_img = mi.Float(np.linspace(0, 1, 3 * 4).astype(np.float32))
    report("_screen_space.ao_at", _screen_space.ao_at(ao_img, pos, film))
    from shading.tools.gltf import load_gltf
    scene = mi.load_dict(load_gltf(os.path.join(ROOT, "scenes", "gltf_showcase.glb"),
                                   resolution=(8, 8), spp=1))
    n = len(SCALARS) ** 2
    a, b = grid2(mi)
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.uv = mi.Point2f(a, b)
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Vector3f(0, 0, 1)
    for i, shape in enumerate(scene.shapes()):
        bsdf = shape.bsdf()
        for attr in ("base_color", "roughness", "metallic"):
            if bsdf.has_attribute(attr):
                v = bsdf.eval_attribute_3(attr, si) if attr == "base_color" \
                    else bsdf.eval_attribute_1(attr, si)
                # Mitsuba's bitmap returns NaN at a NaN uv (bilinear): only the
                # bounds matter here, not the value
                dr.eval(v)
        ctx = mi.BSDFContext()
        f = bsdf.eval(ctx, si, mi.Vector3f(0, 0, 1))
        dr.eval(f)
    report("gltf textures (bounds only)")

    # ---------------- path_ref's light choice (light tree, power) --------------
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    from test_light_sampler import mixed_scene
    from plugins.integrators.light_sampler import LightChoice
    scene = mixed_scene()
    pts = mi.Point3f(a, b, mi.Float(SCALARS * len(SCALARS)))
    nrm = mi.Vector3f(b, a, a)
    u = mi.Float((SCALARS * len(SCALARS))[::-1])
    for kind in ("bvh", "power"):
        choice = LightChoice(scene, kind)
        light, pmf = choice._choose(pts, nrm, u, mi.Bool(True))
        emitter = dr.gather(mi.EmitterPtr, scene.emitters_dr(), light % len(scene.emitters()))
        report("light_sampler.%s choose" % kind, mi.Float(light), pmf,
               choice.pmf(pts, nrm, emitter, True))
        it = dr.zeros(mi.SurfaceInteraction3f, n)
        it.p = pts
        ds, w = choice.sample_direction(it, nrm, u, mi.Point2f(u, u), False, True)
        report("light_sampler.%s sample_direction" % kind, ds.pdf, dr.select(dr.isfinite(w), w, 0))


def plant(m):
    """The control: a gather at index 2^31, which the check must report."""
    import drjit as dr
    t = m.Float([1.0, 2.0, 3.0])
    v = dr.gather(m.Float, t, m.UInt32([0, 2 ** 31]))   # in bounds: no, on purpose (the control)
    dr.eval(v)
    dr.sync_thread()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=0)
    ap.add_argument("--plant", action="store_true")
    args = ap.parse_args(argv)
    if args.width:
        os.environ["SHADING_VECTOR_WIDTH"] = str(args.width)
    import shading
    shading.set_variant("llvm_ad_rgb")
    import drjit as dr
    import drjit.llvm.ad as m
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    from lanes import debug_flags
    debug_flags()
    if args.plant:
        plant(m)
    run_math(m)
    run_screen(m)
    run_plugins()
    dr.sync_thread()
    print(json.dumps({"done": True}), flush=True)


if __name__ == "__main__":
    main()

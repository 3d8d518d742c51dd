"""``deferred``'s indirect light (``indirect_diffuse`` = probes or mc,
``indirect_specular`` = mc) counts every light path once.  The known answer: inside a closed sphere
whose inner surface is a Lambert reflector of albedo rho emitting L_e,
every point's radiance is L_e / (1 - rho) (the geometric series of the
bounces).  deferred's direct terms give L_e (the emission seen) + rho L_e
(the sphere's light on the point: an enclosure's irradiance is pi L_e);
the probes and mc must add the rest, rho^2 L_e / (1 - rho), exactly up to
their noise: they take the radiance of the surfaces minus their emission,
which the direct terms count.  And with every term exact, deferred is a
path tracer: its image converges to Mitsuba's own ``path``."""
import mitsuba as mi
import numpy as np
import pytest


def _sphere_scene(integrator, rho, Le=1.0, res=12):
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 60,
                   "to_world": mi.ScalarTransform4f().look_at([0.3, -0.2, 0.1], [0, 0, 1],
                                                              [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 4}},
        "room": {"type": "sphere", "radius": 2.0, "flip_normals": True,
                 "bsdf": {"type": "lambert", "reflectance": rho},
                 "emitter": {"type": "area_light", "radiance": Le}}})


def _render(integrator, rho, spp=16):
    return np.array(mi.render(_sphere_scene(integrator, rho), spp=spp, seed=2))


def _mean_and_se(img):
    """The image's mean and its standard error (independent pixels)."""
    v = img.mean(axis=2).ravel()
    return v.mean(), v.std(ddof=1) / np.sqrt(v.size)


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_closed_sphere_is_Le_over_one_minus_rho(rho):
    direct = {"type": "deferred", "area": "mc"}
    assert np.allclose(_render(direct, rho), 1.0 + rho, rtol=1e-5)      # L_e (1 + rho)
    probes = dict(direct, indirect_diffuse="probes", probe_spp=16,
                  probe_spacing=4.0 / 3.0, indirect_max_depth=64)
    img = _render(probes, rho)
    want = 1.0 / (1.0 - rho)
    # the bake's noise: 512 rays x 16 paths a probe, about 1 % a probe at rho = 0.8
    assert img.mean() == pytest.approx(want, rel=5e-3)
    assert np.all(np.abs(img / want - 1) < 0.02), (img.min(), img.max())


@pytest.mark.parametrize("rho", [0.5, 0.8])
def test_closed_sphere_mc_is_Le_over_one_minus_rho(rho):
    """mc, one path per camera sample past the G-buffer hit: the mean
    within 4 standard errors of L_e / (1 - rho) (the noise: 0.4 % of it at
    rho = 0.8, 64 spp on 144 pixels)."""
    want = 1.0 / (1.0 - rho)
    for terms in ({"indirect_diffuse": "mc"}, {"indirect_diffuse": "mc",
                                                "indirect_specular": "mc"}):
        img = _render(dict({"type": "deferred", "area": "mc"}, **terms), rho, spp=64)
        mean, se = _mean_and_se(img)
        assert se < 0.006 * want
        assert abs(mean - want) < 4 * se, (terms, mean, want, se)
    # Lambert has no glossy lobe: specular mc alone adds nothing
    img = _render({"type": "deferred", "area": "mc", "indirect_specular": "mc"}, rho)
    assert np.allclose(img, 1.0 + rho, rtol=1e-5)


def test_closed_box_with_the_default_grid():
    """The same identity inside a closed cube (the room's walls are the
    scene's bounds, which the default grid divides into 8^3 cells), seen
    into a corner where floor and walls meet.  The direct term is mc's
    noisy estimate of the cube's light (area = mc); the probes' term is
    the frame minus the direct-only frame of the same seed (the lookup
    draws no random numbers), rho^2 L_e / (1 - rho) = 0.5 in every pixel
    within 2 % (the bake's noise: 1 % measured).  A grid whose outer
    probes stood on the walls saw half of each such probe's sphere behind
    the wall: the floor and the walls next to them came out dark
    (cornell_pbr lost 30 % of its light along its walls' feet that way)."""
    rho = 0.5

    def frame(**indirect):
        return np.array(mi.render(mi.load_dict({
            "type": "scene",
            "integrator": dict({"type": "deferred", "area": "mc"}, **indirect),
            "sensor": {"type": "perspective", "fov": 70,
                       "to_world": mi.ScalarTransform4f().look_at([0.5, 0.5, 0.5], [-1, -1, -1],
                                                                  [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 12, "height": 12,
                                "rfilter": {"type": "box"}},
                       "sampler": {"type": "independent", "sample_count": 4}},
            "room": {"type": "cube", "flip_normals": True,
                     "bsdf": {"type": "lambert", "reflectance": rho},
                     "emitter": {"type": "area_light", "radiance": 1.0}}}), spp=4, seed=2))
    term = frame(indirect_diffuse="probes", indirect_max_depth=64) - frame()
    want = rho * rho / (1.0 - rho)
    assert np.all(np.abs(term / want - 1) < 0.02), (term.min(), term.max())


def _glossy_room(integrator):
    """An open box (floor a rough conductor, walls diffuse) under a
    rectangle light: most of the light on the walls comes off the glossy
    floor, one bounce past the shading point."""
    T = mi.ScalarTransform4f
    wall = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.5, 0.3]}}
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 70,
                   "to_world": T().look_at([0, 1, 3.2], [0, 0.8, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 16, "height": 12,
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 4}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(2),
                  "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.2}},
        "back": {"type": "rectangle", "to_world": T().translate([0, 1, -2]).scale(2),
                 "bsdf": wall},
        "left": {"type": "rectangle",
                 "to_world": T().translate([-2, 1, 0]).rotate([0, 1, 0], 90).scale(2),
                 "bsdf": wall},
        "light": {"type": "rectangle",
                  "to_world": T().translate([0.6, 1.9, 0.2]).rotate([1, 0, 0], 90).scale(0.8),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 8.0}}}})


def _frame_means(integrator, seeds=16, spp=64):
    """The image's mean over independent renders (one per seed): their
    mean and its standard error (what varies between renders is the
    noise alone, not the picture)."""
    scene = _glossy_room(integrator)
    m = np.array([np.array(mi.render(scene, spp=spp, seed=100 + k)).mean()
                  for k in range(seeds)])
    return m.mean(), m.std(ddof=1) / np.sqrt(seeds)


def test_mc_with_every_term_exact_is_mitsubas_path_tracer():
    """area = mc, indirect diffuse and specular mc: the image's mean is
    Mitsuba's C++ ``path`` integrator's (unbounded depth; both hide the
    light from the camera, whose pixels would be most of the noise) within 4
    standard errors of the difference; without the specular term it is
    many errors darker (the test can tell the glossy floor's light)."""
    m_ref, se_ref = _frame_means({"type": "path", "max_depth": -1, "hide_emitters": True})
    full = {"type": "deferred", "area": "mc", "indirect_diffuse": "mc",
            "indirect_specular": "mc", "hide_emitters": True}
    m, se = _frame_means(full)
    se_diff = np.hypot(se_ref, se)
    assert se_diff < 0.008 * m_ref
    assert abs(m - m_ref) < 4 * se_diff, (m, m_ref, se_diff)
    m_d, se_d = _frame_means(dict(full, indirect_specular="none"))
    assert m_ref - m_d > 10 * np.hypot(se_ref, se_d), (m_d, m_ref)


def test_probe_grid_and_box():
    """probe_grid = nx, ny, nz over probe_box: 3 x 3 x 3 probes within
    [-1.2, 1.2]^3 (all inside the room) give the closed sphere's answer as
    the spaced grid does."""
    from plugins.integrators.deferred import indirect
    integ = {"type": "deferred", "area": "mc", "indirect_diffuse": "probes", "probe_spp": 16,
             "probe_grid": "3, 3, 3", "probe_box": "-1.2, -1.2, -1.2, 1.2, 1.2, 1.2",
             "indirect_max_depth": 64}
    scene = _sphere_scene(integ, 0.8)
    s = scene.integrator().s
    grid = indirect.probe_grid(scene, s.probe_spacing, s.probe_grid, s.probe_box)
    assert grid.counts == (3, 3, 3) and grid.lo == (-1.2,) * 3 and grid.hi == (1.2,) * 3
    img = np.array(mi.render(scene, spp=16, seed=2))
    assert img.mean() == pytest.approx(5.0, rel=5e-3)
    assert np.all(np.abs(img / 5.0 - 1) < 0.02), (img.min(), img.max())


def test_probes_on_the_wall_and_inside_it():
    """Spacing 1 over the sphere's bounds [-2, 2]^3 puts probes at the
    cells' centres +-0.5, +-1.5: the 8 corner ones (|p| = 2.6) and the 24
    next to them (|p| = 2.18) lie outside the sphere, see back faces and
    are switched off; points near them read the probes inside."""
    img = _render({"type": "deferred", "area": "mc", "indirect_diffuse": "probes",
                   "probe_spp": 4, "probe_spacing": 1.0}, 0.5)
    assert img.mean() == pytest.approx(2.0, rel=0.02)


def test_the_bake_is_read_back_from_the_user_cache(tmp_path, monkeypatch):
    """A second run of the same scene (a new scene object, a new
    integrator) reads the probes from disk, the same image to the bit; a
    change to the scene's content or to the bake's settings bakes again;
    the same scene object is served from memory."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    integ = {"type": "deferred", "area": "mc", "indirect_diffuse": "probes", "probe_spp": 2,
             "probe_quadrature": 2}

    def frame(rho, **extra):
        scene = _sphere_scene(dict(integ, **extra), rho)
        img = np.array(mi.render(scene, spp=1, seed=3))
        return img, scene.integrator().timings()["probes"], scene

    a, src_a, scene = frame(0.5)
    assert src_a == "baked" and len(list(tmp_path.glob("shading/probes/*.npz"))) == 1
    mi.render(scene, spp=1, seed=3)
    assert scene.integrator().timings()["probes"] == "memory"
    b, src_b, _ = frame(0.5)
    assert src_b == "disk" and np.array_equal(a, b)
    assert frame(0.6)[1] == "baked"                     # the material changed
    assert frame(0.5, probe_spp=3)[1] == "baked"        # the settings changed
    assert frame(0.5, probe_visibility="none")[1] == "baked"
    # a corrupt entry is baked again, not trusted
    for f in tmp_path.glob("shading/probes/*.npz"):
        f.write_bytes(b"not an npz")
    c, src_c, _ = frame(0.5)
    assert src_c == "baked" and np.array_equal(a, c)


def test_scene_digest_ignores_the_shapes_order():
    """Mitsuba loads a scene's shapes in parallel, in an order that varies
    between loads: the bake's key must not depend on it (it did: a second
    run of cornell_pbr baked again); a changed colour changes it."""
    import scenes
    from plugins.integrators.deferred import indirect
    d = scenes.cornell_pbr(res=8)
    keys = [k for k in d if k not in ("type", "integrator", "sensor")]
    shuffled = {k: d[k] for k in ("type", "integrator", "sensor")}
    shuffled.update({k: d[k] for k in reversed(keys)})
    a, b = (indirect.scene_digest(mi.load_dict(x)) for x in (d, shuffled))
    assert a == b
    d["left"] = dict(d["left"], bsdf={"type": "lambert", "reflectance": 0.3})
    assert indirect.scene_digest(mi.load_dict(d)) != a


def test_indirect_options_are_checked():
    with pytest.raises(Exception, match="indirect_diffuse"):
        mi.load_dict({"type": "deferred", "indirect_diffuse": "radiosity"})
    with pytest.raises(Exception, match="probe_spacing"):
        mi.load_dict({"type": "deferred", "probe_spacing": 0.0})
    with pytest.raises(Exception, match="probe_grid"):
        mi.load_dict({"type": "deferred", "probe_grid": "4, 4"})
    with pytest.raises(Exception, match="probe_grid"):
        mi.load_dict({"type": "deferred", "probe_grid": "4, 0, 4"})
    with pytest.raises(Exception, match="probe_box"):
        mi.load_dict({"type": "deferred", "probe_box": "1, 0, 0, 0, 1, 1"})
    with pytest.raises(Exception, match="indirect_specular"):
        mi.load_dict({"type": "deferred", "indirect_specular": "radiosity"})
    with pytest.raises(Exception, match="indirect_max_depth"):
        mi.load_dict({"type": "deferred", "indirect_max_depth": 1})


def test_a_second_frame_reuses_the_kernels():
    """The probes add no per-frame constants: two frames at different
    seeds launch the same kernels (a numpy scalar on the left of a Dr.Jit
    array once read arrays back mid-trace and recompiled the frame's
    kernel every time: 4 s a frame at 256^2)."""
    import drjit as dr
    scene = _sphere_scene({"type": "deferred", "indirect_diffuse": "probes", "probe_spp": 1,
                           "probe_quadrature": 2, "area": "mc"}, 0.5)
    mi.render(scene, spp=1, seed=0)
    hashes = []
    for seed in (1, 2):
        dr.kernel_history()
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            dr.eval(mi.render(scene, spp=1, seed=seed))
            dr.sync_thread()
        finally:
            hist = dr.kernel_history()
            dr.set_flag(dr.JitFlag.KernelHistory, False)
        hashes.append(sorted(str(h.get("hash")) for h in hist if h.get("hash")))
    assert hashes[0] == hashes[1]


# --------------------------------------------------- the reflection probe ---

def _mirror_room(integrator, roughness, res=(24, 18)):
    """scenes.mirror_room: a closed Lambert room, a metal floor of
    ``roughness``; the camera looks down at the floor, whose reflections
    show the walls far from the room's centre (the probe's capture point)."""
    import scenes
    d = scenes.mirror_room(res=res, roughness=roughness)
    d["integrator"] = integrator
    return mi.load_dict(d)


@pytest.mark.parametrize("roughness, pixel_tol", [(0.0, 0.3), (0.2, 0.2)])
def test_reflection_probe_matches_path_traced_reflections(roughness, pixel_tol):
    """The floor's indirect specular light (the walls it reflects) from the
    box-projected probe against mc's (path_ref past the first hit): the
    room is the probe's box and its walls are Lambert, so the projection is
    exact up to the cube map's resolution.  Measured: means within 0.1 %
    (mirror) and 1.2 % (roughness 0.2), the images' rel. L1 0.18 and 0.11
    of which mc's own noise is 0.08 (two 256-spp renders averaged); read
    without the parallax correction the rel. L1 is 0.54 and 0.36."""
    base = {"type": "deferred", "area": "mc"}
    direct = np.array(mi.render(_mirror_room(base, roughness), spp=16, seed=1))
    probe = np.array(mi.render(_mirror_room(dict(base, indirect_specular="probes"), roughness),
                               spp=16, seed=1)) - direct
    mc = sum(np.array(mi.render(_mirror_room(dict(base, indirect_specular="mc"), roughness),
                                spp=256, seed=k)) for k in (1, 2)) / 2 - direct
    assert mc.mean() > 0.1, "the floor must reflect lit walls for the test to tell"
    assert probe.mean() == pytest.approx(mc.mean(), rel=0.03)
    assert np.abs(probe - mc).sum() / np.abs(mc).sum() < pixel_tol


def test_box_exit_closed_forms():
    """The exit distance from inside [-1, 1]^3 (by hand): along an axis the
    distance to the face, along a diagonal the nearer face's, a zero
    component never limiting; outside the box: not inside."""
    from shading.realtime.indirect.reflection import box_exit, box_projected_direction
    p = mi.Point3f([0.0, 0.5, 0.0, 2.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0])
    d = mi.Vector3f([1.0, 0.0, 0.6, 1.0], [0.0, -1.0, 0.8, 0.0], [0.0, 0.0, 0.0, 0.0])
    t, inside = box_exit(p, d, (-1, -1, -1), (1, 1, 1))
    np.testing.assert_allclose(np.array(t)[:3], [1.0, 1.0, 1.0 / 0.8], rtol=1e-6)
    assert list(np.array(inside)) == [True, True, True, False]
    v, ok = box_projected_direction(p, d, (-1, -1, -1), (1, 1, 1), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(np.array(v)[:, 1], [0.5, -1.0, 0.0] / np.linalg.norm(
        [0.5, -1.0, 0.0]), rtol=1e-6)
    assert not np.array(ok)[3]


def test_reflection_probes_blend_by_their_influence_volumes():
    """Two probes of constant radiance 1 and 3 over the boxes [0, 2]^3 and
    [1, 3]^3, blend 0.5 (by hand): inside one box its probe alone; in the
    overlap the weights min(1, depth / blend) normalised; outside both,
    nothing."""
    from shading.arrays import backend
    from shading.realtime.ibl import cubemap
    from shading.realtime.indirect.reflection import ReflectionProbe, ReflectionProbeSet
    m = backend(mi.Float(0.0))

    def probe(value, lo, hi):
        pref = cubemap.PrefilteredMap([np.full((6, 4, 4, 3), value, np.float32)], m)
        c = tuple(0.5 * (a + b) for a, b in zip(lo, hi))
        return ReflectionProbe(pref, c, lo, hi)
    probes = ReflectionProbeSet([probe(1.0, (0, 0, 0), (2, 2, 2)),
                                 probe(3.0, (1, 0, 0), (3, 2, 2))], blend=0.5)
    x = [0.5, 2.5, 1.5, 1.25, 3.5]
    p = mi.Point3f(mi.Float(x), mi.Float(1.0), mi.Float(1.0))
    v = np.array(probes.at(p).lookup(mi.Vector3f(0.0, 1.0, 0.0), mi.Float(0.0)))[0]
    np.testing.assert_allclose(v, [1.0, 3.0, 2.0, (1.0 + 0.5 * 3.0) / 1.5, 0.0], rtol=1e-5)


def test_reflection_probe_and_ssr_options_are_checked():
    for bad in ("0, 0, 0, 1, 1", "0, 0, 0, 1, 1, 1, 2", "1, 0, 0, 0, 1, 1"):
        with pytest.raises(Exception, match="refl_probe_boxes"):
            mi.load_dict({"type": "deferred", "refl_probe_boxes": bad})
    with pytest.raises(Exception, match="ssr_fallback"):
        mi.load_dict({"type": "deferred", "ssr_fallback": "sky"})
    with pytest.raises(Exception, match="ssr_thickness"):
        mi.load_dict({"type": "deferred", "ssr_thickness": 0.0})

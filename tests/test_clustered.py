"""Clustered light culling in ``deferred`` (plugins/integrators/deferred/
clustered.py, issue 26).

The reference is the closed form of the seed's windowed falloff: a light
contributes nothing at distance >= its radius (shading.models.lights.
window_radius is exactly 0 there), so

- the cluster of every point a light reaches must list that light
  (checked point by point with numpy, against the plain distance test, on
  random points in and around the view, perspective and orthographic);
- the culled frame must equal the unculled one (every light shaded
  everywhere) to float rounding, on scenes of many windowed point and
  spot lights, unbounded lights among them, and under Gouraud shading
  (whose vertices may project off the screen).
"""
from __future__ import annotations

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from plugins.integrators import screen_space as ss
from plugins.integrators.deferred import clustered as C

T = mi.ScalarTransform4f


def _scene(n, res=48, seed=0, spot=False, unbounded=0, ortho=False, mesh=False, inside=False):
    rng = np.random.default_rng(seed)
    origin, target = ([0, 1.5, 0], [5, 0.5, -5]) if inside else ([0, 6, 12], [0, 0, 0])
    sensor = {"type": "orthographic" if ortho else "perspective",
              "to_world": T().look_at(origin=origin, target=target, up=[0, 1, 0])
              @ (T().scale([8, 8, 1]) if ortho else T()),
              "sampler": {"type": "independent", "sample_count": 1},
              "film": {"type": "hdrfilm", "width": res, "height": res,
                       "rfilter": {"type": "box"}}}
    if not ortho:
        sensor["fov"] = 50
    d = {"type": "scene", "sensor": sensor,
         "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(10),
                   "bsdf": {"type": "pbr", "base_color": {"type": "rgb", "value": [0.6, 0.6, 0.6]},
                            "roughness": 0.5}},
         "ball": {"type": "sphere", "center": [0, 1, 0], "radius": 1,
                  "bsdf": {"type": "pbr", "base_color": {"type": "rgb", "value": [0.9, 0.7, 0.4]},
                           "metallic": 1.0, "roughness": 0.3}}}
    if mesh:
        import scenes
        d["ball"] = scenes.icosphere([0, 1, 0], 1.0, d["ball"]["bsdf"], subdivisions=1)
    for i in range(n):
        p = [float(rng.uniform(-9, 9)), float(rng.uniform(0.2, 2.5)), float(rng.uniform(-9, 9))]
        colour = {"type": "rgb", "value": [float(x) for x in rng.uniform(0.5, 4, 3)]}
        if spot and i % 2:
            d["l%d" % i] = {"type": "spot_light", "position": p,
                            "target": [p[0], 0.0, p[2] + 0.5], "outer_angle": 50.0,
                            "radius": float(rng.uniform(1, 3)), "intensity": colour}
        else:
            d["l%d" % i] = {"type": "point_light", "position": p,
                            "radius": float(rng.uniform(1, 3)), "intensity": colour}
    for i in range(unbounded):
        d["u%d" % i] = {"type": "point", "position": [float(3 * i - 2), 4.0, 2.0],
                        "intensity": {"type": "rgb", "value": 2.0}}
    return mi.load_dict(d)


def _clusters(scene, tile=8, slices=8):
    lights = [(i, e) for i, e in enumerate(scene.emitters())]
    cam = ss.camera_from_sensor(scene.sensors()[0])
    return C.Clusters(lights, cam, C.depth_range(scene, cam), tile, slices), lights


@pytest.mark.parametrize("ortho, inside", [(False, False), (True, False), (False, True)],
                         ids=["perspective", "orthographic", "camera among the lights"])
def test_every_point_a_light_reaches_lists_it(ortho, inside):
    """Spheres in front of, around and behind the camera plane."""
    scene = _scene(40, seed=1, ortho=ortho, inside=inside)
    cl, lights = _clusters(scene)
    rng = np.random.default_rng(2)
    p = rng.uniform([-10, -0.5, -10], [10, 3, 10], (20000, 3))
    c = np.array(cl.cluster_of(mi.Point3f(*p.T)))
    counts, offsets, items = (np.array(a) for a in (cl.counts, cl.offsets, cl.items))
    listed = [set(items[offsets[k]:offsets[k] + counts[k]].tolist()) for k in range(cl.n + 1)]
    checked = 0
    for idx, e in lights:
        centre, r = C.light_bound(e)
        near = np.linalg.norm(p - centre, axis=1) < r
        for k in np.nonzero(near)[0]:
            assert idx in listed[c[k]], (idx, k)
            checked += 1
    assert checked > 1000
    # culling does cull: the clusters list far fewer than all the lights
    assert cl.mean_count < (0.7 if inside else 0.5) * len(lights)
    assert counts[-1] == len(lights)            # the every-light cluster


@pytest.mark.parametrize("kind", ["points", "spots and unbounded", "gouraud", "orthographic"])
def test_culled_frame_equals_unculled(kind):
    opts = {"points": {}, "spots and unbounded": {"spot": True, "unbounded": 2},
            "gouraud": {"mesh": True}, "orthographic": {"ortho": True}}[kind]
    scene = _scene(48, seed=3, **opts)
    props = {"shading": "gouraud"} if kind == "gouraud" else {}
    imgs = {}
    for cull in ("none", "clustered"):
        integ = mi.load_dict({"type": "deferred", "light_culling": cull, "cluster_tile": 8,
                              **props})
        imgs[cull] = np.array(mi.render(scene, integrator=integ, spp=1, seed=4))
        assert (integ.last_clusters is not None) == (cull == "clustered"), kind
    a, b = imgs["none"], imgs["clustered"]
    assert a.mean() > 1e-3
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-6 * float(a.max()))


def test_culling_falls_back_where_it_cannot_apply():
    scene = _scene(4, seed=5)
    for props in ({"shadows": "shadow_map", "shadow_map_res": 32}, {"contact_shadows": True},
                  {"light_culling": "none"}):
        integ = mi.load_dict({"type": "deferred", **props})
        mi.render(scene, integrator=integ, spp=1)
        assert integ.last_clusters is None, props
    # no light with a finite radius: nothing to cull
    only = _scene(0, unbounded=2)
    integ = mi.load_dict({"type": "deferred"})
    mi.render(only, integrator=integ, spp=1)
    assert integ.last_clusters is None


def test_light_table_follows_parameter_changes():
    """A light's intensity and position set through mi.traverse between two
    renders reach the culled frame (the table is made again), which stays
    equal to the unculled one."""
    scene = _scene(12, seed=6)
    culled = mi.load_dict({"type": "deferred"})
    plain = mi.load_dict({"type": "deferred", "light_culling": "none"})
    before = np.array(mi.render(scene, integrator=culled, spp=1))
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith("intensity.value"))
    params[key] = mi.Color3f(40.0, 0.0, 0.0)
    pos = key.replace("intensity.value", "position")
    params[pos] = mi.Point3f(0.0, 0.3, 0.0)
    params.update()
    after = np.array(mi.render(scene, integrator=culled, spp=1))
    ref = np.array(mi.render(scene, integrator=plain, spp=1))
    assert np.abs(after - before).max() > 0.1
    np.testing.assert_allclose(after, ref, rtol=1e-5, atol=1e-6 * float(ref.max()))


def test_bench_many_lights_runs():
    """benchmarks/bench_many_lights.py at a tiny size: one row per light
    count, the culled and unculled frames equal."""
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, os.path.join(root, "benchmarks", "bench_many_lights.py"),
                          "--res", "16x12", "--lights", "1,8", "--repeats", "1"],
                         capture_output=True, text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [l.split() for l in out.stdout.splitlines() if l.strip()[:1].isdigit()]
    assert [r[0] for r in rows] == ["1", "8"], out.stdout
    for r in rows:
        assert float(r[-1]) < 1e-5, out.stdout          # culled == unculled


def test_cluster_of_hostile_points_reads_in_bounds():
    """NaN, Inf and zero points fall into the every-light cluster (or a
    real one), and the lists' gathers stay in bounds under Dr.Jit's
    checks."""
    scene = _scene(6, seed=7)
    cl, _ = _clusters(scene)
    bad = [np.nan, np.inf, -np.inf, 0.0, 1e30, -1e30]
    col = lambda v: mi.Float(np.array(v, dtype=np.float32))     # noqa: E731
    p = mi.Point3f(col(bad), col(bad[::-1]), col(bad))
    dr.set_flag(dr.JitFlag.Debug, True)
    try:
        c = cl.cluster_of(p)
        count = dr.gather(mi.UInt32, cl.counts, c)
        dr.eval(count)
        c = np.array(c)
    finally:
        dr.set_flag(dr.JitFlag.Debug, False)
    assert np.all(c <= cl.n)
    assert c[0] == cl.n and c[1] == cl.n            # NaN, Inf: every light

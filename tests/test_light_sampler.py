"""path_ref's light choice (``light_sampler``: plugins/integrators/
light_sampler.py, shading/light_tree.py; issue 26).

References, none of them the code under test:

- a discrete choice's probabilities sum to 1 and its draws follow them
  (scipy's chi-square test of the sampled light against the walked pmf);
- the seed's window is exactly 0 from a light's radius on, so the tree
  must never choose a light out of reach and always be able to choose one
  in reach (numpy distances);
- the smallest cone holding two cones contains both (directions drawn on
  each cone's boundary, numpy);
- images: path_ref with ``bvh`` and ``power`` against Mitsuba's own
  ``path`` integrator (its emitter sampling, not ours) on a scene of every
  kind of light, per block of pixels, with z-scores from the seeds'
  scatter; a forward-mode gradient through ``bvh`` against central
  differences of Mitsuba's ``path``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from plugins.integrators import light_sampler as LS
from shading import light_tree as LT

T = mi.ScalarTransform4f


def mixed_scene(res=(16, 12), seed=0, integrator=None, floor_roughness=0.35):
    """A glossy floor and a Lambert box under windowed point lights, two
    spot lights, Mitsuba's point light, a one-sided area rectangle, an
    emitting sphere (Mitsuba's area emitter) and a dim constant sky."""
    rng = np.random.default_rng(seed)
    d = {"type": "scene",
         "sensor": {"type": "perspective", "fov": 55,
                    "to_world": T().look_at(origin=[0, 4, 7], target=[0, 0, 0], up=[0, 1, 0]),
                    "sampler": {"type": "independent", "sample_count": 1},
                    "film": {"type": "hdrfilm", "width": res[0], "height": res[1],
                             "rfilter": {"type": "box"}}},
         "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(6),
                   "bsdf": {"type": "pbr", "base_color": {"type": "rgb", "value": [0.7, 0.7, 0.7]},
                            "roughness": floor_roughness}},
         "box": {"type": "cube", "to_world": T().translate([1.2, 0.5, -0.5]).scale(0.5),
                 "bsdf": {"type": "lambert", "reflectance": {"type": "rgb",
                                                             "value": [0.6, 0.5, 0.4]}}},
         "panel": {"type": "rectangle",
                   "to_world": T().translate([-1.5, 2.2, -1.0]).rotate([1, 0, 0], 90).scale(0.6),
                   "emitter": {"type": "area_light", "radiance": {"type": "rgb",
                                                                  "value": [3.0, 2.5, 2.0]}}},
         "bulb": {"type": "sphere", "center": [2.0, 1.6, 1.5], "radius": 0.25,
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [4, 4, 6]}}},
         "mitsuba_point": {"type": "point", "position": [-2.5, 1.5, 2.0],
                           "intensity": {"type": "rgb", "value": [1.5, 1.5, 1.0]}},
         "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.05, 0.06, 0.08]}},
         "spot_a": {"type": "spot_light", "position": [0.5, 2.5, 1.0], "target": [0.3, 0, 0.6],
                    "outer_angle": 35.0, "radius": 4.0,
                    "intensity": {"type": "rgb", "value": [4, 3, 2]}},
         "spot_b": {"type": "spot_light", "position": [-1, 2.0, -2.5], "target": [-0.5, 0, -1.5],
                    "outer_angle": 50.0, "intensity": {"type": "rgb", "value": [2, 3, 4]}}}
    for i in range(6):
        p = [float(rng.uniform(-4, 4)), float(rng.uniform(0.5, 1.5)), float(rng.uniform(-4, 3))]
        d["p%d" % i] = {"type": "point_light", "position": p,
                        "radius": float(rng.uniform(1.5, 3.5)),
                        "intensity": {"type": "rgb",
                                      "value": [float(x) for x in rng.uniform(0.3, 1.5, 3)]}}
    if integrator is not None:
        d["integrator"] = integrator
    return mi.load_dict(d)


def _points(n, seed):
    """Points on and above the floor with normals (up, and random)."""
    rng = np.random.default_rng(seed)
    P = rng.uniform([-5, 0, -5], [5, 2.5, 5], (n, 3))
    P[: n // 2, 1] = 0.0
    N = np.tile([0.0, 1.0, 0.0], (n, 1))
    R = rng.normal(size=(n - n // 2, 3))
    N[n // 2:] = R / np.linalg.norm(R, axis=1, keepdims=True)
    return P, N


def _pmf_table(choice, scene, P, N):
    """pmf of every emitter (columns, scene.emitters() order) at each point."""
    n = len(P)
    p, nn = mi.Point3f(*P.T), mi.Vector3f(*N.T)
    cols = []
    for i in range(len(scene.emitters())):
        e = dr.gather(mi.EmitterPtr, scene.emitters_dr(), mi.UInt32(np.full(n, i, np.uint32)))
        cols.append(np.array(choice.pmf(p, nn, e, True), dtype=np.float64))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("kind", ["bvh", "power"])
def test_choice_probabilities_sum_to_at_most_one(kind):
    """The power choice's probabilities sum to 1; the tree's to at most 1
    (a walk can end at a node whose children are both out of reach, and
    then chooses nothing, as pbrt-v4's BVHLightSampler does: the
    chi-square test below checks that chance too)."""
    scene = mixed_scene()
    choice = LS.LightChoice(scene, kind)
    P, N = _points(400, 1)
    total = _pmf_table(choice, scene, P, N).sum(axis=1)
    assert np.all(total <= 1 + 2e-5)
    if kind == "power":
        np.testing.assert_allclose(total, 1.0, rtol=0, atol=2e-5)
    else:
        assert np.median(total) > 0.9


@pytest.mark.parametrize("kind", ["bvh", "power"])
def test_sampled_light_follows_its_pmf(kind):
    """At a few fixed points, 200 000 draws of the light against the pmf
    that the walk assigns each light, plus a bin for "no light" of
    probability 1 - their sum (scipy chi-square, bins of expected count
    < 20 pooled)."""
    from scipy import stats
    scene = mixed_scene()
    choice = LS.LightChoice(scene, kind)
    M = 200_000
    rng = np.random.default_rng(5)
    P, N = _points(6, 2)
    for k in range(len(P)):
        p = mi.Point3f(*np.tile(P[k], (M, 1)).T)
        n = mi.Vector3f(*np.tile(N[k], (M, 1)).T)
        light, pmf = choice._choose(p, n, mi.Float(rng.random(M).astype(np.float32)),
                                    mi.Bool(True))
        light, pmf = np.array(light), np.array(pmf)
        expected = _pmf_table(choice, scene, P[k:k + 1], N[k:k + 1])[0]
        ok = pmf > 0
        # each draw's probability is the one the pmf walk gives its light
        np.testing.assert_allclose(pmf[ok], expected[light[ok]], rtol=2e-5)
        counts = np.append(np.bincount(light[ok], minlength=len(expected)), (~ok).sum())
        exp = np.append(expected, max(1.0 - expected.sum(), 0.0)) * M
        assert np.all(counts[exp == 0] == 0)
        big = exp >= 20
        f_obs = np.append(counts[big], counts[~big].sum()).astype(float)
        f_exp = np.append(exp[big], exp[~big].sum())
        if f_exp[-1] < 20:
            f_obs, f_exp = f_obs[:-1], f_exp[:-1]
        f_exp *= f_obs.sum() / f_exp.sum()
        p_value = stats.chisquare(f_obs, f_exp).pvalue
        assert p_value > 1e-4, (k, p_value, f_obs, f_exp)


def test_tree_chooses_exactly_the_lights_in_reach():
    """A windowed light is chosen with probability > 0 wherever its window
    is non-zero and never from its radius on (the seed's window is exactly
    0 there: shading.models.lights.window_radius)."""
    scene = mixed_scene()
    choice = LS.LightChoice(scene, "bvh")
    P, N = _points(2000, 3)
    pm = _pmf_table(choice, scene, P, N)
    checked = 0
    for i, e in enumerate(scene.emitters()):
        if type(e).__name__ != "PointLight" or not math.isfinite(e.radius):
            continue
        pos = np.array([float(e.position[j][0]) for j in range(3)])
        dist = np.linalg.norm(P - pos, axis=1)
        facing = np.abs(np.sum(N * (pos - P), axis=1)) > 1e-3 * dist
        assert np.all(pm[dist >= e.radius * (1 + 1e-5), i] == 0)
        inside = (dist < e.radius * (1 - 1e-4)) & facing
        assert np.all(pm[inside, i] > 0), i
        checked += int(inside.sum())
    assert checked > 500


def test_tree_structure_bounds_its_lights():
    """Every light is one leaf, reached by its trail of 2-bit child
    indices; a node's box holds its children's, its power is their sum,
    its reach their largest, its cone holds theirs; depth ceil(log4 L)."""
    rng = np.random.default_rng(4)
    L = 1000
    lo = rng.uniform(-10, 10, (L, 3))
    hi = lo + rng.uniform(0, 0.5, (L, 3)) * (rng.random((L, 1)) < 0.3)
    axis = rng.normal(size=(L, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    b = LT.Bounds(lo, hi, axis, rng.uniform(0, math.pi, L) * (rng.random(L) < 0.5),
                  rng.uniform(0, 0.5 * math.pi, L), rng.uniform(0.1, 2, L),
                  np.where(rng.random(L) < 0.2, np.inf, rng.uniform(1, 3, L)))
    t = LT.build(b)
    assert sorted(t["child"][t["leaf"]]) == list(range(L))
    depths = []
    for i in range(L):
        node, bits, d = 0, int(t["trail"][i]), 0
        while not t["leaf"][node]:
            node = int(t["child"][node]) + (bits & 3)
            bits >>= 2
            d += 1
        assert t["child"][node] == i
        depths.append(d)
    assert max(depths) <= math.ceil(math.log(L, 4)) + 1
    for k in np.nonzero(~t["leaf"])[0]:
        kids = range(int(t["child"][k]), int(t["child"][k]) + int(t["count"][k]))
        assert 2 <= len(kids) <= LT.ARITY
        for j in kids:
            assert np.all(t["lo"][k] <= t["lo"][j] + 1e-12) and np.all(t["hi"][j] <= t["hi"][k] + 1e-12)
            ang = math.acos(np.clip(np.dot(t["axis"][k], t["axis"][j]), -1, 1))
            assert ang + t["theta_o"][j] <= t["theta_o"][k] + 1e-6 or t["theta_o"][k] >= math.pi
        assert t["phi"][k] == pytest.approx(sum(t["phi"][j] for j in kids))
        assert t["reach"][k] == max(t["reach"][j] for j in kids)
        assert t["theta_e"][k] == max(t["theta_e"][j] for j in kids)


def test_cone_union_holds_both_cones():
    rng = np.random.default_rng(9)
    for _ in range(300):
        a, b = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        ta, tb = rng.uniform(0, math.pi, 2) * rng.choice([0.1, 0.5, 1.0])
        axis, theta = LT.cone_union(a, ta, b, tb)
        assert abs(np.linalg.norm(axis) - 1) < 1e-9
        for c, t in ((a, ta), (b, tb)):
            # directions on the boundary of cone (c, t)
            u = np.cross(c, [1.0, 0, 0] if abs(c[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            w = np.cross(c, u)
            for phi in np.linspace(0, 2 * math.pi, 24, endpoint=False):
                d = c * math.cos(t) + math.sin(t) * (u * math.cos(phi) + w * math.sin(phi))
                ang = math.acos(np.clip(np.dot(d, axis), -1, 1))
                assert ang <= theta + 1e-6, (a, ta, b, tb, axis, theta)
        # and it is the smallest: no larger than the sum of the halves
        between = math.acos(np.clip(np.dot(a, b), -1, 1))
        assert theta <= max(ta, tb, 0.5 * (ta + tb + between)) + 1e-9


def _blocks(img, k=4):
    h, w = img.shape[:2]
    return img[: h - h % k, : w - w % k].reshape(h // k, k, w // k, k, -1).mean(axis=(1, 3))


def _seeds(scene, integrator, spp, seeds):
    return np.stack([_blocks(np.array(mi.render(scene, integrator=integrator, spp=spp,
                                                seed=s), dtype=np.float64)[..., :3])
                     for s in seeds])


@pytest.mark.parametrize("kind,direct_calls", [("bvh", 8), ("power", 8), ("bvh", 0)])
def test_image_matches_mitsubas_path(kind, direct_calls, monkeypatch):
    """path_ref (max_depth 3) with our light choice against Mitsuba's
    ``path`` on the scene of every kind of light: 4 x 4 pixel blocks of
    16 seeds each, z-score of the difference from the seeds' scatter.
    The point and spot lights are sampled from the light table, the other
    emitters by a direct call each, or (``direct_calls`` 0) through the
    emitter pointer.  Breaking the choice's pmf (a factor 0.8 on one side
    of the walk, or the power pmf used for the MIS of emitters hit) fails
    it."""
    monkeypatch.setattr(LS, "DIRECT_CALLS", direct_calls)
    scene = mixed_scene()
    ours = mi.load_dict({"type": "path_ref", "max_depth": 3, "light_sampler": kind})
    theirs = mi.load_dict({"type": "path", "max_depth": 3})
    a = _seeds(scene, ours, 1024, range(16))
    b = _seeds(scene, theirs, 1024, range(100, 116))
    se = np.sqrt(a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b))
    z = (a.mean(axis=0) - b.mean(axis=0)) / np.maximum(se, 1e-9)
    # 12 blocks x 3 channels: |z| < 4.5 fails by chance with p ~ 2e-4
    assert np.abs(z).max() < 4.5, np.round(z, 2)
    # and the whole image: z of its mean from the seeds' scatter
    ma, mb = a.mean(axis=(1, 2, 3)), b.mean(axis=(1, 2, 3))
    z_all = (ma.mean() - mb.mean()) / np.sqrt(ma.var(ddof=1) / 16 + mb.var(ddof=1) / 16)
    assert abs(z_all) < 4.0, (z_all, ma.mean(), mb.mean())


def test_bvh_is_less_noisy_where_lights_are_many():
    """On scenes.light_hall with 64 lights (a few reach each point), the
    tree's relMSE at equal spp is under a quarter of the uniform choice's
    (measured: about a twentieth); reference: the uniform choice at 32x
    the spp."""
    import scenes
    scene = mi.load_dict(scenes.light_hall(res=(32, 24), lights=64))
    mk = lambda k: mi.load_dict({"type": "path_ref", "max_depth": 2,       # noqa: E731
                                 "light_sampler": k})
    ref = np.mean([np.array(mi.render(scene, integrator=mk("uniform"), spp=1024, seed=s))
                   for s in range(100, 104)], axis=0)
    rel = {}
    for k in ("uniform", "bvh"):
        img = np.array(mi.render(scene, integrator=mk(k), spp=32, seed=3))
        rel[k] = float(np.mean((img - ref) ** 2 / (ref ** 2 + 1e-2)))
    assert rel["bvh"] < 0.25 * rel["uniform"], rel


def test_forward_gradient_through_the_tree():
    """d(image)/d(intensity of one windowed light) in forward mode through
    ``bvh`` against central differences of Mitsuba's ``path`` (same seed:
    its light choice does not depend on the intensity), per channel of
    the image's sum."""
    scene = mixed_scene(res=(8, 6))
    params = mi.traverse(scene)
    key = [k for k in params.keys() if k.startswith("p1.") and k.endswith("intensity.value")][0]
    base = mi.Color3f(params[key])
    h = 0.05
    path = mi.load_dict({"type": "path", "max_depth": 2})
    fd = []
    for sgn in (1, -1):
        params[key] = base * (1 + sgn * h)
        params.update()
        fd.append(np.mean([np.array(mi.render(scene, integrator=path, spp=4096, seed=s))
                           .sum(axis=(0, 1)) for s in range(4)], axis=0))
    params[key] = base
    params.update()
    expected = (fd[0] - fd[1]) / (2 * h)           # d / d(scale of the intensity)
    ours = mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": "bvh"})
    grads = []
    for s in range(4):
        scale = mi.Float(1.0)
        dr.enable_grad(scale)
        params[key] = base * scale
        params.update()
        img = mi.render(scene, params, integrator=ours, spp=2048, seed=10 + s)
        dr.forward(scale)
        grads.append(np.array(dr.grad(img)).sum(axis=(0, 1)))
    params[key] = base
    params.update()
    g = np.mean(grads, axis=0)
    se = np.std(grads, axis=0, ddof=1) / 2.0
    assert np.all(np.abs(g - expected)[:3] < 5 * se[:3] + 0.01 * np.abs(expected[:3])), \
        (g, expected, se)
    assert np.all(expected[:3] > 0)


def test_bad_light_sampler_is_one_line():
    with pytest.raises(Exception) as info:
        mi.load_dict({"type": "path_ref", "light_sampler": "octree"})
    msg = str(info.value)
    assert "light_sampler" in msg and "octree" in msg and "bvh" in msg


def test_scene_without_bounded_lights_and_without_lights():
    """Only an environment: the choice is the environment (pmf 1); no
    emitter at all: a black image, not an error."""
    sky = {"type": "scene", "sky": {"type": "constant"},
           "floor": {"type": "rectangle", "bsdf": {"type": "lambert"}},
           "sensor": {"type": "perspective", "to_world": T().look_at(origin=[0, 0, 3],
                                                                       target=[0, 0, 0],
                                                                       up=[0, 1, 0]),
                      "film": {"type": "hdrfilm", "width": 8, "height": 8}}}
    ours = mi.load_dict({"type": "path_ref", "max_depth": 2, "light_sampler": "bvh"})
    img = np.array(mi.render(mi.load_dict(sky), integrator=ours, spp=64))
    ref = np.array(mi.render(mi.load_dict(sky), integrator=mi.load_dict(
        {"type": "path_ref", "max_depth": 2}), spp=64))
    assert abs(img.mean() - ref.mean()) < 0.02 * ref.mean()
    del sky["sky"]
    img = np.array(mi.render(mi.load_dict(sky), integrator=ours, spp=4))
    assert np.all(img == 0)

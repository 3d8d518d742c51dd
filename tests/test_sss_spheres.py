"""Subsurface methods against the random walk on spheres of several sizes
(issue 14 part 4): "spheres of several radii (relative to mfp) under a
directional light, each method's error printed and bounded by what you
measured".

Ground truth: path_ref's random walk (``method = random_walk``), fixed
seeds.  Compared with it: ``deferred`` with ``sss`` = none, screen_space,
preintegrated, and path_ref with ``method = burley``.  The scene: a
sphere of radius 1 with mfp 1 / (R / mfp) (grey), albedo ALBEDO, boundary
ior 1.4 with roughness 1 (a delta light reaches the walk only by
next-event estimation at a rough boundary; roughness 1 keeps its noise
low), one directional light from the upper right front, seen from the
front at RES x RES pixels, no environment (the background is black).

Two errors per method and size, both against the reference image R:

- mean error  e_mean  = |sum I / sum R - 1|: the relative error of the
  sphere's mean radiance (sums over the pixels and the three channels;
  outside the sphere both are 0).
- shape error e_shape = sum |B(I) / sum I - B(R) / sum R|, B = BLOCK x BLOCK
  box sums (the images on a coarser grid, so that the reference's noise
  stays small next to the errors): the rel. L1 distance of the two images
  after normalising each to sum 1; 0 = the same light distribution, 2 =
  disjoint.

Noise, from independent seeds: se_mean, the standard error of sum R / its
mean from the spread of REF_SEEDS renders; noise_shape = 1/2 sum
|B(a)/sum a - B(b)/sum b| for the means a, b of the even and odd renders
(the rel. L1 noise of R itself).  Burley gets the same two figures from
its own BURLEY_SEEDS renders; deferred is deterministic.

Each figure must equal the one measured (MEASURED) within
Z_MAX (1 + e) hypot(se) (mean) or SHAPE_Z hypot(noise) (shape), both ways,
so that a method that gets better shows too (update the table then).
Run ``python tests/test_sss_spheres.py [seed_base]`` to print the table
from other seeds (the spread between seed sets is what the margins cover).
"""
from __future__ import annotations

import sys
import time

import numpy as np
import pytest

#: Sphere radius / mean free path: 0.5 (light goes through it, the dark
#: side glows), 2 and 8 (the profile as wide as the terminator band), 32
#: (a thick medium: every method converges to the surface it stands for).
SIZES = (0.5, 2.0, 8.0, 32.0)
ALBEDO = (0.8, 0.6, 0.4)
IOR, ROUGHNESS = 1.4, 1.0
RES = 32
BLOCK = 2
REF_SEEDS, REF_SPP = 4, 1024          # the walk: 4096 spp per pixel
BURLEY_SEEDS, BURLEY_SPP = 2, 512
DEFERRED_SPP = 4
MAX_DEPTH = 128
DIRECTION = [-1.0, -0.3, -0.6]       # light travels toward -x: lit from the right front
IRRADIANCE = 2.0

METHODS = ("none", "screen_space", "preintegrated", "burley")

#: Standard errors of the mean figure allowed (both ways).
Z_MAX = 4.0
#: Reference noises (rel. L1) the shape figure may move (both ways).
#: Measured: the shape figures of two independent seed sets (bases 0 and
#: 5000) differ by at most 0.17 x noise_shape (0.0047 for none at R/mfp 8;
#: the reference's noise moves its distance to a biased image only to
#: second order), the mean figures by at most 1.3 se (Burley at 0.5: 0.668
#: and 0.688); the margins are 3x those spreads.
SHAPE_Z = 0.5

#: Measured (seed base 0): {size: {method: (e_mean, e_shape)}}.
MEASURED = {
    0.5: {"none": (4.7229, 0.5258), "screen_space": (4.7158, 0.4520),
          "preintegrated": (3.9868, 0.2682), "burley": (0.6676, 0.1937)},
    2.0: {"none": (2.2079, 0.3442), "screen_space": (2.2062, 0.2633),
          "preintegrated": (2.0804, 0.1985), "burley": (0.8996, 0.1168)},
    8.0: {"none": (1.9190, 0.1446), "screen_space": (1.9189, 0.1393),
          "preintegrated": (1.9351, 0.1268), "burley": (1.1926, 0.0576)},
    32.0: {"none": (2.1346, 0.1267), "screen_space": (2.1346, 0.1292),
           "preintegrated": (2.1367, 0.1283), "burley": (1.4006, 0.0754)},
}


def _scene(integrator, size, method="random_walk", res=RES):
    import mitsuba as mi
    mfp = 1.0 / size
    bsdf = {"type": "subsurface", "albedo": {"type": "rgb", "value": list(ALBEDO)},
            "mfp": {"type": "rgb", "value": [mfp] * 3}, "ior": IOR, "roughness": ROUGHNESS,
            "method": method}
    return mi.load_dict({
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 34,
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 1},
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0],
                                                            up=[0, 1, 0])},
        "obj": {"type": "sphere", "radius": 1.0, "bsdf": bsdf},
        "sun": {"type": "directional_light", "direction": DIRECTION, "irradiance": IRRADIANCE}})


def _render(scene, spp, seed):
    import mitsuba as mi
    return np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)


def _blocks(img):
    h, w, c = img.shape
    return img.reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK, c).sum(axis=(1, 3))


def shape_distance(a, b):
    """sum |B(a) / sum a - B(b) / sum b| (see the module docstring)."""
    return float(np.abs(_blocks(a) / a.sum() - _blocks(b) / b.sum()).sum())


def _noise(imgs):
    """(se of the mean's sum / its value, rel. L1 noise of the mean)."""
    sums = np.array([i.sum() for i in imgs])
    se = float(sums.std(ddof=1) / np.sqrt(len(sums)) / sums.mean())
    a, b = np.mean(imgs[::2], axis=0), np.mean(imgs[1::2], axis=0)
    return se, 0.5 * shape_distance(a, b)


def measure(seed_base=0):
    """{size: {"ref": (se, noise), method: (e_mean, e_shape, se, noise,
    seconds)}} for every size and method; also the reference's seconds."""
    out = {}
    for size in SIZES:
        walk = _scene({"type": "path_ref", "max_depth": MAX_DEPTH}, size)
        t = time.perf_counter()
        imgs = [_render(walk, REF_SPP, seed_base + s) for s in range(REF_SEEDS)]
        t_ref = time.perf_counter() - t
        ref = np.mean(imgs, axis=0)
        row = {"ref": _noise(imgs) + (t_ref,)}
        for m in METHODS:
            t = time.perf_counter()
            if m == "burley":
                sc = _scene({"type": "path_ref", "max_depth": MAX_DEPTH}, size, "burley")
                got = [_render(sc, BURLEY_SPP, seed_base + 1000 + s) for s in range(BURLEY_SEEDS)]
                se, noise = _noise(got)
                img = np.mean(got, axis=0)
            else:
                sc = _scene({"type": "deferred", "sss": m}, size)
                img, se, noise = _render(sc, DEFERRED_SPP, seed_base), 0.0, 0.0
            secs = time.perf_counter() - t
            row[m] = (abs(img.sum() / ref.sum() - 1.0), shape_distance(img, ref), se, noise,
                      secs, img.sum() / ref.sum())
        out[size] = row
    return out


def table(res):
    lines = ["subsurface spheres vs the random walk (ior %.1f, roughness %.1f, %dx%d, walk %d spp)"
             % (IOR, ROUGHNESS, RES, RES, REF_SEEDS * REF_SPP),
             "%-7s %-9s %-13s %-13s %-13s %-13s" % ("R/mfp", "ref", *METHODS),
             "%-7s %-9s %s" % ("", "se/noise", "  ".join(["mean  shape  "] * 4))]
    for size, row in res.items():
        se, noise, _ = row["ref"]
        cells = ["%.3f %.3f  " % row[m][:2] for m in METHODS]
        lines.append("%-7g %.3f/%.3f %s" % (size, se, noise, " ".join(cells)))
    lines.append("sum I / sum walk: " + "; ".join(
        "R/mfp %g: %s" % (size, " ".join("%s %.2f" % (m, row[m][5]) for m in METHODS))
        for size, row in res.items()))
    return "\n".join(lines)


@pytest.fixture(scope="module")
def measured():
    return measure(0)


def test_error_table(measured, capsys):
    with capsys.disabled():
        print("\n" + table(measured))
    for size, row in measured.items():
        se, noise, _ = row["ref"]
        assert se < 0.01 and noise < 0.06, (size, se, noise)   # the reference resolves


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("method", METHODS)
def test_error_is_the_measured_one(measured, size, method):
    e_mean, e_shape, se, noise = measured[size][method][:4]
    se_ref, noise_ref, _ = measured[size]["ref"]
    want_mean, want_shape = MEASURED[size][method]
    tol_mean = Z_MAX * (1.0 + want_mean) * np.hypot(se_ref, se)
    tol_shape = SHAPE_Z * np.hypot(noise_ref, noise)
    assert abs(e_mean - want_mean) < tol_mean, (size, method, e_mean, want_mean, tol_mean)
    assert abs(e_shape - want_shape) < tol_shape, (size, method, e_shape, want_shape, tol_shape)


# ------------------------------------------------------ the scene in scenes/ ---

@pytest.mark.parametrize("sss", ["none", "screen_space", "preintegrated"])
def test_subsurface_scene_renders_with_each_sss(sss):
    """scenes.subsurface under deferred with each ``sss``: finite, >= 0, the
    film's shape; where the real-time methods differ from
    none, they differ on the subsurface objects only (the floor is
    lambert: screen_space blurs nothing else, preintegrated changes no
    other material)."""
    import mitsuba as mi
    import scenes
    from scenes.make_subsurface_figure import object_mask
    d = scenes.subsurface(res=(32, 16), spp=1)
    imgs = {}
    for s in ("none", sss):
        d["integrator"] = {"type": "deferred", "sss": s}
        imgs[s] = np.array(mi.render(mi.load_dict(d), seed=0), dtype=np.float64)
    img = imgs[sss]
    assert img.shape == (16, 32, 3) and np.all(np.isfinite(img)) and img.min() >= 0
    assert img.max() > 0
    diff = np.abs(img - imgs["none"]).max(axis=2)
    mask = object_mask(mi.load_dict(d))
    if sss != "none":
        assert diff[mask].max() > 1e-3                     # the method does something
    # off the objects, 3 pixels away from them in x and y (the film's
    # default gaussian filter reaches 2 pixels; the mask is of pixel
    # centres, an object may cover part of a pixel beside it)
    near = mask.copy()
    for _ in range(3):
        for ax in (0, 1):
            near = near | np.roll(near, 1, ax) | np.roll(near, -1, ax)
    assert diff[~near].max() < 1e-5


def test_subsurface_scene_bad_method():
    import scenes
    with pytest.raises(ValueError, match="'method' = 'dipole'.*random_walk, burley"):
        scenes.subsurface(method="dipole")


if __name__ == "__main__":
    sys.path.insert(0, __import__("os").path.dirname(__import__("os").path.dirname(
        __import__("os").path.abspath(__file__))))
    import shading
    shading.set_variant("llvm_ad_rgb")
    shading.register()
    base = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    t0 = time.perf_counter()
    r = measure(base)
    print(table(r))
    print("MEASURED = {")
    for size, row in r.items():
        print("    %r: {%s}," % (size, ", ".join('"%s": (%.4f, %.4f)' % (m, *row[m][:2])
                                           for m in METHODS)))
    print("}")
    print("noise: " + "; ".join(
        "%g: ref se %.4f noise %.4f, burley se %.4f noise %.4f"
        % (s, *row["ref"][:2], *row["burley"][2:4]) for s, row in r.items()))
    print("seconds: %.1f" % (time.perf_counter() - t0))

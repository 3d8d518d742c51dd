"""Denoised path tracing (shading/tools/denoise.py, ``render --denoise``).

References no one here wrote: the denoiser itself is Intel Open Image
Denoise (the optional package pyoidn: the tests that run it skip with a
message where it is missing; .ci/run installs it); the auxiliary images
are checked against closed forms (a Lambert plane's albedo is its
reflectance, a mirror's the product of the reflectances it chains, the
sky's its clamped radiance), and the denoised frames against a converged
path_ref render of the same scene.
"""
from __future__ import annotations

import sys

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from shading import cli
from shading.tools import denoise as D
from shading.tools import render as R

needs_oidn = pytest.mark.skipif(not D.available(), reason="pyoidn (Open Image Denoise) is not "
                                "installed: pip install 'shading[denoise]'")

T = mi.ScalarTransform4f


def _plane_scene(bsdf, env=0.0, res=16, mirror=None):
    """A camera looking straight down at a large plane (its whole frame);
    with ``mirror``, a camera at 45 degrees above a mirror floor that
    reflects a vertical wall of ``bsdf``."""
    d = {"type": "scene",
         "sensor": {"type": "perspective", "fov": 20,
                    "to_world": T().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                    "sampler": {"type": "independent", "sample_count": 4},
                    "film": {"type": "hdrfilm", "width": res, "height": res,
                             "rfilter": {"type": "box"}}},
         "plane": {"type": "rectangle", "to_world": T().scale(20), "bsdf": bsdf}}
    if mirror is not None:
        d["sensor"]["to_world"] = T().look_at(origin=[0, -5, 5], target=[0, 0, 0], up=[0, 0, 1])
        d["sensor"]["fov"] = 5
        d["plane"]["bsdf"] = mirror
        d["wall"] = {"type": "rectangle", "bsdf": bsdf,
                     "to_world": T().translate([0, 20, 0]).rotate([1, 0, 0], 90).scale(200)}
    if env:
        d["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": env}}
    return mi.load_dict(d)


def test_features_closed_forms():
    rho = [0.7, 0.3, 0.2]
    lam = {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho}}
    albedo, normal = D.features(_plane_scene(lam), spp=2)
    assert albedo.shape == (16, 16, 3) and normal.shape == (16, 16, 3)
    # cosine-sampled Lambert: every BSDF sample's weight is rho exactly
    np.testing.assert_allclose(albedo, np.broadcast_to(rho, albedo.shape), atol=1e-6)
    np.testing.assert_allclose(normal, np.broadcast_to([0, 0, 1], normal.shape), atol=1e-6)
    # a smooth conductor (delta) reflecting the Lambert wall: the chain's
    # product, the wall's normal (facing the mirror: -y)
    k = [0.9, 0.8, 0.5]
    mirror = {"type": "conductor", "material": "none",
              "specular_reflectance": {"type": "rgb", "value": k}}
    albedo, normal = D.features(_plane_scene(lam, mirror=mirror), spp=1)
    c = albedo[8, 8]
    np.testing.assert_allclose(c, np.array(k) * np.array(rho), rtol=1e-5)
    np.testing.assert_allclose(normal[8, 8], [0, -1, 0], atol=1e-5)
    # the sky seen directly: its radiance clamped to [0, 1], no normal
    sky = mi.load_dict({"type": "scene", "sensor": _plane_scene(lam).sensors()[0],
                        "env": {"type": "constant", "radiance": {"type": "rgb",
                                                                 "value": [0.25, 3.0, 0.5]}}})
    albedo, normal = D.features(sky, spp=1)
    np.testing.assert_allclose(albedo[0, 0], [0.25, 1.0, 0.5], atol=1e-6)
    assert np.all(normal == 0)


def test_features_of_a_metal_average_its_directional_albedo():
    """A rough conductor seen head-on: the mean of the sample weights is
    the directional albedo, which Mitsuba's own roughconductor gives as
    the mean of f cos / pdf too; here checked against an independent
    quadrature of the same BSDF's eval (Mitsuba's C++)."""
    bsdf = {"type": "roughconductor", "alpha": 0.4, "material": "Au"}
    albedo, _ = D.features(_plane_scene(bsdf, res=32), spp=64, seed=3)
    got = albedo.reshape(-1, 3).mean(axis=0)
    b = mi.load_dict(bsdf)
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(0, 0, 1)
    n = 512
    u, v = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)
    ct, phi = u.ravel(), 2 * np.pi * v.ravel()
    st = np.sqrt(1 - ct ** 2)
    wo = mi.Vector3f(st * np.cos(phi), st * np.sin(phi), ct)
    si_n = dr.zeros(mi.SurfaceInteraction3f, n * n)
    si_n.wi = mi.Vector3f(0, 0, 1)
    f = np.array(b.eval(mi.BSDFContext(), si_n, wo))       # includes the cosine
    expect = f.mean(axis=1) * 2 * np.pi if f.shape[0] == 3 else f.mean(axis=0) * 2 * np.pi
    # 32 x 32 x 64 samples: the mean's standard error is ~0.1 %
    np.testing.assert_allclose(got, expect, rtol=0.01)


def test_bad_input_is_one_line():
    img = np.ones((4, 5, 3), np.float32)
    with pytest.raises(ValueError, match="color has shape"):
        D.denoise(np.ones((4, 5)))
    with pytest.raises(ValueError, match="quality"):
        D.denoise(img, quality="best")
    bad = img.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="1 non-finite"):
        D.denoise(bad)
    with pytest.raises(ValueError, match="albedo has size 3x4"):
        D.denoise(img, np.ones((4, 3, 3)))
    with pytest.raises(ValueError, match="normal needs albedo"):
        D.denoise(img, None, img)
    with pytest.raises(ValueError, match="spp"):
        D.features(_plane_scene({"type": "diffuse"}), spp=0)


def test_missing_package_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyoidn", None)       # import pyoidn -> ImportError
    assert not D.available()
    with pytest.raises(D.DenoiserUnavailable, match=r"pip install 'shading\[denoise\]'"):
        D.denoise(np.ones((4, 4, 3), np.float32))
    code = cli.main(["render", "--variant", "llvm_ad_rgb", "--no-progress", "--spp", "1",
                     "-r", "8", "--denoise", "-o", "/nonexistent/x.exr"])
    out, err = capsys.readouterr()
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "pyoidn" in lines[0]


def test_box_filter_loading(tmp_path):
    """render --denoise loads every film with a box filter: a builder, a
    dict, an XML file (Mitsuba's default is a splatted Gaussian)."""
    import scenes
    xml = tmp_path / "g.xml"
    xml.write_text("""<scene version="3.0.0">
      <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
      <integer name="height" value="8"/><rfilter type="gaussian"/></film></sensor>
      <shape type="sphere"/></scene>""")
    for spec in ("cornell_pbr", scenes.cornell_pbr(res=8), str(xml)):
        plain = R.load_scene(spec, resolution=(8, 8), spp=1)
        boxed = R.load_scene(spec, resolution=(8, 8), spp=1, box_filter=True)
        assert not plain.sensors()[0].film().rfilter().is_box_filter()
        assert boxed.sensors()[0].film().rfilter().is_box_filter()
    with pytest.raises(R.SceneError, match="box filter"):
        R.load_scene(plain, box_filter=True)


def _cornell(res, filter_box=True):
    import scenes
    d = scenes.cornell_pbr(res=res)
    if filter_box:
        d = R.with_box_filter(d)
    return mi.load_dict(d)


@needs_oidn
def test_denoising_reaches_more_samples_in_less_work():
    """cornell_pbr at 128^2 (the issue's goal): 4 spp + Open Image Denoise
    against 16 raw spp (FLIP to a 1024-spp path_ref reference): the
    denoised frame is closer (measured: 0.064-0.068 against 0.076; the raw
    4 spp 0.104).  (At 64^2 it is not: 0.086 against 0.077, too little
    image for the network.)"""
    from shading.tools.bench import metrics
    scene = _cornell(128)
    pt = mi.load_dict({"type": "path_ref", "max_depth": 8})
    ref = np.array(mi.render(scene, integrator=pt, spp=1024, seed=1))
    raw4 = np.array(mi.render(scene, integrator=pt, spp=4, seed=2))
    raw16 = np.array(mi.render(scene, integrator=pt, spp=16, seed=3))
    a, n = D.features(scene, spp=4, seed=4)
    for albedo, normal in ((None, None), (a, n)):
        den = D.denoise(raw4, albedo, normal)
        assert den.shape == raw4.shape and np.isfinite(den).all() and den.min() >= 0
        f4, f16, fd = (metrics.flip(x, ref) for x in (raw4, raw16, den))
        assert fd < f16 < f4, (fd, f16, f4)
        # the mean is kept (the denoiser moves light, it does not make it)
        assert abs(den.mean() / ref.mean() - 1) < 0.03


@needs_oidn
def test_splatting_filter_defeats_the_denoiser():
    """The why of issue 28's first trial: with Mitsuba's default Gaussian
    filter the noise is correlated between pixels and the denoiser leaves
    it (the output within 1 % of the input); with a box filter it changes
    the image by more than 10 % (measured: 0.35 % against 17 % at 128^2)."""
    pt = mi.load_dict({"type": "path_ref", "max_depth": 8})
    for box, lo, hi in ((False, 0.0, 0.01), (True, 0.10, 1.0)):
        img = np.array(mi.render(_cornell(64, box), integrator=pt, spp=4, seed=5))
        change = np.abs(D.denoise(img) - img).mean() / img.mean()
        assert lo <= change <= hi, (box, change)


@needs_oidn
def test_rgba_and_cli(tmp_path, capsys):
    img = np.random.default_rng(0).uniform(0, 1, (8, 8, 4)).astype(np.float32)
    out = D.denoise(img)
    assert out.shape == (8, 8, 4) and np.array_equal(out[..., 3], img[..., 3])
    exr = tmp_path / "d.exr"
    code = cli.main(["render", "cornell_pbr", "--variant", "llvm_ad_rgb", "--no-progress",
                     "--spp", "2", "-r", "16", "--denoise", "-o", str(exr)])
    out_text = capsys.readouterr().out
    assert code == 0 and exr.is_file() and "denoised by" in out_text


def test_recommend_tries_denoising_where_it_can(monkeypatch):
    """recommend's denoised ladder: on a box-filtered film it runs (path_ref
    inside the denoised integrator, doubling spp); on a splatting film, or
    without pyoidn, it says why in one sentence and renders nothing."""
    from types import SimpleNamespace
    import scenes
    from shading.tools.recommend import search
    for box, have in ((True, True), (False, True), (True, False)):
        monkeypatch.setattr(D, "available", lambda have=have: have)
        d = scenes.cornell_pbr(res=8)
        scene = mi.load_dict(R.with_box_filter(d) if box else d)
        ran = []

        def run(label, integ, spp, ms_label, ms, sss_method=None):
            ran.append((label, integ, spp))
            return {"flip": 1.0 / spp}
        S = SimpleNamespace(max_depth=3, metric="flip", run=run, done=lambda c: c["flip"] < 0.3,
                            scene=lambda ms, sss_method=None: scene, denoised_note="unset")
        search.search_denoised(S, None)
        if box and have:
            assert S.denoised_note is None
            assert [r[2] for r in ran] == [1, 2, 4]
            assert ran[0][1]["type"] == "denoised" and ran[0][1]["aux"] == "albedo_normal"
            assert ran[0][1]["integrator"] == {"type": "path_ref", "max_depth": 3}
        else:
            assert ran == []
            assert S.denoised_note.startswith("not tried: ")
            assert ("pyoidn" if not have else "splats") in S.denoised_note

"""shading.fit and ``python -m shading fit``: parameters are recovered from
targets rendered at known values; errors are one-line ``ValueError``s.

Scenes: :func:`scenes.fit_sphere` (a ``pbr`` sphere under a patchy
environment, ``path_ref`` integrator).  Targets are rendered at high spp
with the same integrator, so the only error left is that of the optimiser
and of the noise of its low-spp gradients.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import shading
import mitsuba as mi

import scenes
from shading.tools import fit as F

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BC, RO, ME = "sphere.bsdf.base_color.value", "sphere.bsdf.roughness.value", \
    "sphere.bsdf.metallic.value"
TRUTH = {BC: (0.7, 0.3, 0.2), RO: 0.35, ME: 0.6}
#: The issue's accuracy for the sphere's material.
MATERIAL_TOL = 0.02
TARGET_SPP = 512


def _targets(scene_dict, spp=TARGET_SPP):
    scene = mi.load_dict(scene_dict)
    return [F.render(scene, sensor=i, spp=spp, seed=1000 + i)
            for i in range(len(scene.sensors()))]


# ---------------------------------------------------------------------------
# Accuracy
# ---------------------------------------------------------------------------

@pytest.mark.slow
def test_recovers_base_color_roughness_metallic():
    """From (0.3, 0.3, 0.3) / 0.8 / 0.1, two views: every value within 0.02."""
    d = scenes.fit_sphere(TRUTH[BC], TRUTH[RO], TRUTH[ME], res=32, views=2)
    targets = _targets(d)
    lr = 0.05
    result = F.fit(mi.load_dict(d), targets, {BC: 0.3, RO: 0.8, ME: 0.1}, iters=200,
                   lr={BC: lr, RO: lr, ME: 3 * lr}, lr_decay=0.05, spp=8, progress=False)
    for key, truth in TRUTH.items():
        err = np.abs(result.values[key] - np.asarray(truth)).max()
        assert err < MATERIAL_TOL, (key, result.values[key], truth)
    assert result.loss[-1] < 0.5 * result.loss[0]
    assert result.nonfinite_total == 0
    assert len(result.trajectories[RO]) == 201


@pytest.mark.slow
def test_recovers_albedo_texture_from_four_views():
    """An 8x4 random albedo texture on the sphere, four views around it:
    stated error RMSE < 0.05 over the texels (measured 0.028), and the
    start (0.5 everywhere) is ~5x worse."""
    tex = np.random.default_rng(3).uniform(0.1, 0.9, size=(4, 8, 3)).astype(np.float32)
    d = scenes.fit_sphere(roughness=0.5, metallic=0.0, views=4, res=24, base_color_texture=tex)
    targets = _targets(d, spp=256)
    key = "sphere.bsdf.base_color.data"
    result = F.fit(mi.load_dict(d), targets, {key: 0.5}, iters=100, lr=0.03, lr_decay=0.2,
                   spp=4, progress=False)
    fitted = result.values[key]
    assert fitted.shape == tex.shape
    rmse = float(np.sqrt(np.mean((fitted - tex) ** 2)))
    rmse0 = float(np.sqrt(np.mean((0.5 - tex) ** 2)))
    assert rmse < 0.05, rmse
    assert rmse < 0.25 * rmse0, (rmse, rmse0)
    # The trajectory of a texture records its per-channel mean.
    assert np.asarray(result.trajectories[key][0]).shape == (3,)


def test_single_parameter_converges_fast():
    """Base colour alone from 16x16 targets: a quick check of the loop."""
    d = scenes.fit_sphere(res=16, views=1, max_depth=2)
    targets = _targets(d, spp=128)
    result = F.fit(mi.load_dict(d), targets, {BC: [0.2, 0.6, 0.6]}, iters=40, lr=0.05,
                   lr_decay=0.2, spp=4, progress=False)
    assert np.abs(result.values[BC] - TRUTH[BC]).max() < 0.05, result.values[BC]
    assert result.loss[-1] < 0.5 * result.loss[0]  # the rest is 4-spp noise


# ---------------------------------------------------------------------------
# Clamping and the NaN guard
# ---------------------------------------------------------------------------

def test_valid_range_table():
    assert F.parameter_name("obj.bsdf.base_color.data") == "base_color"
    assert F.parameter_name("sphere.bsdf.roughness.value") == "roughness"
    assert F.parameter_name("light.position") == "position"
    assert F.valid_range("sphere.bsdf.metallic.value") == (0.0, 1.0)
    assert F.valid_range("l.intensity.value")[0] == 0.0
    assert F.valid_range("l.position") == (-np.inf, np.inf)


def _closed(rng):
    lo, hi = rng
    return (-np.inf if lo is None else float(lo), np.inf if hi is None else float(hi))


def test_every_range_fit_uses_is_a_plugins_own():
    """fit clamps by the ranges the plugins declare, nothing else: each name
    fit knows is declared by at least one plugin, every plugin declaring it
    agrees, and a plugin's own validation reads the same table."""
    import plugins
    declared = plugins.declared_ranges()
    table = F.ranges()
    assert {"base_color", "roughness", "metallic", "exponent", "intensity", "radiance",
            "irradiance", "reflectance"} <= set(table)
    for name, rng in table.items():
        owners = [p for p, t in declared.items() if name in t]
        assert owners, name
        for p in owners:
            assert _closed(declared[p][name]) == rng, (name, p)
    for plugin, t in declared.items():
        for name in t:
            assert name in table, (plugin, name)
    assert F.valid_range("s.bsdf.exponent.value") == _closed(declared["phong"]["exponent"])
    assert F.valid_range("s.emitter.radiance.value") == _closed(declared["area_light"]["radiance"])


def test_conflicting_plugin_ranges_are_an_error(monkeypatch):
    import plugins
    monkeypatch.setitem(plugins.MITSUBA_RANGES, "principled",
                        dict(plugins.MITSUBA_RANGES["principled"], roughness=(0.0, 2.0)))
    with pytest.raises(RuntimeError) as e:
        plugins.parameter_ranges()
    assert "roughness" in str(e.value) and "principled" in str(e.value)


def test_plugin_validation_reads_its_range_table(monkeypatch):
    import plugins.bsdfs.lambert as lambert
    with pytest.raises(Exception) as e:
        mi.load_dict({"type": "lambert", "reflectance": 1.5})
    assert "reflectance" in str(e.value) and "[0.0, 1.0]" in str(e.value)
    monkeypatch.setitem(lambert.RANGES, "reflectance", (0.0, 2.0))
    mi.load_dict({"type": "lambert", "reflectance": 1.5})  # now allowed


def test_parameters_are_clamped_to_their_range():
    """A huge learning rate pushes roughness and metallic out of [0, 1]
    on the first step: they stay inside (within BOUNDARY_MARGIN)."""
    d = scenes.fit_sphere(res=8, views=1)
    targets = _targets(d, spp=16)
    result = F.fit(mi.load_dict(d), targets, {RO: 0.9, ME: 0.05, BC: 0.5}, iters=3,
                   lr=10.0, spp=1, progress=False)
    for traj in result.trajectories.values():
        arr = np.array(traj)
        assert np.all(arr >= F.BOUNDARY_MARGIN - 1e-7) and np.all(arr <= 1 - F.BOUNDARY_MARGIN + 1e-7)


def test_nonfinite_gradients_are_zeroed_and_counted():
    """NaN/Inf gradient components are zeroed and counted: the Adam step
    then leaves those components (and only those) where they were.
    (Mitsuba's integrators already drop non-finite pixel adjoints, so a
    NaN target pixel does not produce one; the guard is tested directly.)"""
    import drjit as dr
    opt = mi.ad.Adam(lr=0.1)
    opt["x"] = mi.Float([0.5, 0.5, 0.5, 0.5])
    dr.set_grad(opt["x"], mi.Float([np.nan, 1.0, np.inf, -np.inf]))
    assert F.zero_nonfinite_gradients(opt, ["x"]) == {"x": 3}
    opt.step()
    x = np.array(opt["x"])
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x[[0, 2, 3]], 0.5)
    assert x[1] < 0.5


# ---------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small():
    d = scenes.fit_sphere(res=8, views=2)
    return d, [np.zeros((8, 8, 3), np.float32)] * 2


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_unknown_key_lists_differentiable_keys(small):
    d, targets = small
    with pytest.raises(F.UnknownParameterError) as e:
        F.fit(mi.load_dict(d), targets, ["sphere.bsdf.rougness.value"], iters=1,
              progress=False)
    msg = _one_line(e)
    assert "rougness" in msg and RO in msg and BC in msg


def test_non_differentiable_key(small):
    d, targets = small
    with pytest.raises(F.NonDifferentiableParameterError) as e:
        F.fit(mi.load_dict(d), targets, ["view0.film.size"], iters=1, progress=False)
    assert "not differentiable" in _one_line(e) and RO in str(e.value)


def test_target_size_must_match_film(small):
    d, _ = small
    with pytest.raises(F.TargetError) as e:
        F.fit(mi.load_dict(d), [np.zeros((8, 8, 3)), np.zeros((9, 8, 3))], [RO], iters=1,
              progress=False)
    assert "8x9" in _one_line(e) and "8x8" in str(e.value)
    with pytest.raises(F.TargetError):
        F.fit(mi.load_dict(d), [np.zeros((8, 8, 3))], [RO], iters=1, progress=False)


def test_errors_are_value_errors():
    for cls in (F.UnknownParameterError, F.NonDifferentiableParameterError, F.TargetError):
        assert issubclass(cls, ValueError)


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------

def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "shading", "fit"] + list(args),
                          cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def cli_case(tmp_path_factory):
    """An XML scene (one sensor, 12x12) and its target EXR."""
    from shading.tools import imageio
    tmp = tmp_path_factory.mktemp("fitcli")
    xml = tmp / "sphere.xml"
    xml.write_text("""<scene version="3.0.0">
  <integrator type="path_ref"><integer name="max_depth" value="2"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="33"/>
    <transform name="to_world"><lookat origin="0,0,4" target="0,0,0" up="0,1,0"/></transform>
    <film type="hdrfilm"><integer name="width" value="12"/><integer name="height" value="12"/>
      <rfilter type="box"/></film>
    <sampler type="independent"/>
  </sensor>
  <shape type="sphere" id="sphere">
    <bsdf type="pbr"><rgb name="base_color" value="0.7,0.3,0.2"/>
      <float name="roughness" value="0.4"/></bsdf>
  </shape>
  <emitter type="point_light"><point name="position" x="2" y="2" z="3"/>
    <rgb name="intensity" value="20"/></emitter>
  <emitter type="constant"><rgb name="radiance" value="0.2"/></emitter>
</scene>
""")
    target = F.render(str(xml), spp=128)
    imageio.write_exr(str(tmp / "target.exr"), target)
    imageio.write_exr(str(tmp / "small.exr"), target[:10])
    return tmp


def test_cli_writes_all_outputs(cli_case):
    out = cli_case / "out"
    r = _cli(str(cli_case / "sphere.xml"), "--target", str(cli_case / "target.exr"),
             "--param", BC + "=0.4", "--param", RO, "--iters", "6", "--spp", "2",
             "--lr", "0.05", "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in ("params.json", "loss.csv", "loss.png", "render.exr", "render.png"):
        assert (out / name).is_file(), name
    params = json.loads((out / "params.json").read_text())
    assert set(params) == {BC, RO}
    assert len(params[BC]) == 3 and isinstance(params[RO], float)
    rows = (out / "loss.csv").read_text().strip().splitlines()
    assert rows[0].split(",")[:3] == ["iteration", "loss", BC + "[0]"]
    assert len(rows) == 1 + 6


@pytest.mark.parametrize("args, expect", [
    (["--param", "sphere.bsdf.nope.value"], "unknown parameter"),
    (["--param", "ao_is_not_here=abc"], "not a number"),
    (["--param", RO, "--environment", "sky.exr"], "only a glTF asset takes one"),
    (["--param", RO, "--exposure", "inf"], "--exposure inf"),
], ids=["unknown", "bad-init", "environment-xml", "exposure"])
def test_cli_errors_are_one_line(cli_case, args, expect):
    r = _cli(str(cli_case / "sphere.xml"), "--target", str(cli_case / "target.exr"),
             "--iters", "1", "--no-progress", "--out", str(cli_case / "err"), *args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0], r.stderr
    if expect == "unknown parameter":
        assert BC in lines[0]  # lists what is allowed


def test_cli_target_size_and_nondifferentiable(cli_case):
    r = _cli(str(cli_case / "sphere.xml"), "--target", str(cli_case / "small.exr"),
             "--param", RO, "--iters", "1", "--no-progress", "--out", str(cli_case / "e2"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "12x10" in r.stderr and "12x12" in r.stderr
    r = _cli(str(cli_case / "sphere.xml"), "--target", str(cli_case / "target.exr"),
             "--param", "sphere.bsdf.ao.value", "--iters", "1", "--no-progress",
             "--out", str(cli_case / "e3"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "not differentiable" in r.stderr and RO in r.stderr


def test_cli_texture_goes_beside_params_json(cli_case):
    """A fitted texture is an EXR beside params.json, which holds its file,
    shape and statistics (never its texels); --resolution sets the film
    (a target of another size is refused in one line)."""
    from shading.tools import imageio
    tmp = cli_case
    tex = np.full((8, 8, 3), 0.5, dtype=np.float32)
    imageio.write_exr(str(tmp / "albedo.exr"), tex)
    xml = (tmp / "sphere.xml").read_text().replace(
        '<rgb name="base_color" value="0.7,0.3,0.2"/>',
        '<texture type="bitmap" name="base_color"><string name="filename" value="%s"/>'
        '<boolean name="raw" value="true"/></texture>' % (tmp / "albedo.exr"))
    (tmp / "textured.xml").write_text(xml)
    key = "sphere.bsdf.base_color.data"
    out = tmp / "tex_out"
    r = _cli(str(tmp / "textured.xml"), "--target", str(tmp / "target.exr"), "--param", key,
             "--iters", "3", "--spp", "2", "--lr", "0.05", "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    params = json.loads((out / "params.json").read_text())
    entry = params[key]
    assert entry["file"] == key + ".exr" and entry["shape"] == [8, 8, 3]
    assert 0.0 <= entry["min"] <= entry["mean"] <= entry["max"] <= 1.0
    fitted = imageio.read_rgb(str(out / entry["file"]))
    assert fitted.shape == (8, 8, 3)
    assert fitted.mean() == pytest.approx(entry["mean"], rel=1e-5)
    assert (out / "params.json").stat().st_size < 1000
    bad = _cli(str(tmp / "sphere.xml"), "--target", str(tmp / "target.exr"), "--param", RO,
               "--iters", "1", "--resolution", "16", "--no-progress", "--out", str(tmp / "r"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_the_scene_s_own_differentiable_integrator_is_the_one_fitted_through():
    """deferred and path_ref (plugins subclassing mitsuba.ad's ADIntegrator)
    are used as the scene has them, settings and all; Mitsuba's C++
    ``path`` is not differentiable, so a path_ref of its depth stands in."""
    for integ in ({"type": "deferred", "ibl_specular": "split_sum"},
                  {"type": "path_ref", "max_depth": 3}):
        d = scenes.fit_sphere(res=8)
        d["integrator"] = integ
        scene = mi.load_dict(d)
        assert F.gradient_integrator(scene) is scene.integrator(), integ
    d = scenes.fit_sphere(res=8)
    d["integrator"] = {"type": "path", "max_depth": 5}
    stand_in = F.gradient_integrator(mi.load_dict(d))
    assert type(stand_in).__name__ == "PathRefIntegrator" and "max_depth=5" in str(stand_in)

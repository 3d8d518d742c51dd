"""``python -m shading render``: output files, pass accumulation, seeds,
AOVs, Ctrl-C, and one-line errors for what the user can fix.

Most tests use a tiny scene of Mitsuba built-ins written to tmp_path (so they
run whatever plugins exist); the default-scene test needs the project's
plugins and skips, naming them, while one is missing."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shading
from shading import cli
from shading.tools import imageio
from shading.cli.commands import render as render_cmd
from shading.tools import render

ROOT = Path(__file__).resolve().parents[1]
import scenes  # noqa: E402

VARIANT = "llvm_ad_rgb"

#: A scene of Mitsuba built-ins only: a diffuse sphere on a plane under a
#: point light and a constant sky; box filter, so pixels are independent.
BUILTIN_XML = """<scene version="3.0.0">
    <default name="spp" value="4"/>
    <default name="resx" value="24"/>
    <default name="resy" value="16"/>
    <default name="max_depth" value="4"/>
    <integrator type="path"><integer name="max_depth" value="$max_depth"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world"><lookat origin="0, 1, 4" target="0, 0.3, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/><integer name="height" value="$resy"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="sphere"><point name="center" value="0, 0.5, 0"/><float name="radius" value="0.5"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.3, 0.2"/></bsdf></shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="5"/></transform>
        <bsdf type="diffuse"/></shape>
    <emitter type="point"><point name="position" value="1, 3, 2"/><rgb name="intensity" value="10"/></emitter>
    <emitter type="constant"><rgb name="radiance" value="0.3"/></emitter>
</scene>
"""


@pytest.fixture
def builtin_scene(tmp_path):
    path = tmp_path / "builtin.xml"
    path.write_text(BUILTIN_XML)
    return str(path)


def _env():
    env = dict(os.environ)
    env["SHADING_NO_BOOTSTRAP"] = "1"
    return env


def _cli(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "shading", "render", *argv],
                          cwd=str(cwd), env=_env(), capture_output=True, text=True,
                          timeout=300)


def _main(capsys, *argv):
    """Run the CLI in this process; returns (exit code, stdout, stderr)."""
    code = cli.main(["render", "--variant", VARIANT, "--no-progress", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _missing_plugins(name):
    registered = set(shading.register())
    return [p for p in scenes.PLUGINS_USED[name] if p not in registered]


# ---------------------------------------------------------------------------
# Output files
# ---------------------------------------------------------------------------

def test_default_scene_cli_writes_exr_and_png(tmp_path):
    missing = _missing_plugins(scenes.DEFAULT_SCENE)
    assert not missing, "plugins not registered: %s" % ", ".join(missing)
    r = _cli("--spp", "2", "--resolution", "20x12", "--out", "out.exr",
             "--variant", VARIANT, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    channels = imageio.read_exr(str(tmp_path / "out.exr"))
    assert sorted(channels) == ["B", "G", "R"]
    rgb = imageio.read_rgb(str(tmp_path / "out.exr"))
    assert rgb.shape == (12, 20, 3) and rgb.dtype == np.float32
    assert np.all(np.isfinite(rgb)) and rgb.mean() > 0
    png = imageio.read_png(str(tmp_path / "out.png"))
    assert png.shape[:2] == (12, 20)
    # The preview is the Khronos PBR Neutral sRGB encoding of the EXR (the
    # default tone mapper), to 8-bit rounding.
    assert np.abs(png[..., :3] - imageio.tonemap(rgb, 0.0, "neutral")).max() <= 0.5 / 255 + 1e-6
    assert "spp" in r.stdout and "samples/s" in r.stdout


def test_compare_writes_the_comparator_and_the_errors(builtin_scene, tmp_path, capsys):
    """--compare REF.exr: relMSE (and FLIP) printed against a closed form
    (the render against itself x 2: relMSE = mean(x^2 / (4 x^2 + eps))),
    and the HTML comparator beside the output; a reference of another size
    or not an image is one line, before rendering."""
    from shading.tools import viewer
    from shading.tools.bench import metrics
    out = tmp_path / "a.exr"
    assert _main(capsys, builtin_scene, "--spp", "2", "-r", "12x8", "-o", str(out))[0] == 0
    ref = imageio.read_rgb(str(out))
    imageio.write_exr(str(tmp_path / "ref.exr"), 2.0 * ref)
    code, text, _ = _main(capsys, builtin_scene, "--spp", "2", "-r", "12x8", "--seed", "0",
                          "-o", str(tmp_path / "b.exr"), "--compare", str(tmp_path / "ref.exr"))
    assert code == 0
    want = metrics.relmse(ref, 2.0 * ref)
    assert ("relMSE %.4g" % want) in text
    (comp,) = viewer.read_page_data(str(tmp_path / "b.html"))
    assert [im["image"]["w"] for im in comp["images"]] == [12, 12]
    code, _, err = _main(capsys, builtin_scene, "--spp", "1", "-r", "10x8",
                         "-o", str(tmp_path / "c.exr"), "--compare", str(tmp_path / "ref.exr"))
    assert code != 0 and "--compare" in err and "12x8" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "bad.exr").write_text("not an image")
    code, _, err = _main(capsys, builtin_scene, "--compare", str(tmp_path / "bad.exr"))
    assert code != 0 and "cannot read it as an image" in err


def test_default_output_name_is_scene_name(builtin_scene, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = _main(capsys, builtin_scene, "--spp", "1")
    assert code == 0
    assert (tmp_path / "builtin.exr").is_file() and (tmp_path / "builtin.png").is_file()
    assert "1 spp" in out


def test_resolution_overrides_scene(builtin_scene, tmp_path, capsys):
    out = tmp_path / "r.exr"
    assert _main(capsys, builtin_scene, "--spp", "1", "-r", "8", "-o", str(out))[0] == 0
    assert imageio.read_rgb(str(out)).shape == (8, 8, 3)
    assert _main(capsys, builtin_scene, "--spp", "1", "-r", "10x6", "-o", str(out))[0] == 0
    assert imageio.read_rgb(str(out)).shape == (6, 10, 3)


def test_aov_adds_channels(builtin_scene, tmp_path, capsys):
    out = tmp_path / "aov.exr"
    code, _, err = _main(capsys, builtin_scene, "--spp", "2", "--aov", "albedo,depth,nn:sh_normal",
                         "-o", str(out))
    assert code == 0, err
    ch = imageio.read_exr(str(out))
    assert set(ch) == {"R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "depth.T",
                       "nn.X", "nn.Y", "nn.Z"}
    for name, arr in ch.items():
        assert arr.shape == (16, 24) and np.all(np.isfinite(arr)), name
    # The lower half sees the plane or the sphere: depth > 0, unit normals
    # there; the sphere's albedo (0.7, 0.3, 0.2) appears, so channels are not
    # shuffled.
    assert ch["depth.T"][8:].min() > 0
    n = np.sqrt(ch["nn.X"] ** 2 + ch["nn.Y"] ** 2 + ch["nn.Z"] ** 2)
    lower = n[8:]  # pixels on silhouettes average normals: shorter than 1
    assert lower.max() <= 1.0 + 1e-3 and np.mean(np.abs(lower - 1.0) < 0.05) > 0.8
    assert np.isclose(ch["albedo.R"].max(), 0.7, atol=1e-3)
    assert np.isclose(ch["albedo.B"][ch["albedo.R"] > 0.69].max(), 0.2, atol=1e-3)


# ---------------------------------------------------------------------------
# Passes
# ---------------------------------------------------------------------------

def _load(builtin_scene, res=(24, 16)):
    return render.load_scene(builtin_scene, resolution=res)


def test_passes_are_weighted_by_their_spp(builtin_scene):
    scene = _load(builtin_scene)
    images = []
    res = render.render_passes(scene, spp=3, passes=2, seed=5,
                               on_pass=lambda i, s, img: images.append(img))
    assert res["spp"] == 3 and res["passes"] == 2 and not res["interrupted"]
    assert render.split_spp(3, 2) == [2, 1]
    expected = (2 * images[0] + 1 * images[1]) / 3
    assert np.allclose(res["image"], expected, rtol=1e-6, atol=1e-7)


def test_seeds_differ_per_pass(builtin_scene):
    scene = _load(builtin_scene)
    images = []
    res = render.render_passes(scene, spp=4, passes=4, seed=0,
                               on_pass=lambda i, s, img: images.append(img))
    assert len(set(res["seeds"])) == 4
    for i in range(4):
        for j in range(i):
            assert not np.array_equal(images[i], images[j]), (i, j)
    # Neighbouring base seeds share no pass seed; the same seed repeats.
    a = {render.pass_seed(0, i) for i in range(64)}
    b = {render.pass_seed(1, i) for i in range(64)}
    assert not (a & b)
    again = render.render_passes(scene, spp=4, passes=4, seed=0)
    assert np.array_equal(again["image"], res["image"])


def test_two_passes_equal_one_render_of_twice_the_spp(builtin_scene):
    """2 passes of N spp and one mi.render of 2N spp estimate the same image:
    the mean difference, and per-pixel differences, are consistent with the
    noise, which is estimated from the two passes themselves."""
    import mitsuba as mi

    n = 16
    scene = _load(builtin_scene, res=(32, 32))
    passes = []
    res = render.render_passes(scene, spp=2 * n, passes=2, seed=1,
                               on_pass=lambda i, s, img: passes.append(img))
    single = np.array(mi.render(scene, spp=2 * n, seed=999_999), dtype=np.float64)
    two = res["image"].astype(np.float64)
    # Var of a pixel's N-spp estimate: (p1 - p2)^2 / 2 (one degree of freedom);
    # both 2N-spp images then have half of it.
    var_n = (passes[0] - passes[1]) ** 2 / 2.0
    var_diff = var_n / 2.0 + var_n / 2.0
    diff = two - single
    z_mean = diff.mean() / np.sqrt(var_diff.sum()) * diff.size
    assert abs(z_mean) < 4.0, z_mean
    # Per pixel (averaged over many pixels, the 1-dof variance is fine):
    # mean of diff^2 / var_diff is 1 in expectation.
    ratio = (diff ** 2).mean() / var_diff.mean()
    assert 0.7 < ratio < 1.4, ratio


def test_ctrl_c_keeps_finished_passes(builtin_scene, tmp_path, capsys, monkeypatch):
    import mitsuba as mi

    real_render = mi.render
    calls = {"n": 0}

    def render_then_interrupt(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real_render(*args, **kwargs)

    monkeypatch.setattr(mi, "render", render_then_interrupt)
    out = tmp_path / "partial.exr"
    code, _, err = _main(capsys, builtin_scene, "--spp", "8", "--passes", "4", "-o", str(out))
    assert code == 130
    assert "interrupted" in err and "4 of 8 spp" in err
    rgb = imageio.read_rgb(str(out))
    assert np.all(np.isfinite(rgb)) and rgb.mean() > 0
    # Interrupted before any pass finished: nothing written, exit 130.
    calls["n"] = 2
    out2 = tmp_path / "none.exr"
    code, _, _ = _main(capsys, builtin_scene, "--spp", "8", "--passes", "4", "-o", str(out2))
    assert code == 130 and not out2.exists()


# ---------------------------------------------------------------------------
# Errors: one line, exit status 2
# ---------------------------------------------------------------------------

def _one_line_error(err):
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    return lines[0]


def test_missing_file_is_one_line(tmp_path):
    r = _cli(str(tmp_path / "nope.xml"), "--variant", VARIANT, cwd=tmp_path)
    assert r.returncode == 2
    line = _one_line_error(r.stderr)
    assert "nope.xml" in line and "not found" in line


def test_malformed_xml_is_one_line(tmp_path, capsys):
    bad = tmp_path / "broken.xml"
    bad.write_text('<scene version="3.0.0"><shape type="sphere"></scene>')
    code, _, err = _main(capsys, str(bad))
    assert code == 2
    line = _one_line_error(err)
    assert "broken.xml" in line and "mismatch" in line


def test_unknown_plugin_is_one_line(tmp_path, capsys):
    bad = tmp_path / "unknown.xml"
    bad.write_text('<scene version="3.0.0"><shape type="no_such_shape"/></scene>')
    code, _, err = _main(capsys, str(bad))
    assert code == 2
    line = _one_line_error(err)
    assert "unknown.xml" in line and "no_such_shape" in line


@pytest.mark.parametrize("argv, words", [
    (["no_such_scene"], ["no_such_scene", "cornell_pbr"]),
    (["--resolution", "12y4"], ["--resolution"]),
    (["--spp", "0"], ["--spp"]),
    (["--aov", "colour"], ["colour", "albedo"]),
    (["--variant", "no_such_variant"], ["no_such_variant"]),
    (["--out", "x.png"], [".exr"]),
])
def test_bad_arguments_are_one_line(argv, words, capsys):
    code = cli.main(["render", "--no-progress"] + argv)
    _, err = capsys.readouterr()
    assert code == 2
    line = _one_line_error(err)
    for w in words:
        assert w in line, (w, line)


#: BUILTIN_XML with a hard-coded film size and sampler: no <default> for
#: resx, resy or spp, and a crop window.
FIXED_XML = (BUILTIN_XML.replace('<default name="spp" value="4"/>', "")
             .replace('<default name="resx" value="24"/>', "")
             .replace('<default name="resy" value="16"/>', "")
             .replace("$spp", "3").replace('value="$resx"', 'value="30"')
             .replace('value="$resy"', 'value="10"/><integer name="crop_width" value="20"'))


def test_resolution_and_spp_apply_to_any_xml(tmp_path, capsys):
    path = tmp_path / "fixed.xml"
    path.write_text(FIXED_XML)
    assert "$res" not in FIXED_XML and "$spp" not in FIXED_XML
    out = tmp_path / "fixed.exr"
    code, stdout, err = _main(capsys, str(path), "-r", "14x9", "--spp", "2", "-o", str(out))
    assert code == 0, err
    assert imageio.read_rgb(str(out)).shape == (9, 14, 3)
    assert "14x9, 2 spp" in stdout
    # Without --resolution the file's own (cropped) film is kept.
    assert _main(capsys, str(path), "--spp", "1", "-o", str(out))[0] == 0
    assert imageio.read_rgb(str(out)).shape == (10, 20, 3)
    # The library: the sampler's count follows spp too, and a film resized
    # after loading renders what a film loaded at that size renders.
    import mitsuba as mi
    scene = render.load_scene(str(path), resolution=(14, 9), spp=5)
    sensor = scene.sensors()[0]
    assert tuple(sensor.film().crop_size()) == (14, 9) and sensor.sampler().sample_count() == 5
    native = mi.load_string(FIXED_XML.replace('value="30"', 'value="14"')
                            .replace('value="10"/><integer name="crop_width" value="20"',
                                     'value="9"'))
    assert np.array_equal(np.array(mi.render(scene, spp=4, seed=3)),
                          np.array(mi.render(native, spp=4, seed=3)))


def test_resolution_applies_to_dicts_and_builders():
    import mitsuba as mi
    d = mi.load_string(BUILTIN_XML)  # any loaded scene
    for spec in (d, {"type": "scene", "sensor": {"type": "perspective"}}):
        scene = render.load_scene(spec, resolution=(7, 5), spp=2)
        assert tuple(scene.sensors()[0].film().crop_size()) == (7, 5)
        assert scene.sensors()[0].sampler().sample_count() == 2
    scene = render.load_scene("fit_sphere", resolution=(6, 4))
    assert [tuple(s.film().crop_size()) for s in scene.sensors()] == [(6, 4)] * 2
    with pytest.raises(render.SceneError) as e:
        render.load_scene(d, resolution=(0, 4))
    assert "resolution" in str(e.value) and "positive" in str(e.value)


def test_parse_resolution():
    assert render_cmd.parse_resolution("320x240") == (320, 240)
    assert render_cmd.parse_resolution("64") == (64, 64)
    for bad in ("", "0", "3x", "ax4", "4x0"):
        with pytest.raises(cli.UserError):
            render_cmd.parse_resolution(bad)


# ---------------------------------------------------------------------------
# Tone mappers (shading/tools/tonemap.py), against their published forms
# ---------------------------------------------------------------------------

def test_tonemappers_against_their_definitions():
    """Khronos PBR Neutral (2024): identity (after the flare offset, 0.04
    above a channel minimum of 0.08) up to a peak of 0.76; a grey of 1.0
    maps to 1 - 0.24^2 / (0.96 + 0.24 - 0.76) = 0.86909 with no
    desaturation (grey stays grey); monotone, below 1.  Narkowicz 2015:
    f(0.6 x) with f(x) = x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14):
    f(0.6) = 0.6038 / 1.368 ... at x = 1.  'none' clips."""
    from shading.tools import tonemap as tm
    c = np.array([[0.5, 0.3, 0.2], [0.05, 0.05, 0.05]])
    x = c.min(axis=1, keepdims=True)
    offset = np.where(x < 0.08, x - 6.25 * x * x, 0.04)
    np.testing.assert_allclose(tm.neutral(c), c - offset, atol=1e-12)
    grey = tm.neutral(np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(grey, 1 - 0.24 ** 2 / (0.96 + 0.24 - 0.76), rtol=1e-12)
    # pure red 4: no offset, peak p = 4 -> p' = 1 - 0.0576 / 3.48 = 0.98345,
    # g = 1 - 1 / (0.15 (p - p') + 1) = 0.31152: (p', p' g, p' g)
    np.testing.assert_allclose(tm.neutral(np.array([4.0, 0.0, 0.0])),
                               [0.98345, 0.30637, 0.30637], atol=2e-5)
    ramp = np.linspace(0, 50, 2001)[:, None] * np.array([1.0, 0.6, 0.3])
    out = tm.neutral(ramp)
    assert np.all(np.diff(out[:, 0]) >= -1e-12) and out.max() <= 1.0
    y = 0.6 * 1.0
    expect = y * (2.51 * y + 0.03) / (y * (2.43 * y + 0.59) + 0.14)
    np.testing.assert_allclose(tm.aces(np.array([1.0, 0.0, 1.0])), [expect, 0.0, expect], rtol=1e-12)
    np.testing.assert_allclose(tm.clip(np.array([-1.0, 0.5, 3.0])), [0.0, 0.5, 1.0])
    # exposure first, non-finite black, unknown names one line
    np.testing.assert_allclose(tm.apply(np.array([0.25, 0.25, 0.25]), 1.0, "none"), 0.5)
    assert np.all(tm.apply(np.array([np.nan, np.inf, -np.inf]), 0.0, "neutral") == 0.0)
    with pytest.raises(ValueError, match="allowed: neutral, aces, none"):
        tm.apply(c, 0.0, "agx")


def test_render_integrator_set_tonemap_and_exposure(tmp_path):
    """--integrator / --set choose the integrator of any scene; --exposure
    and --tonemap change the PNG only (the EXR is the same linear image)."""
    from shading.tools import tonemap as tm
    out1, out2 = tmp_path / "a.exr", tmp_path / "b.exr"
    common = ["cornell_pbr", "-r", "12", "--spp", "2", "--no-progress", "--integrator", "path_ref",
              "--set", "max_depth=2"]
    r1 = _cli(*common, "-o", str(out1), cwd=tmp_path)
    r2 = _cli(*common, "-o", str(out2), "--exposure", "1.5", "--tonemap", "aces", cwd=tmp_path)
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    a, b = imageio.read_rgb(str(out1)), imageio.read_rgb(str(out2))
    np.testing.assert_array_equal(a, b)
    png = imageio.read_png(str(out2.with_suffix(".png")))
    expect = imageio.srgb_oetf(tm.apply(b[..., :3], 1.5, "aces"))
    assert np.abs(png[..., :3] - expect).max() <= 0.5 / 255 + 1e-6
    bad = _cli("cornell_pbr", "--integrator", "path_ref", "--set", "max_depth",
               "-r", "8", "--spp", "1", cwd=tmp_path)
    assert bad.returncode == 2 and "expected key=value" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1

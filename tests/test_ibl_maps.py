"""The image-based-lighting failure maps (shading.tools.bench.ibl_maps):
each runs at 'tiny', writes its PNG and returns finite numbers; and checks
that can fail: the split sum is exact for a constant environment (up to
the DFG table), its error grows toward grazing under the sun, it finds the
sun's highlight at the sun's mirror angle, and SH rings below zero for the
sun but not for a constant environment."""
import os
import re

import numpy as np
import pytest

from shading.tools.bench import ibl_maps as M

#: Constant environment: split sum = F0 scale + bias (the prefiltered map
#: of a constant is that constant), the reference is the directional albedo
#: E(mu) by Monte Carlo.  |error| <= K_SE standard errors + TABLE_TOL: the
#: DFG table's stated error is <= 0.0013 (shading/data/kulla_conty.npz),
#: bilinear interpolation between its nodes adds to it; measured at 2^16
#: samples the residual beyond 3 standard errors is 0.0007 (metal) and
#: 0.0004 (dielectric), over roughness 0.05..1 x 0..89 degrees.
K_SE = 3.0
TABLE_TOL = 0.005
CONST_SAMPLES = 1 << 16
#: prefiltered_reference against cubemap.prefilter_map (res 32, 256
#: samples) on L = 1 + w_y: measured 0.43 % (roughness 0.6) and 0.65 %
#: (1.0); without the n.l weight the reference moves by more.
PREFILTER_TOL = 0.02


@pytest.fixture(scope="module")
def tiny_maps():
    return M.run_ibl_maps("tiny")


def test_every_map_runs_writes_png_and_is_finite(tiny_maps, tmp_path):
    figs = M.all_figures(tiny_maps, str(tmp_path))
    assert len(figs) == 4 + 3                      # 4 split-sum maps, SH, prefilter, irradiance
    for p in figs.values():
        assert os.path.getsize(p) > 1000 and p.endswith(".png")
    for m in tiny_maps["split_sum"]:
        assert np.isfinite(m["error"]).all() and np.isfinite(m["se"]).all()
        s = M.split_sum_summary(m)
        assert np.isfinite(s["max_abs"])
    for q in tiny_maps["sh"]["orders"].values():
        assert np.isfinite(q["unclamped"]).all() and np.isfinite(q["min_rel"])
    assert np.isfinite(tiny_maps["prefilter"]["error"]).all()
    assert np.isfinite(tiny_maps["irradiance"]["error"]).all()
    text = M.report_section(tiny_maps, str(tmp_path))
    assert "Image-based lighting failure maps" in text
    assert not re.search(r"\bnan\b|\binf\b", text.lower())


@pytest.mark.parametrize("material", ["metal", "dielectric"])
def test_split_sum_is_exact_for_a_constant_environment(material):
    m = M.split_sum_map("tiny", "constant", material, roughness=(0.05, 0.1, 0.3, 0.6, 1.0),
                        angles=(0, 30, 60, 80, 85, 89), samples=CONST_SAMPLES)
    excess = np.abs(m["error"]) - K_SE * m["se"]
    assert excess.max() < TABLE_TOL, (m["error"], m["se"])


def test_split_sum_error_grows_toward_grazing_under_the_sun():
    # measured (2^15 samples): roughness 0.3: |err| 0.15, 0.15 at 0, 10 deg
    # and 0.82, 0.94 at 80, 89; roughness 0.5: 0.11, 0.05 and 0.71, 0.83.
    # (Roughness 1 was here too: its 2.19 at 80 degrees was the former
    # levels' noise at the tiny map's 16 samples; the split sum's own error
    # there is 0.3-0.5 from 20 degrees on, not growing toward grazing.)
    m = M.split_sum_map("tiny", "sun", "metal", roughness=(0.3, 0.5), angles=(0, 10, 80, 89),
                        samples=1 << 15)
    e = np.abs(m["error"])
    for i in range(e.shape[0]):
        assert e[i, 2:].mean() > 2.0 * e[i, :2].mean() and e[i, 2:].mean() > 0.3, e


def test_split_sum_finds_the_suns_highlight_at_its_mirror_angle():
    # the view whose mirror direction r = reflect(v, n) points at the sun
    # (elevation 40 degrees: 50 from the normal): measured -17 % at
    # roughness 0.05 with the tiny prefiltered map (res 32, 16 samples: the
    # sun is smeared); a wrong r misses the sun (error ~ -100 %)
    sun = M.brightest_direction(M.environment("sun"))
    angle = float(np.degrees(np.arccos(sun[1])))
    m = M.split_sum_map("tiny", "sun", "metal", roughness=(0.05,), angles=(round(angle),),
                        samples=1 << 15)
    assert abs(m["error"][0, 0]) < 0.4, m["error"]


def test_sh_rings_below_zero_for_the_sun_not_for_a_constant(tiny_maps):
    sun = tiny_maps["sh"]["orders"][2]
    assert sun["min_rel"] < -0.005 and sun["negative_fraction"] > 0.01   # measured -0.019
    const = M.sh_ringing_map("tiny", "constant")
    assert abs(const["max_exact"] - np.pi) < 1e-3 * np.pi                # E = pi for L = 1
    for q in const["orders"].values():
        assert q["min_rel"] > 0.99 and q["negative_fraction"] == 0.0
        assert q["clamped_max_abs"] < 1e-3


def test_resolution_maps_improve_with_resolution(tiny_maps):
    pf = tiny_maps["prefilter"]                      # roughness 0 row: res 8 -> 32
    assert pf["error"][0, 0] > 2.0 * pf["error"][0, -1]
    ir = tiny_maps["irradiance"]                     # res 2 -> 32
    assert ir["max_rel"][0] > 2.0 * ir["max_rel"][-1]


def test_bench_deferred_prints_finite_ratios():
    import math
    import re
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, os.path.join(root, "benchmarks", "bench_deferred.py"),
                          "--res", "24x12", "--pairs", "2", "--prefilter-res", "16"],
                         capture_output=True, text=True, timeout=120, cwd=root)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [l for l in out.stdout.splitlines() if re.search(r"(ibl_grid|lights_showcase)\s", l)]
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "bench_deferred", os.path.join(root, "benchmarks", "bench_deferred.py"))
    bench = importlib.util.module_from_spec(spec)
    sys.path.insert(0, os.path.join(root, "benchmarks"))
    try:
        spec.loader.exec_module(bench)
    finally:
        sys.path.remove(os.path.join(root, "benchmarks"))
    assert len(rows) == len(bench.CONFIGS), out.stdout     # one row per configuration
    for l in rows:
        ratio = float(l.split()[-2])
        assert math.isfinite(ratio) and ratio > 0, l


def test_prefiltered_reference_matches_the_cube_map_on_a_smooth_environment():
    # two implementations of Karis' integral (cube map + FIS vs straight
    # sampling) on L = 1 + w_y, at a level's own roughness (PREFILTER_TOL)
    import mitsuba as mi
    from shading.realtime.ibl import cubemap

    def linear(w):
        return mi.Array3f(1.0 + w.y, 1.0 + w.y, 1.0 + w.y)

    dirs = M.cap_directions(np.array([0.3, 0.5, 0.8]), 16, 60.0)
    d = mi.Array3f(*(mi.Float(c) for c in dirs))
    pref = cubemap.prefilter_map(linear, res=32, samples=256, like=mi.Float)
    for r in (0.6, 1.0):
        ref = M.prefiltered_reference(linear, dirs, r, 1 << 12)[0]
        got = np.array(pref.lookup(d, r), dtype=np.float64)[0]
        assert np.max(np.abs(got - ref) / ref) < PREFILTER_TOL, (r, got, ref)


def test_report_gets_the_failure_maps_section(tiny_maps, tmp_path):
    from maps_report import report_text
    text = report_text(M, tiny_maps, tmp_path, "ibl_maps")
    assert "## Image-based lighting failure maps" in text
    assert "(figures/ibl_split_sum_sun_metal.png)" in text and "| 2 | -0." in text


def test_mis_reference_agrees_with_bsdf_sampling_alone():
    # the split-sum reference combines pbr's sampler with the envmap's; the
    # same integral by pbr's sampler alone (16x the samples) must agree
    # within the two standard errors (measured on the sun: |z| <= 1.6 over
    # 12 cells, roughness 0.05-1, 0-89 degrees)
    rad = M.environment("sun")
    n, t = M._plane(rad)
    angles = (0, 50, 89)
    mis, se_mis = M.reference_radiance(rad, n, t, angles, 0.3, (1, 1, 1), 1.0, 1 << 13)
    emitter = rad.emitter
    del rad.emitter
    try:
        bsdf, se_bsdf = M.reference_radiance(rad, n, t, angles, 0.3, (1, 1, 1), 1.0, 1 << 17)
    finally:
        rad.emitter = emitter
    z = (M._lum_np(mis.T) - M._lum_np(bsdf.T)) / np.hypot(se_mis, se_bsdf)
    assert np.all(np.abs(z) < 4.0), z
    assert np.all(se_mis / M._lum_np(mis.T) < 0.02)

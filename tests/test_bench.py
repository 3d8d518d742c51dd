"""The speed-against-accuracy bench: metrics, registry, runner, charts,
recommendation and the CLI at test size (``bench --tiny``)."""
import csv
import json
import os

import numpy as np
import pytest

from shading.tools.bench import catalog, charts, metrics, recommend, registry
from shading.tools.bench import run as bench_run


# ------------------------------------------------------------------ metrics

def test_relmse_matches_its_definition():
    rng = np.random.default_rng(0)
    ref = rng.random((8, 8, 3)).astype(np.float32)
    img = ref + 0.1
    expected = np.mean(0.01 / (ref.astype(np.float64) ** 2 + metrics.RELMSE_EPS))
    assert metrics.relmse(ref, ref) == 0.0
    assert metrics.relmse(img, ref) == pytest.approx(expected, rel=1e-5)


def test_relmse_does_not_hide_a_nan():
    ref = np.ones((4, 4, 3), np.float32)
    img = ref.copy()
    img[1, 2, 0] = np.nan
    assert metrics.relmse(img, ref) == float("inf")


def test_flip_is_zero_for_equal_images_and_grows_with_the_difference():
    rng = np.random.default_rng(1)
    ref = rng.random((32, 32, 3)).astype(np.float32) * 0.8
    small = metrics.flip(ref + rng.normal(0, 0.02, ref.shape).astype(np.float32), ref)
    large = metrics.flip(ref + rng.normal(0, 0.2, ref.shape).astype(np.float32), ref)
    assert metrics.flip(ref, ref) == pytest.approx(0.0, abs=1e-6)
    assert 0 < small < large <= 1


def test_ldr_transform_is_srgb():
    x = np.array([0.0, 0.002, 0.5, 1.0, 4.0, np.nan])
    y = metrics.to_ldr_srgb(x)
    assert y[1] == pytest.approx(12.92 * 0.002, rel=1e-5)
    assert y[2] == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055, rel=1e-5)
    assert y[3] == pytest.approx(1.0) and y[4] == pytest.approx(1.0) and y[5] == 0.0


# ------------------------------------------------------------------ Pareto, recommendation

def test_pareto_front_keeps_only_undominated_points():
    pts = [(1, 10), (2, 5), (3, 7), (4, 1), (0.5, 20), (4, 2)]
    assert charts.pareto_front(pts) == [(0.5, 20), (1, 10), (2, 5), (4, 1)]


def _row(scene, method, budget, t, err, family="f"):
    return {"scene": scene, "method": method, "family": family, "knob": "spp", "budget": budget,
            "spp": budget, "time_s": t, "relmse": err, "flip": err}


def test_cheapest_picks_the_fastest_budget_under_the_tolerance():
    rows = [_row("s", "a", 1, 1.0, 0.5), _row("s", "a", 4, 4.0, 0.1),
            _row("s", "b", 1, 0.5, 0.3), _row("s", "b", 4, 2.0, 0.08),
            _row("s", "c", 1, 0.1, 0.9), _row("s", "c", 4, 0.2, 0.6)]
    c = recommend.cheapest(rows, "s", tol=0.1, metric="flip")
    assert [(d["method"], d["budget"]) for d in c["reached"]] == [("b", 4), ("a", 4)]
    assert [d["method"] for d in c["not_reached"]] == ["c"]
    assert "-> b" in recommend.format_cheapest(c).replace("  ", " ").replace("-> ", "-> ")


def test_equal_time_interpolates_in_log_log():
    rows = [_row("s", "a", 1, 1.0, 1.0), _row("s", "a", 4, 4.0, 0.25),
            _row("s", "b", 1, 0.5, 2.0), _row("s", "b", 4, 2.0, 0.5)]
    e = recommend.equal_time(rows, "s", "relmse")
    assert e["t"] == 2.0
    assert e["errors"]["a"] == pytest.approx(0.5)  # 1/t between (1, 1) and (4, 0.25)
    assert e["errors"]["b"] == pytest.approx(0.5)
    assert recommend.equal_time(rows, "s", "relmse", t=8.0)["errors"]["a"] is None


def test_switch_off_rule_names_the_roughness_up_to_which_single_scattering_is_enough():
    meta = {"m%d" % i: {"group": "g", "param": ["roughness", r]}
            for i, r in enumerate((0.2, 0.5, 0.8))}
    rows = []
    for i, single_err in enumerate((0.01, 0.03, 0.2)):
        rows += [_row("m%d" % i, "pbr_single", 64, 1.0, single_err),
                 _row("m%d" % i, "pbr_kulla_conty", 64, 1.1, 0.01)]
    rules = recommend.switch_off_rules(rows, meta, tol=0.05, metric="flip")
    assert len(rules) == 1
    assert "Kulla-Conty changes nothing visible up to roughness 0.5" in rules[0]
    assert "at roughness 0.8 and above it is needed" in rules[0]


# ------------------------------------------------------------------ registry

def test_registering_a_method_takes_one_decorator():
    @registry.method("_test_direct2", registry.DIRECT, "spp", (2,), (2,))
    def _build(scene, d, budget):
        return registry.with_integrator(d, {"type": "direct", "emitter_samples": 2}), budget
    try:
        _, tasks, missing, _ = bench_run.plan("tiny", ["cornell"])
        assert ("cornell", "_test_direct2", 2) in [(s.name, m.name, b) for s, m, b in tasks]
        with pytest.raises(ValueError):
            registry.method("_test_direct2", "x", "spp", (1,), (1,))(_build)
    finally:
        del registry.METHODS["_test_direct2"]


def test_a_method_whose_plugin_is_missing_is_listed_not_run():
    m = registry.Method("_x", "f", "spp", (1,), (1,), lambda s, d, b: (d, b),
                        requires=("_no_such_plugin",))
    assert "not written yet" in registry.unavailable(m, registry.registered_plugins())


def test_every_registered_method_belongs_to_a_scene():
    from shading.tools.bench.catalog import SCENES
    families = {f for s in SCENES.values() for f in bench_run.scene_families(s)}
    for m in catalog.METHODS.values():
        assert m.family in families, m.name


# ------------------------------------------------------------------ the runner

@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """``bench --tiny`` through the CLI, without the stability maps (those
    have their own tests)."""
    from shading.cli import main
    out = tmp_path_factory.mktemp("bench")
    rc = main(["bench", "--tiny", "--out", str(out), "--cache", str(out / "cache"),
               "--no-progress", "--no-stability"])
    assert rc == 0
    return out


def test_tiny_bench_writes_the_html_report(tiny_run):
    """REPORT.html beside REPORT.md: a comparison per scene (its full
    reference first, then the points of its front, each labelled by
    method and budget), and the Markdown report after them."""
    from shading.tools import viewer
    comps = viewer.read_page_data(str(tiny_run / "REPORT.html"))
    with open(tiny_run / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [c["title"] for c in comps] == list(dict.fromkeys(r["scene"] for r in rows))
    for c in comps:
        labels = [im["label"] for im in c["images"]]
        assert labels[0].startswith("reference") and 2 <= len(labels) <= 6, labels
        for lab in labels[1:]:
            method, budget = lab.split(" ")
            assert any(r["scene"] == c["title"] and r["method"] == method for r in rows), lab
    text = (tiny_run / "REPORT.html").read_text()
    assert "<h2>References</h2>" in text and "figures/" in text


def test_tiny_bench_writes_results_with_the_required_columns(tiny_run):
    with open(tiny_run / "results.csv") as f:
        rows = list(csv.DictReader(f))
    for col in ("scene", "method", "family", "budget", "time_s", "relmse", "flip", "compile_s"):
        assert col in rows[0]
    keys = {(r["scene"], r["method"], r["budget"]) for r in rows}
    assert len(keys) == len(rows)  # one row per scene, method and budget
    methods = {r["method"] for r in rows}
    assert {"path", "direct"} <= methods
    if "path_ref" in registry.registered_plugins():
        assert "path_ref" in methods
    for r in rows:
        assert float(r["time_s"]) > 0 and float(r["compile_s"]) >= 0
        assert np.isfinite(float(r["relmse"])) and int(r["nonfinite"]) == 0


def test_tiny_bench_references_are_path_ref(tiny_run):
    data = json.loads((tiny_run / "results.json").read_text())
    if "path_ref" in registry.registered_plugins():
        assert all(r["integrator"] == "path_ref" for r in data["references"].values())


def test_error_falls_with_the_budget(tiny_run):
    """Unbiased path tracing: 4x the samples, about 1/4 the relMSE (4 sigma
    of slack is far more than a 16x16 image's spread)."""
    with open(tiny_run / "results.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["scene"] == "cornell" and r["method"] == "path"]
    err = {int(r["budget"]): float(r["relmse"]) for r in rows}
    b0, b1 = sorted(err)[:2]
    assert err[b1] < err[b0] * 0.6


def test_tiny_bench_writes_report_and_charts(tiny_run):
    report = (tiny_run / "REPORT.md").read_text()
    assert "## Headline: error at equal time" in report and "## Recommendation" in report
    figs = sorted(os.listdir(tiny_run / "figures"))
    assert "scene_cornell.png" in figs and "family_direct_lighting.png" in figs
    if "path_ref" in registry.registered_plugins():
        assert "convergence_cornell.png" in figs
    for name in figs:
        assert os.path.getsize(tiny_run / "figures" / name) < 200_000


def test_reference_comes_from_the_cache_the_second_time(tmp_path):
    cache = str(tmp_path)
    a = bench_run.run_bench("tiny", cache_dir=cache, scene_names=["cornell"],
                            method_names=["direct"], progress=False)
    b = bench_run.run_bench("tiny", cache_dir=cache, scene_names=["cornell"],
                            method_names=["direct"], progress=False)
    assert not a["references"]["cornell"]["cached"] and b["references"]["cornell"]["cached"]
    np.testing.assert_array_equal(a["images"]["cornell"], b["images"]["cornell"])


def test_unknown_scene_is_a_user_error(tmp_path, capsys):
    from shading.cli import main
    rc = main(["bench", "--tiny", "--out", str(tmp_path), "--scenes", "nope", "--no-progress"])
    assert rc == 2 and "unknown bench scene" in capsys.readouterr().err


def test_path_ref_and_path_are_timed_interleaved(tiny_run):
    data = json.loads((tiny_run / "results.json").read_text())
    pairs = data["pairs"]
    assert {p["spp"] for p in pairs} == {int(r["budget"]) for r in data["rows"]
                                         if r["method"] == "path" and r["scene"] == "cornell"}
    for p in pairs:
        assert p["ratio"] > 0 and p["a_s"] > 0 and p["b_s"] > 0
    assert "interleaved" in (tiny_run / "REPORT.md").read_text()


# ------------------------------------------------------------------ full reference, cache key

def _cornell_direct():
    """Mitsuba's Cornell box as a direct-lighting scene (own reference at
    max_depth 2): built here, so that its full reference can be checked
    against Mitsuba's path tracer at both depths (the box's indirect light
    is large: the clipped-image mean is 1.70x at depth 8, measured)."""
    from shading.tools.bench import scenes as bench_scenes
    return bench_scenes.BenchScene(
        name="_cornell_direct", families=(registry.DIRECT,), builder=bench_scenes.cornell,
        resolutions={"tiny": bench_scenes.Resolution(16, 16, 64)}, max_depth=2)


def _ldr_mean(image):
    # the clipped mean: the visible light's pixels (radiance ~10) would make
    # the plain mean's spread 5-7 % at 64 spp; clipped, 0.5-0.7 % (measured)
    return float(np.clip(image, 0, 1).mean())


def test_full_reference_is_the_full_depth_path_tracer(tmp_path):
    """The own reference matches Mitsuba's path at max_depth 2, the full
    one Mitsuba's path at max_depth 8 (other seeds, 256 spp), within 3 %
    (5 sigma of the 64-spp references' 0.6 % spread); the two differ by the
    box's indirect light (x1.70)."""
    from shading.tools import render
    scene = _cornell_direct()
    assert bench_run.needs_full_reference(scene)
    assert not bench_run.needs_full_reference(bench_run.scenes_for("tiny", ["cornell"])[0])
    plugins, version = registry.registered_plugins(), bench_run.code_version()
    own, info = bench_run.load_reference(scene, "tiny", str(tmp_path), plugins, version)
    full, finfo = bench_run.load_reference(scene, "tiny", str(tmp_path), plugins, version,
                                           full=True)
    assert (info["max_depth"], finfo["max_depth"]) == (2, bench_run.FULL_DEPTH)
    assert info["key"] != finfo["key"]
    for image, depth in ((own, 2), (full, bench_run.FULL_DEPTH)):
        d = registry.with_integrator(scene.build("tiny"), {"type": "path", "max_depth": depth})
        truth = render.render_passes(render.load_scene(d), 256, seed=777)["image"]
        assert _ldr_mean(image) == pytest.approx(_ldr_mean(truth), rel=0.03), depth
    assert _ldr_mean(full) > 1.5 * _ldr_mean(own)


def test_rows_are_scored_against_the_full_reference_too(tmp_path, monkeypatch):
    """Mitsuba's direct integrator converges to the own reference, not to
    the full one: against the full reference its error holds the missing
    indirect light (about (0.7 / 1.7)^2 ~ 0.17 relMSE on the lit walls),
    against its own only the noise."""
    from shading.tools.bench import executors as ex
    from shading.tools.bench import scenes as bench_scenes
    scene = _cornell_direct()
    monkeypatch.setitem(bench_scenes.SCENES, scene.name, scene)
    scenes, tasks, _, _ = bench_run.plan("tiny", [scene.name], ["direct"])
    assert [c.key for c in ex.make_cells(scenes, tasks, [])][:2] == [
        "_cornell_direct/reference", "_cornell_direct/reference_full"]
    res = bench_run.run_bench("tiny", cache_dir=str(tmp_path), scene_names=[scene.name],
                              method_names=["direct"], progress=False)
    assert set(res["references_full"]) == {scene.name}
    rows = {r["budget"]: r for r in res["rows"]}
    assert rows[4]["relmse"] < 0.05 and rows[4]["relmse_full"] > 3 * rows[4]["relmse"]
    assert rows[4]["flip_full"] > rows[4]["flip"]
    a = np.asarray(res["images"][scene.name])
    b = np.asarray(res["images_full"][scene.name])
    assert metrics.relmse(a, b) > 0.05  # two images, not one twice


def test_reference_cache_key_includes_the_variant(tmp_path):
    """The same scene, code and spp rendered by another variant is another
    cache entry: a cached llvm image is not served to a cuda run."""
    import mitsuba as mi
    scene = bench_run.scenes_for("tiny", ["cornell"])[0]
    plugins, version = registry.registered_plugins(), bench_run.code_version()
    d, _ = bench_run.reference_dict(scene, "tiny", plugins)
    res = scene.resolutions["tiny"]
    assert bench_run.reference_key(scene, res, d, version, "llvm_ad_rgb") != \
        bench_run.reference_key(scene, res, d, version, "cuda_ad_rgb")
    cache = str(tmp_path)
    _, a = bench_run.load_reference(scene, "tiny", cache, plugins, version)
    _, b = bench_run.load_reference(scene, "tiny", cache, plugins, version, variant=mi.variant())
    _, c = bench_run.load_reference(scene, "tiny", cache, plugins, version,
                                    variant="cuda_ad_rgb")
    assert a["variant"] == mi.variant() and not a["cached"] and b["cached"]
    assert not c["cached"] and c["key"] != a["key"]


# ------------------------------------------------------------------ cheapest within tolerance

def _csv_row(scene, method, family, budget, t, flip, flip_full):
    return {"scene": scene, "method": method, "family": family, "knob": "spp",
            "budget": budget, "spp": budget, "time_s": t, "relmse": 10 * flip,
            "flip": flip, "relmse_full": 10 * flip_full, "flip_full": flip_full,
            "nonfinite": 0, "repeats": 3, "width": 8, "height": 8, "host": "h",
            "variant": "llvm_ad_rgb"}


def test_cheapest_within_tolerance_table_is_computed_from_results_csv(tmp_path):
    """A hand-built results.csv read back through read_results: per family
    and scene, the fastest point within FLIP 0.05, not a faster one above
    it nor a slower one below it; against the full reference another
    method wins; a family that never reaches it names its closest point."""
    from shading.tools.bench import report
    rows = [
        _csv_row("s", "fast", "f", 1, 0.10, 0.08, 0.09),    # faster, above tolerance
        _csv_row("s", "mid", "f", 1, 0.20, 0.06, 0.20),
        _csv_row("s", "mid", "f", 4, 0.50, 0.04, 0.20),     # the cheapest within 0.05
        _csv_row("s", "slow", "f", 16, 2.00, 0.02, 0.03),   # slower, also within
        _csv_row("s", "exact", "f", 64, 8.00, 0.01, 0.01),
        _csv_row("s", "x", "g", 1, 0.01, 0.30, 0.40),
        _csv_row("s", "x", "g", 4, 0.04, 0.20, 0.35),
        _csv_row("t", "fast", "f", 1, 0.30, 0.049, 0.30),
    ]
    bench_run.write_results({"rows": rows, "meta": {}, "references": {}}, str(tmp_path))
    back = bench_run.read_results(str(tmp_path))
    assert back[2]["budget"] == 4 and back[2]["time_s"] == 0.5 and back[2]["method"] == "mid"
    table = recommend.cheapest_by_family(back, tol=0.05, metric="flip")
    got = {(e["family"], e["scene"]): e for e in table}
    assert list(got) == [("f", "s"), ("f", "t"), ("g", "s")]
    own, full = got[("f", "s")]["own"], got[("f", "s")]["full"]
    assert (own["method"], own["budget"], own["reached"]) == ("mid", 4, True)
    assert own["time_s"] == 0.5 and own["error"] == 0.04
    assert (full["method"], full["budget"], full["reached"]) == ("slow", 16, True)
    assert got[("f", "t")]["own"]["method"] == "fast" and not got[("f", "t")]["full"]["reached"]
    g = got[("g", "s")]
    assert not g["own"]["reached"] and (g["own"]["budget"], g["own"]["error"]) == (4, 0.2)
    text = report.cheapest_section(table)
    assert "FLIP <= 0.05" in text and "| f | s | `mid` spp=4 | 0.5000 | 0.04 |" in text
    assert "none (closest: `x` spp=4)" in text
    # relMSE as the metric: 10x the FLIP column here, so nothing in f/s is within 0.05
    rel = {(e["family"], e["scene"]): e for e in recommend.cheapest_by_family(back, 0.15, "relmse")}
    assert rel[("f", "s")]["own"]["method"] == "exact"


def test_tiny_bench_has_the_whole_frame_family_and_the_cheapest_table(tiny_run):
    from shading.tools.bench import whole_frame
    rows = bench_run.read_results(str(tiny_run))
    frame = [r for r in rows if r["family"] == whole_frame.WHOLE_FRAME]
    assert {r["method"] for r in frame} >= {"frame_path_ref", "frame_deferred_cheap",
                                            "frame_deferred_best"}
    assert {r["scene"] for r in frame} <= set(whole_frame.SCENES)
    for r in rows:
        assert np.isfinite(r["relmse_full"]) and np.isfinite(r["flip_full"])
        if r["scene"] in ("cornell", "metal_r1"):  # own reference is the full one
            assert (r["relmse_full"], r["flip_full"]) == (r["relmse"], r["flip"])
    report_text = (tiny_run / "REPORT.md").read_text()
    assert "## Cheapest method within tolerance, per family" in report_text
    assert "| whole frame | area_rectangle |" in report_text
    assert "### Whole frame, against the full reference" in report_text
    assert "family_whole_frame.png" in os.listdir(tiny_run / "figures")


def test_cheapest_takes_the_fastest_budget_within_tolerance():
    """Two budgets of one method meet the tolerance: the cheaper is the
    answer (a selection the measured data never exercised)."""
    rows = [{"scene": "s", "method": "m", "budget": 4, "knob": "spp", "time_s": 0.2,
             "flip": 0.04},
            {"scene": "s", "method": "m", "budget": 16, "knob": "spp", "time_s": 0.8,
             "flip": 0.01},
            {"scene": "s", "method": "m", "budget": 1, "knob": "spp", "time_s": 0.05,
             "flip": 0.2}]
    out = recommend.cheapest(rows, "s", tol=0.05)
    assert [(r["method"], r["budget"]) for r in out["reached"]] == [("m", 4)]

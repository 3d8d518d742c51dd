"""``shading.recommend`` / ``python -m shading recommend`` on scenes built
here (not the bench's): the recommended configuration, re-rendered with its
seed, meets the tolerance; it is not slower than path_ref reaching the same
tolerance; the JSON has its keys and its integrator loads; bad input gives
one-line errors; the search renders fewer candidates than the full product.
"""
import json
import os
import time

import numpy as np
import pytest

import shading

pytestmark = pytest.mark.filterwarnings("ignore")

RES = (32, 24)
REF_SPP = 128
MAX_REF_SPP = 512
#: The tests use the built-in fronts (no bench results file), so that a
#: rerun of the bench cannot change them; part_fronts on rows is tested apart.
NO_BENCH = os.path.join(os.path.dirname(__file__), "no_such_results.csv")


@pytest.fixture
def small_search(monkeypatch):
    """Fewer camera spp and a shorter path_ref ladder, for the tests of
    what happens after the search (errors, budget)."""
    from shading.tools import recommend as rec
    # the search's own module globals (shading/tools/recommend/search.py, parts.py)
    monkeypatch.setattr(rec.search, "DEFERRED_SPP", (1, 2))
    monkeypatch.setattr(rec.search, "MAX_PATH_SPP", 8)
    monkeypatch.setattr(rec.parts, "BUILTIN_FRONTS", {p: f if p == "sss" else f[:2]
                                                      for p, f in rec.BUILTIN_FRONTS.items()})
TOL = 0.08  # FLIP: deferred sh + split_sum reach it at 4-8 spp, 4-5x faster than path_ref


@pytest.fixture(scope="module")
def mi():
    shading.set_variant("llvm_ad_rgb")
    import mitsuba
    return mitsuba


def env_sphere_scene(mi):
    """A rough metal pbr sphere and a dielectric one under a constant
    environment, max_depth 2: direct environment light only, which the
    deferred approximations can reach (split-sum and the pbr diffuse are
    exact under a constant environment; nothing occludes the sky)."""
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": "path_ref", "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 35.0,
                   "to_world": T().look_at(origin=[0, 0, 6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": 4},
                   "film": {"type": "hdrfilm", "width": RES[0], "height": RES[1],
                            "rfilter": {"type": "box"}}},
        "metal": {"type": "sphere", "center": [-1.1, 0, 0], "radius": 1.0,
                  "bsdf": {"type": "pbr", "metallic": 1.0, "roughness": 0.7,
                           "base_color": {"type": "rgb", "value": [0.9, 0.6, 0.3]}}},
        "plastic": {"type": "sphere", "center": [1.1, 0, 0], "radius": 1.0,
                    "bsdf": {"type": "pbr", "metallic": 0.0, "roughness": 0.5,
                             "base_color": {"type": "rgb", "value": [0.2, 0.3, 0.7]}}},
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}},
    }


def box_scene(mi):
    """A diffuse box lit by a rectangular area light, max_depth 6: most of
    its light is indirect, which deferred (direct light only) misses."""
    T = mi.ScalarTransform4f
    white = {"type": "lambert", "reflectance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}}
    d = {"type": "scene", "integrator": {"type": "path_ref", "max_depth": 6},
         "sensor": {"type": "perspective", "fov": 40.0,
                    "to_world": T().look_at(origin=[0, 0, 3.5], target=[0, 0, 0],
                                            up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": RES[0], "height": RES[1],
                             "rfilter": {"type": "box"}}},
         "light": {"type": "rectangle",
                   "to_world": T().translate([0, 0.95, 0]) @ T().rotate([1, 0, 0], 90)
                   @ T().scale(0.3),
                   "emitter": {"type": "area_light",
                               "radiance": {"type": "rgb", "value": [10, 10, 10]}}}}
    for name, tf in (("floor", T().translate([0, -1, 0]) @ T().rotate([1, 0, 0], -90)),
                     ("ceiling", T().translate([0, 1, 0]) @ T().rotate([1, 0, 0], 90)),
                     ("back", T().translate([0, 0, -1])),
                     ("left", T().translate([-1, 0, 0]) @ T().rotate([0, 1, 0], 90)),
                     ("right", T().translate([1, 0, 0]) @ T().rotate([0, 1, 0], -90))):
        d[name] = {"type": "rectangle", "to_world": tf, "bsdf": dict(white)}
    return d


@pytest.fixture(scope="module")
def env_result(mi, tmp_path_factory):
    from shading.tools import recommend as rec
    out = tmp_path_factory.mktemp("rec_env")
    cache = tmp_path_factory.mktemp("rec_cache")
    # The greedy deferred search stops at a step slower than path_ref's
    # fastest candidate within tolerance (Search.bound), assuming a front's
    # options are ordered by cost.  On this 32 x 24 frame they are not:
    # gtao measured 0.010-0.020 s a frame and raytraced AO at 16 rays, one
    # step up, 0.0075 s, while path_ref at 8 spp measured 0.015-0.043 s
    # between runs on the same machine, so whether the walk reached the
    # deferred winner was decided by timing noise (2 of 4 runs).  The tests
    # here are about what is chosen and reported, not that bound: it is off.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rec.search.Search, "bound", lambda self: None)
        res = shading.recommend(env_sphere_scene(mi), flip=TOL, resolution=RES,
                                ref_spp=REF_SPP, out=str(out), progress=False,
                                cache_dir=str(cache), max_ref_spp=MAX_REF_SPP,
                                bench_results=NO_BENCH)
    return res, out, cache, rec


def _path_ref_time_to_tol(mi, scene, reference, tol, max_depth, weights=None):
    """Independently: the first path_ref spp (doubling) whose image at the
    recommendation's seed meets ``tol`` (over the pixels weighted by
    ``weights``), and its warm frame time."""
    from shading.tools import recommend as rec
    from shading.tools.bench import metrics
    integ = mi.load_dict({"type": "path_ref", "max_depth": max_depth})
    spp = 1
    while spp <= 1024:
        img = rec._render(scene, integ, spp, rec.CANDIDATE_SEED)
        if metrics.flip(img, reference, weights=weights) <= tol:
            return spp, _warm_time(scene, integ, spp)
        spp *= 2
    return None, None


def _warm_time(scene, integ, spp, n=3):
    from shading.tools import recommend as rec
    rec._render(scene, integ, spp, 7)
    ts = []
    for i in range(n):
        t0 = time.perf_counter()
        rec._render(scene, integ, spp, 8 + i)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def test_recommended_meets_tolerance_and_is_not_slower(mi, env_result):
    res, out, cache, rec = env_result
    from shading.tools.bench import metrics
    assert res["integrator"] is not None
    src = rec.SceneSource(env_sphere_scene(mi), RES)
    ms = res["scene_changes"].get("multiscatter")
    n = len(src.materials)
    scene = src.load(None if ms is None else (set(range(n)) if ms == "on" else set()))
    # the reference, independently rendered again (same seeds, so the same image)
    ref_scene = src.load(set(range(n)))
    from shading.tools import render
    ref_integ = mi.load_dict(res["reference"]["integrator"])
    passes = res["reference"]["passes"]
    assert res["reference"]["spp"] == passes * rec.REF_PASS_SPP >= REF_SPP
    ref = sum(rec._render(ref_scene, ref_integ, rec.REF_PASS_SPP,
                          render.pass_seed(rec.REF_SEED, i))[:, :, :3].astype(np.float64)
              for i in range(passes)) / passes
    # its own noise (even against odd passes) is what the recommender reported
    assert res["reference"]["noise_flip"] <= rec.REF_NOISE_FRACTION * TOL or \
        res["reference"]["spp"] == MAX_REF_SPP
    img = rec.render_candidate(scene, res["integrator"], res["spp"], res["seed"])
    # the spheres leave background around them: the tolerance holds on the
    # pixels they cover (coverage-weighted, tests below check the weights
    # against a closed form), the frame's figures are reported beside
    from shading.tools.recommend.measuring import coverage
    w = coverage(scene)
    assert w is not None and 0.2 < res["coverage"] < 0.9
    f = metrics.flip(img, ref, weights=w)
    assert f <= TOL
    assert abs(f - res["flip"]) < 1e-6  # same seed, same image
    assert abs(metrics.relmse(img, ref, weights=w) - res["relmse"]) < \
        1e-6 * max(1.0, res["relmse"])
    f_frame = metrics.flip(img, ref)
    assert abs(f_frame - res["flip_frame"]) < 1e-6 and f_frame <= f
    # not slower than path_ref reaching the same tolerance, timed side by side
    # here (50 % margin: warm times of one small frame on a shared 2-core
    # CPU vary by up to 1.7x between runs, PLATFORM.md)
    spp, t_path = _path_ref_time_to_tol(mi, ref_scene, ref, TOL, 2, w)
    t_rec = _warm_time(scene, mi.load_dict(dict(res["integrator"])), res["spp"])
    if spp is not None:
        assert t_rec <= 1.5 * t_path, (res["integrator"], t_rec, spp, t_path)
    # on this scene the approximations are exact enough: deferred wins
    assert res["integrator"]["type"] == "deferred"


def test_recommendation_page_compares_the_chosen_with_the_reference(mi, env_result):
    """recommendation.html (shading.tools.viewer): the reference, then the
    chosen configuration (marked), then the error-against-time front."""
    from shading.tools import viewer
    res, out, cache, rec = env_result
    (comp,) = viewer.read_page_data(os.path.join(str(out), "recommendation.html"))
    labels = [im["label"] for im in comp["images"]]
    assert labels[0].startswith("reference") and labels[1].endswith("[chosen]")
    assert labels[1].startswith(res["chosen_label"])
    assert 2 <= len(labels) <= 2 + rec.report.HTML_FRONT


def test_json_keys_and_integrator_loads(mi, env_result):
    res, out, cache, rec = env_result
    with open(os.path.join(str(out), "recommendation.json")) as f:
        saved = json.load(f)
    for key in ("integrator", "spp", "time_s", "flip", "relmse", "reference", "candidates"):
        assert key in saved
    integ = mi.load_dict(saved["integrator"])
    assert isinstance(integ, mi.Integrator)
    assert saved["reference"]["integrator"]["type"] == "path_ref"
    # max_depth 2: no indirect light to search, and the report says why
    assert "indirect" not in saved["parts"] and saved["indirect"].startswith("not in the reference")
    assert REF_SPP <= saved["reference"]["spp"] <= MAX_REF_SPP
    # ranked: within tolerance first, fastest first among them
    c = saved["candidates"]
    ok = [x for x in c if x["meets"]]
    assert c[0]["meets"] and [x["time_s"] for x in ok] == sorted(x["time_s"] for x in ok)
    assert c[0]["time_s"] == saved["time_s"]
    assert all(x["flip"] <= TOL for x in ok) and all(x["flip"] > TOL for x in c if not x["meets"])
    # fewer candidates than the full combination count; only the parts the
    # scene has (an environment, no lights: no area, no shadows)
    assert saved["rendered"] == len(c) < saved["full_combinations"]
    assert set(saved["parts"]) == {"environment", "ao"}
    # path_ref's ladder stops at the first spp that meets the tolerance
    for ms in ("on", "off"):
        path = [x for x in c if x["integrator"]["type"] == "path_ref" and x["multiscatter"] == ms]
        assert sum(x["meets"] for x in path) <= 1
    # the rough metal's multiscatter was measured on and off
    assert {x["multiscatter"] for x in c} == {"on", "off"}
    ms_notes = [m for m in saved["materials"] if m["feature"] == "multiscatter"]
    assert [m["material"] for m in ms_notes] == ["metal.bsdf"]
    # deferred chosen: each material gets an environment note, its error
    # that of its own mask, its verdict that of its figures
    env = {m["material"]: m for m in saved["materials"] if m["feature"] == "environment"}
    assert set(env) == {"metal", "plastic"}
    masks = {m["material"]: m["flip"] for m in saved["material_masks"]}
    for name, n in env.items():
        assert n["error_chosen"] == masks[name]
        approx, exact = n["error_chosen"], n["error_switched"]
        if n["chosen"].startswith("Monte Carlo"):
            approx, exact = exact, approx
        assert n["needs_exact"] == (approx > TOL and exact < approx * (1 - rec.MIN_GAIN)
                                    and approx - exact > rec.NOTE_MIN_CHANGE * TOL)
    # no subsurface material, no sss part, no sss candidate
    assert "sss" not in saved["parts"] and not any("sss" in x["label"] for x in c)
    assert saved["reference"]["variant"] == "llvm_ad_rgb"


def test_reference_is_cached(mi, env_result, tmp_path):
    res, out, cache, rec = env_result
    assert res["reference"]["cached"] is False
    files = [p for p in os.listdir(str(cache)) if p.endswith(".npz")]
    assert len(files) == 1
    src = rec.SceneSource(env_sphere_scene(mi), RES)
    n = len(src.materials)
    img, info = rec.load_reference(src, src.load(set(range(n))), res["reference"]["integrator"],
                                   REF_SPP, set(range(n)), str(cache))
    assert info["cached"] is True and info["passes_added"] == 0
    assert info["spp"] == res["reference"]["spp"]
    # a stricter noise target renders only the passes it adds
    img2, info2 = rec.load_reference(src, src.load(set(range(n))),
                                     res["reference"]["integrator"], REF_SPP, set(range(n)),
                                     str(cache), noise_target={"flip": 1e-9},
                                     max_ref_spp=2 * info["spp"])
    assert info2["passes_added"] == info["passes"] and info2["spp"] == 2 * info["spp"]


def test_indirect_scene_picks_path_ref(mi, tmp_path):
    """On a diffuse box most light is indirect: deferred's direct terms
    alone are far off (FLIP 0.50 measured) and its irradiance probes, when
    the search reaches them (0.16: whether it does depends on the machine's
    timings, path_ref's faster candidates bounding the search), miss the
    tolerance, so path_ref is chosen; the area light's parts and the
    indirect part are the ones varied, and the verdict says the scene
    needs indirect light."""
    res = shading.recommend(box_scene(mi), flip=0.1, resolution=RES, ref_spp=REF_SPP,
                            max_ref_spp=MAX_REF_SPP, progress=False, cache_dir=False,
                            bench_results=NO_BENCH)
    assert res["integrator"]["type"] == "path_ref"
    assert set(res["parts"]) == {"area", "shadows", "frequency", "indirect"}
    assert res["parts"]["indirect"]["options"][0] == {"indirect_diffuse": "none"}
    assert res["indirect"].startswith("needed"), res["indirect"]
    none = [c["flip"] for c in res["candidates"] if c["integrator"]["type"] == "deferred"
            and c["integrator"].get("indirect_diffuse", "none") == "none"]
    assert none and min(none) > 0.4
    probes = [c for c in res["candidates"] if c["integrator"].get("indirect_diffuse") == "probes"]
    assert all(c["precompute_s"] > 0 and c["flip"] < 0.6 * min(none) for c in probes), \
        "the bake is timed as precompute, and the probes cut the error"
    # the box is meshes: the shading frequency is a part, but flat and
    # gouraud are dominated (simulated per pixel): only phong is tried
    assert res["parts"]["frequency"]["options"] == [{"shading": "phong"}]
    assert "dominated" in res["parts"]["frequency"]["source"]
    assert not any("flat" in c["label"] or "gouraud" in c["label"] for c in res["candidates"])
    deferred = [c for c in res["candidates"] if c["integrator"]["type"] == "deferred"]
    assert deferred and not any(c["meets"] for c in deferred)
    assert res["flip"] <= 0.1


def test_impossible_tolerance_names_closest(mi, small_search, tmp_path):
    """On an XML file a user writes (its pbr rough metal's multiscatter
    switched by rewriting the file): a tolerance nothing reaches is one
    line naming the closest candidate, and what was measured comes with it."""
    from shading.tools import recommend as rec
    path = tmp_path / "mine.xml"
    path.write_text(USER_XML)
    with pytest.raises(rec.RecommendError) as e:
        shading.recommend(str(path), relmse=1e-9, resolution=(8, 6), ref_spp=16,
                          max_ref_spp=16, progress=False, cache_dir=False,
                          feature_checks=False, bench_results=NO_BENCH)
    msg = str(e.value)
    assert "\n" not in msg and "relmse <= 1e-09" in msg and "closest:" in msg
    res = e.value.result
    assert res["scene"] == "mine" and res["integrator"] is None
    assert {c["multiscatter"] for c in res["candidates"]} == {"on", "off"}
    best = min(res["candidates"], key=lambda c: c["relmse"])
    assert best["label"] in msg


def test_missing_scene_and_bad_tolerance_one_line(mi, tmp_path):
    from shading.cli import main
    from shading.tools import recommend as rec
    with pytest.raises(rec.RecommendError) as e:
        shading.recommend(str(tmp_path / "nope.xml"), progress=False)
    assert "\n" not in str(e.value) and "nope.xml" in str(e.value)
    with pytest.raises(rec.RecommendError) as e:
        shading.recommend("no_such_scene", progress=False)
    assert "no_such_scene" in str(e.value)
    with pytest.raises(rec.RecommendError, match="flip tolerance must be"):
        shading.recommend(env_sphere_scene(mi), flip=-1, progress=False)
    assert main(["recommend", str(tmp_path / "nope.xml"), "--no-progress",
                 "--out", str(tmp_path)]) == 2


def test_pareto_front_drops_dominated():
    from shading.tools import recommend as rec
    pts = [(1.0, 0.5, "a"), (2.0, 0.6, "dominated"), (3.0, 0.1, "b"), (0.5, 0.9, "c"),
           (3.5, 0.1, "tie-slower")]
    assert [p[2] for p in rec.pareto_front(pts)] == ["c", "a", "b"]
    # from bench rows: a method slower and worse than another is not tried
    rows = [{"family": "image-based lighting", "method": "deferred_sh", "budget": "2",
             "time_s": 0.01, "flip": 0.10, "relmse": 0.1},
            {"family": "image-based lighting", "method": "deferred_irradiance_map",
             "budget": "32", "time_s": 0.02, "flip": 0.12, "relmse": 0.1},
            {"family": "image-based lighting", "method": "deferred_mc", "budget": "16",
             "time_s": 0.05, "flip": 0.03, "relmse": 0.01}]
    f = rec.part_fronts(["environment"], rows, "flip")["environment"]
    assert [o["ibl_diffuse"] for o in f["options"]] == ["sh", "mc"]


def test_sss_front_read_from_the_bench_family():
    """The subsurface part reads the bench's "subsurface" family: its
    deferred methods' settings (with their knob) on the front, a dominated
    one left out, and the source says results.csv."""
    from shading.tools import recommend as rec
    from shading.tools.bench import registry as reg
    rows = [{"family": reg.SUBSURFACE, "method": "deferred_sss_none", "budget": "17",
             "time_s": 0.010, "flip": 0.50, "relmse": 1.0},
            {"family": reg.SUBSURFACE, "method": "deferred_sss_preintegrated", "budget": "16",
             "time_s": 0.012, "flip": 0.40, "relmse": 1.0},
            {"family": reg.SUBSURFACE, "method": "deferred_sss_screen_space", "budget": "17",
             "time_s": 0.050, "flip": 0.45, "relmse": 1.0},
            {"family": reg.SUBSURFACE, "method": "path_ref_sss_walk", "budget": "4",
             "time_s": 0.020, "flip": 0.01, "relmse": 0.1}]
    f = rec.part_fronts(["sss"], rows, "flip")["sss"]
    assert f["options"] == [{"sss": "none", "sss_taps": 17},
                            {"sss": "preintegrated", "sss_lut_size": 16}]
    assert "results.csv" in f["source"] and f["all_options"] == 3


def test_multiscatter_switched_per_material(mi):
    """The rebuilt scene really has Kulla-Conty on exactly the materials
    asked for (pbr reports its flag in its description), from a dict and
    from an XML file."""
    from shading.tools import recommend as rec
    src = rec.SceneSource(env_sphere_scene(mi), RES)
    assert [m.label for m in src.materials] == ["metal.bsdf", "plastic.bsdf"]
    assert [m.rough_metal for m in src.materials] == [True, False]

    def flags(scene):
        return {s.id(): "multiscatter=true" in str(s.bsdf()) for s in scene.shapes()}
    assert flags(src.load({0})) == {"metal": True, "plastic": False}
    assert flags(src.load({1})) == {"metal": False, "plastic": True}
    import scenes
    xml = rec.SceneSource(scenes.path("cornell_pbr"), RES)
    assert [m.rough_metal for m in xml.materials] == [True, False]  # metal at roughness 0.25
    f = flags(xml.load({0}))
    assert f["metal_sphere"] and not f["plastic_sphere"]


def test_ctrl_c_keeps_what_was_measured(mi, monkeypatch, tmp_path):
    from shading.tools import recommend as rec
    real, calls = rec.measure, []

    def interrupted_measure(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)
    monkeypatch.setattr(rec.search, "measure", interrupted_measure)
    with pytest.raises(rec.RecommendError) as e:
        shading.recommend(env_sphere_scene(mi), relmse=1e-9, resolution=(8, 6), ref_spp=16,
                          max_ref_spp=16, progress=False, cache_dir=False, out=str(tmp_path),
                          bench_results=NO_BENCH)
    assert "interrupted" in str(e.value)
    with open(os.path.join(str(tmp_path), "recommendation.json")) as f:
        saved = json.load(f)
    assert saved["interrupted"] is True and saved["rendered"] == 2


def test_time_budget_picks_most_accurate_within_it(mi, small_search):
    budget = 0.2
    res = shading.recommend(env_sphere_scene(mi), time_budget=budget, resolution=(8, 6),
                            ref_spp=64, max_ref_spp=64, progress=False, cache_dir=False,
                            feature_checks=False, bench_results=NO_BENCH)
    fits = [c for c in res["candidates"] if c["time_s"] <= budget]
    assert res["flip"] == min(c["flip"] for c in fits)
    assert res["time_s"] <= budget


class _FakeSearch:
    """A Search whose candidates are a formula: error = 1 - 0.45 b - 0.05 a
    over parts A (a in 0..1) and B (b in 0..2); the camera spp changes
    nothing.  Tolerance 0.12: only b = 2 meets it."""
    metric, tol, time_budget = "flip", 0.12, None

    def __init__(self):
        self.candidates = []

    def meets(self, c):
        return c["flip"] <= self.tol

    def fits(self, c):
        return True

    def done(self, c):
        return self.meets(c)

    def run(self, label, integrator, spp, ms_label, ms, config=None):
        for c in self.candidates:
            if c["label"] == label:
                return c
        a, b = config["A"]["a"], config["B"]["b"]
        c = {"label": label, "flip": 1.0 - 0.45 * b - 0.05 * a, "time_s": 0.01 * (1 + a + b),
             "a": a, "b": b, "spp": spp}
        self.candidates.append(c)
        return c


def test_greedy_takes_the_best_step_one_part_at_a_time():
    from shading.tools import recommend as rec
    S = _FakeSearch()
    fronts = {"A": {"options": [{"a": 0}, {"a": 1}]},
              "B": {"options": [{"b": 0}, {"b": 1}, {"b": 2}]}}
    rec.search_deferred(S, fronts, [])
    # start (a0 b0); round 1: a1, b1, spp 2 -> b1 gains most; round 2 from
    # (a0 b1): a1, b2 (meets), spp 2 -> stop.  7 of the 2 x 3 x 4 = 24.
    assert len(S.candidates) == 7
    met = [c for c in S.candidates if S.meets(c)]
    assert [(c["a"], c["b"], c["spp"]) for c in met] == [(0, 2, 1)]
    # every candidate differs from the one it stepped from in one part only
    assert all(c["a"] + c["b"] + rec.search.DEFERRED_SPP.index(c["spp"]) <= 2 for c in S.candidates)


USER_XML = """<scene version="3.0.0">
    <default name="resx" value="16"/>
    <default name="resy" value="12"/>
    <integrator type="path_ref"><integer name="max_depth" value="2"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="$resx"/><integer name="height" value="$resy"/>
            <rfilter type="box"/></film>
    </sensor>
    <shape type="sphere" id="ball">
        <bsdf type="pbr"><float name="metallic" value="1"/><float name="roughness" value="0.8"/></bsdf>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.7, 0.7, 0.7"/></emitter>
</scene>
"""


def test_reference_key_has_variant_and_code_version():
    """The cache key changes with the Mitsuba variant and the code version
    (and nothing else of these held equal)."""
    from shading.tools import recommend as rec
    args = ("builder:cornell_pbr", (32, 24), {"type": "path_ref", "max_depth": 8}, {0})
    k = rec.reference_key(*args, "llvm_ad_rgb", "v1")
    assert k == rec.reference_key(*args, "llvm_ad_rgb", "v1")
    assert k != rec.reference_key(*args, "cuda_ad_rgb", "v1")
    assert k != rec.reference_key(*args, "scalar_rgb", "v1")
    assert k != rec.reference_key(*args, "llvm_ad_rgb", "v2")


def two_metals_scene(mi, res=RES):
    """A very rough near-white metal sphere (roughness 1: single-scattering
    GGX loses ~40 % of its energy, which Kulla-Conty restores) beside a
    smooth-ish one (roughness 0.25: ~2 %), under a constant environment."""
    d = env_sphere_scene(mi)
    d["sensor"]["film"]["width"], d["sensor"]["film"]["height"] = res
    d["metal"]["bsdf"] = {"type": "pbr", "metallic": 1.0, "roughness": 1.0,
                          "base_color": {"type": "rgb", "value": [0.95, 0.95, 0.95]}}
    d["plastic"]["bsdf"] = {"type": "pbr", "metallic": 1.0, "roughness": 0.25,
                            "base_color": {"type": "rgb", "value": [0.95, 0.95, 0.95]}}
    return d


class _NoBar:
    def set_description(self, *a):
        pass

    def update(self, *a):
        pass


def test_material_notes_on_masks(mi):
    """Chosen: deferred (sh + split-sum under a constant environment) with
    multiscatter off against a path_ref reference with it on.  On the
    rough sphere's pixels single scattering is far over the tolerance
    (keep multiscatter), on the smoother one's it is within it; each
    note's error is that of its own mask (the masks split the image)."""
    from shading.tools import recommend as rec
    src = rec.SceneSource(two_metals_scene(mi), RES)
    assert [m.rough_metal for m in src.materials] == [True, True]
    ref_scene = src.load({0, 1})
    ref, _ = rec.load_reference(src, ref_scene, {"type": "path_ref", "max_depth": 2}, 256,
                                {0, 1}, None)
    # at 32x24 a sphere's pixels are half silhouette, where deferred's 4
    # camera samples and the reference's 256 differ: FLIP ~0.12 on the
    # smoother sphere with or without multiscatter; single scattering at
    # roughness 1 measures ~0.67 (0.09 with Kulla-Conty).  A tolerance
    # between the two tells them apart; the whole image's FLIP would give
    # both spheres one verdict.
    tol = 0.2
    S = rec.Search(src, ref, "flip", tol, None, 0, _NoBar(), 2)
    fronts = rec.part_fronts(["environment"], [], "flip")
    config = {"environment": fronts["environment"]["options"][0], "spp": 4,
              "multiscatter": "off"}
    chosen = S.run(rec._deferred_label(config), rec._deferred_settings(config), 4, "off",
                   set(), config)
    notes, info = rec.material_notes(S, chosen, fronts)
    ms = {n["material"]: n for n in notes if n["feature"] == "multiscatter"}
    rough, smooth = ms["metal.bsdf"], ms["plastic.bsdf"]
    figures = [(n["error_chosen"], n["error_switched"]) for n in (rough, smooth)]
    assert rough["keep"] and rough["error_chosen"] > tol, figures
    assert rough["error_switched"] < rough["error_chosen"] - 0.02, figures
    assert not smooth["keep"] and smooth["error_chosen"] <= tol, figures
    assert "needs it" in rough["text"] and "not needed" in smooth["text"]
    # the masks: each sphere about a quarter of the frame, disjoint, left / right
    w, mats = rec.material_masks(S.scene(set()))
    m = {x["label"]: x["weight"] for x in mats}
    assert set(m) == {"metal", "plastic"}
    assert float(np.sum(m["metal"] * m["plastic"])) == 0.0
    half = RES[0] // 2
    assert m["metal"][:, :half].sum() > 0.95 * m["metal"].sum()
    assert m["plastic"][:, half:].sum() > 0.95 * m["plastic"].sum()
    # environment notes: split-sum within tolerance on the smoother sphere;
    # on the rough one Monte Carlo does not help (the missing energy is the
    # BSDF's): no material needs Monte Carlo
    env = {n["material"]: n for n in notes if n["feature"] == "environment"}
    assert not env["metal"]["needs_exact"] and not env["plastic"]["needs_exact"]
    assert "within tolerance" in env["plastic"]["text"]
    # two ms switches + one Monte Carlo environment render, none reused
    assert info["renders"] == 3 and info["reused"] == 0


def subsurface_scene(mi):
    """A subsurface sphere on a Lambert floor under a point light (the
    deferred subsurface hook's three methods all act under it)."""
    T = mi.ScalarTransform4f
    return {"type": "scene", "integrator": {"type": "path_ref", "max_depth": 4},
            "sensor": {"type": "perspective", "fov": 35.0,
                       "to_world": T().look_at(origin=[0, 1, 5], target=[0, 0, 0],
                                               up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 8, "height": 6,
                                "rfilter": {"type": "box"}}},
            "wax": {"type": "sphere", "radius": 1.0,
                    "bsdf": {"type": "subsurface",
                             "albedo": {"type": "rgb", "value": [0.8, 0.5, 0.3]},
                             "mfp": {"type": "rgb", "value": [0.3, 0.2, 0.1]}}},
            "floor": {"type": "rectangle",
                      "to_world": T().translate([0, -1, 0]) @ T().rotate([1, 0, 0], -90)
                      @ T().scale(3),
                      "bsdf": {"type": "lambert"}},
            "lamp": {"type": "point_light", "position": [2.0, 3.0, 2.0], "intensity": 20.0}}


def test_sss_candidates_only_with_subsurface(mi, small_search):
    """A scene with a subsurface material varies deferred's sss (none,
    preintegrated, screen_space: every one tried when none reaches the
    tolerance) and runs a path_ref ladder with method burley; the
    constant-environment scene (no subsurface material) has none of them
    (test_json_keys_and_integrator_loads)."""
    from shading.tools import recommend as rec
    with pytest.raises(rec.RecommendError) as e:
        shading.recommend(subsurface_scene(mi), relmse=1e-9, resolution=(8, 6), ref_spp=16,
                          max_ref_spp=16, progress=False, cache_dir=False,
                          feature_checks=False, bench_results=NO_BENCH)
    res = e.value.result
    assert "sss" in res["parts"] and res["scene_parts"]["subsurface_shapes"] == 1
    labels = [c["label"] for c in res["candidates"]]
    for method in ("none", "preintegrated", "screen_space"):
        assert any("sss=%s " % method in x for x in labels if x.startswith("deferred")), method
    assert any(x.startswith("path_ref") and x.endswith("sss=burley") for x in labels)
    assert not any(c.get("error") for c in res["candidates"]), res["failed"]


def test_user_xml_with_mitsuba_builtins(mi, small_search, tmp_path):
    """tests/data/user_builtins.xml: Mitsuba's own diffuse, roughconductor,
    roughplastic, point and area lights and path integrator.  The
    recommendation is made (path_ref where deferred cannot model a light),
    the reference follows the file's max_depth, and every visible material
    is masked."""
    path = os.path.join(os.path.dirname(__file__), "data", "user_builtins.xml")
    res = shading.recommend(path, flip=0.3, resolution=(16, 12), ref_spp=64, max_ref_spp=64,
                            progress=False, cache_dir=False, out=str(tmp_path),
                            bench_results=NO_BENCH)
    assert res["integrator"] is not None and res["flip"] <= 0.3
    assert isinstance(mi.load_dict(dict(res["integrator"])), mi.Integrator)
    assert res["reference"]["integrator"]["max_depth"] == 4
    assert {m["material"] for m in res["material_masks"]} == {"floor_white", "gold_ball",
                                                             "plastic_ball"}
    for kind, error in res["failed"]:
        assert "\n" not in error


def test_rank_puts_the_fastest_candidate_within_tolerance_first():
    """Two candidates meet the tolerance: the faster ranks first, not the
    more accurate; those that miss it follow by error."""
    from types import SimpleNamespace
    from shading.tools import recommend as rec
    cands = [{"label": "accurate", "meets": True, "time_s": 0.5, "flip": 0.01},
             {"label": "fast", "meets": True, "time_s": 0.1, "flip": 0.04},
             {"label": "miss", "meets": False, "time_s": 0.01, "flip": 0.2}]
    S = SimpleNamespace(candidates=cands, time_budget=None, metric="flip",
                        fits=lambda c: True)
    assert [c["label"] for c in rec._rank(S)] == ["fast", "accurate", "miss"]


def test_path_ladder_reaches_the_top_rung():
    """While the error keeps falling and nothing is good enough, the spp
    ladder doubles up to and including MAX_PATH_SPP."""
    from types import SimpleNamespace
    from shading.tools import recommend as rec
    ran = []

    def run(label, integ, spp, ms_label, ms, sss_method=None):
        ran.append(spp)
        return {"flip": 1.0 / spp}
    S = SimpleNamespace(max_depth=2, metric="flip", run=run, done=lambda c: False,
                        scene=lambda ms, sss=None: SimpleNamespace(emitters=lambda: []))
    rec.search_path(S, None)
    assert ran[-1] == rec.search.MAX_PATH_SPP and ran == [2 ** k for k in range(len(ran))]


def test_path_ref_chooses_lights_by_the_tree_where_they_are_many():
    """From BVH_LIGHTS emitters on, path_ref's ladders and reference choose
    their light by the light BVH (the many-lights family's finding)."""
    from types import SimpleNamespace
    from shading.tools.recommend import search
    few = SimpleNamespace(emitters=lambda: [0] * (search.BVH_LIGHTS - 1))
    many = SimpleNamespace(emitters=lambda: [0] * search.BVH_LIGHTS)
    assert "light_sampler" not in search.path_integrator(2, few)
    assert search.path_integrator(3, many) == {"type": "path_ref", "max_depth": 3,
                                               "light_sampler": "bvh"}


def test_every_bench_method_maps_onto_its_part_and_unknown_knobs_are_errors():
    """Each deferred method of a part's bench family gives that part's
    settings (its knob owned or declared borrowed), and a method whose knob
    the part neither owns nor borrows is refused instead of silently
    dropped."""
    from dataclasses import replace
    from shading.tools import recommend as rec
    from shading.tools.bench import catalog
    n = 0
    for part in rec.PARTS.values():
        for m in catalog.METHODS.values():
            if m.family == part.family and m.name.startswith("deferred"):
                for b in m.budgets:
                    opt = part.option(m.name, b)
                    assert set(opt) <= set(part.keys), (part.name, m.name, opt)
                    n += 1
    assert n > 30
    area = rec.PARTS["area"]
    with pytest.raises(rec.parts.KnobError, match="does not own deferred_area_mc's knob"):
        replace(area, keys=("area",)).option("deferred_area_mc", 16)


# ---------------------------------------------------------------------------
# Measuring where the asset is (issue 23)
# ---------------------------------------------------------------------------

def test_coverage_of_a_sphere_is_its_projected_area():
    """An orthographic camera whose film spans 2 x 2 world units sees a
    sphere of radius 0.6 as a disc: covered fraction pi 0.36 / 4 = 0.28274
    (the stratified 16 x 16 rays per pixel err only on the rim's pixels)."""
    import mitsuba as mi
    from shading.tools.recommend.measuring import coverage
    scene = mi.load_dict({
        "type": "scene",
        "sensor": {"type": "orthographic",
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0],
                                                              up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 32, "height": 32}},
        "ball": {"type": "sphere", "radius": 0.6}})
    cov = coverage(scene)
    assert cov.shape == (32, 32)
    assert cov.mean() == pytest.approx(np.pi * 0.36 / 4, rel=2e-3)
    assert cov[16, 16] == 1.0 and cov[0, 0] == 0.0
    # a scene filling the frame needs no weights
    full = mi.load_dict({"type": "scene", "sensor": scene.sensors()[0],
                         "wall": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(10)}})
    assert coverage(full) is None


def test_weighted_errors_ignore_what_the_asset_does_not_cover():
    """The same error on the asset and a different one on the background:
    weighted by coverage, only the asset's counts; unweighted, both."""
    from shading.tools.bench import metrics
    from shading.tools.recommend.measuring import errors
    ref = np.full((8, 8, 3), 0.5)
    img = ref.copy()
    img[:, :4] *= 1.1                       # the asset (left half): 10 % too bright
    img[:, 4:] = 0.0                        # the background: black instead of 0.5
    w = np.zeros((8, 8))
    w[:, :4] = 1.0
    e = errors(img, ref, w)
    expect = (0.05 ** 2) / (0.25 + metrics.RELMSE_EPS)
    assert e["relmse"] == pytest.approx(expect, rel=1e-9)
    assert e["relmse_frame"] == pytest.approx((expect + 0.25 / (0.25 + metrics.RELMSE_EPS)) / 2,
                                              rel=1e-9)
    if metrics.flip_available():
        assert e["flip"] < e["flip_frame"]
    with pytest.raises(ValueError, match="weight 0"):
        metrics.relmse(img, ref, weights=np.zeros((8, 8)))


def test_indirect_verdict_says_when_a_scene_needs_indirect_light():
    """An outdoor scene whose direct light meets the tolerance needs none;
    an interior where only indirect light reaches it needs it, and the
    sentence says whether deferred with it meets the tolerance."""
    from shading.tools.recommend import indirect_verdict

    def cand(flip, **integ):
        return {"integrator": dict({"type": "deferred"}, **integ), "flip": flip}
    path = {"integrator": {"type": "path_ref"}, "flip": 0.03}
    outdoor = [cand(0.04), cand(0.03, indirect_diffuse="probes"), path]
    assert indirect_verdict(outdoor, outdoor[0], True, "flip", 0.05).startswith("not needed")
    assert indirect_verdict(outdoor, path, True, "flip", 0.05).startswith("not needed")
    interior = [cand(0.45), cand(0.04, indirect_diffuse="probes"), path]
    v = indirect_verdict(interior, interior[1], True, "flip", 0.05)
    assert v.startswith("needed") and "probes" in v
    dark = [cand(0.45), cand(0.12, indirect_diffuse="probes"), path]
    v = indirect_verdict(dark, path, True, "flip", 0.05)
    assert v.startswith("needed") and "0.45" in v and "0.12" in v and "path tracing" in v
    assert indirect_verdict(dark, path, False, "flip", 0.05).startswith("not in the reference")

"""The bench on a Ray cluster (``bench --executor ray``): a local cluster of
2 CPUs reproduces the in-process run's errors exactly, records where each
cell ran, and retries a cell that fails or loses its worker.

Ray is an optional extra (``pip install '.[distributed]'``): without it the
module is skipped."""
import csv
import os

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="ray not installed: pip install '.[distributed]' "
                                        "to test bench --executor ray")

from shading.tools.bench import executors as ex  # noqa: E402
from shading.tools.bench import run as bench_run  # noqa: E402

#: Two scenes: cornell with two methods at their two tiny budgets (4 cells
#: and a reference), and a direct-lighting scene (its own reference at
#: max_depth 2 and a full one) with its path_ref baseline (2 cells).
SCENES, METHODS = ["cornell", "area_rectangle"], ["path", "direct", "path_ref_area"]
N_ROWS = 6

#: Columns that must not depend on where or when a cell ran (same seeds).
EXACT = ("scene", "method", "family", "knob", "budget", "spp", "relmse", "relmse_sd", "flip",
         "flip_sd", "relmse_full", "flip_full", "nonfinite", "repeats", "width", "height")


@pytest.fixture(scope="module")
def cluster():
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    cache = str(tmp_path_factory.mktemp("cache_local"))
    return bench_run.run_bench("tiny", cache_dir=cache, scene_names=SCENES,
                               method_names=METHODS, progress=False)


def _ray_run(tmp_path, **kw):
    # a cache of its own: the workers render the reference, not read the local run's
    return bench_run.run_bench("tiny", cache_dir=str(tmp_path / "cache"), scene_names=SCENES,
                               method_names=METHODS, progress=False, executor="ray", **kw)


def _assert_same_errors(a, b):
    assert len(a["rows"]) == len(b["rows"]) == N_ROWS
    for ra, rb in zip(a["rows"], b["rows"]):
        assert {k: ra[k] for k in EXACT} == {k: rb[k] for k in EXACT}
    for s in SCENES:
        np.testing.assert_array_equal(a["images"][s], b["images"][s])
    assert list(a["images_full"]) == list(b["images_full"]) == ["area_rectangle"]
    np.testing.assert_array_equal(a["images_full"]["area_rectangle"],
                                  b["images_full"]["area_rectangle"])
    # the full reference reached the measurements: its errors are not the own ones
    area = [r for r in b["rows"] if r["scene"] == "area_rectangle"]
    assert all(r["relmse_full"] != r["relmse"] for r in area)


def test_ray_run_reproduces_the_in_process_run(cluster, local_run, tmp_path):
    b = _ray_run(tmp_path)
    assert not b["references"]["cornell"]["cached"]  # rendered on a worker
    assert not b["references_full"]["area_rectangle"]["cached"]
    _assert_same_errors(local_run, b)
    for r in local_run["rows"] + b["rows"]:
        assert r["host"] and r["variant"] == "llvm_ad_rgb" and r["time_s"] > 0
    assert b["references"]["cornell"]["host"] and b["meta"]["executor"] == "ray"
    assert local_run["meta"]["executor"] == "local"


@pytest.mark.parametrize("key, how", [("cornell/direct/4", "raise"),
                                      ("cornell/reference", "exit"),
                                      ("area_rectangle/reference_full", "exit")])
def test_a_failed_cell_or_lost_worker_is_retried(cluster, local_run, tmp_path, monkeypatch,
                                                 key, how):
    """A measurement that raises, and a reference or full reference whose
    worker dies (its measurements wait for the retry), are retried: every
    row is there, with the errors of the in-process run."""
    marker_dir = tmp_path / "marker"
    marker_dir.mkdir()
    monkeypatch.setenv(ex.FAIL_ENV, key)
    monkeypatch.setenv(ex.FAIL_MODE_ENV, how)
    monkeypatch.setenv(ex.FAIL_DIR_ENV, str(marker_dir))
    b = _ray_run(tmp_path)
    assert len(os.listdir(marker_dir)) == 1  # the first attempt did fail
    _assert_same_errors(local_run, b)


def test_a_cell_that_keeps_failing_stops_the_run_naming_it(cluster, tmp_path, monkeypatch):
    monkeypatch.setenv(ex.FAIL_ENV, "cornell/path/1")
    monkeypatch.setenv(ex.FAIL_DIR_ENV, str(tmp_path))
    with pytest.raises(ex.CellError, match="cornell/path/1"):
        _ray_run(tmp_path, retries=0)


def test_cells_put_the_references_first():
    cells = ex.make_cells(*bench_run.plan("tiny", SCENES, METHODS)[:2], [])
    assert [c.kind for c in cells] == ["reference", "reference", "reference_full"] + \
        ["measure"] * N_ROWS
    assert [c.key for c in cells[:3]] == ["cornell/reference", "area_rectangle/reference",
                                          "area_rectangle/reference_full"]
    assert [c.key for c in cells[3:]] == ["cornell/path/1", "cornell/path/4",
                                          "cornell/direct/1", "cornell/direct/4",
                                          "area_rectangle/path_ref_area/1",
                                          "area_rectangle/path_ref_area/4"]


def test_local_executor_retries_too(local_run, tmp_path, monkeypatch):
    monkeypatch.setenv(ex.FAIL_ENV, "cornell/reference")
    monkeypatch.setenv(ex.FAIL_DIR_ENV, str(tmp_path))
    b = bench_run.run_bench("tiny", cache_dir=str(tmp_path / "cache"), scene_names=SCENES,
                            method_names=METHODS, progress=False)
    assert len([f for f in os.listdir(tmp_path) if f.startswith("shading-bench-fail")]) == 1
    _assert_same_errors(local_run, b)


def test_a_gpu_cell_asks_ray_for_a_gpu_and_cuda():
    """Untested on a GPU: the request and the variant only."""
    scene = bench_run.plan("tiny", SCENES, METHODS)[0][0]
    assert ex.task_options(ex.Cell(ex.REFERENCE, scene, gpu=True))["num_gpus"] == 1
    assert ex.task_options(ex.Cell(ex.REFERENCE, scene))["num_gpus"] == 0
    assert ex.GPU_VARIANT == "cuda_ad_rgb"


def test_cli_writes_host_and_variant_columns(cluster, tmp_path):
    from shading.cli import main
    rc = main(["bench", "--tiny", "--executor", "ray", "--scenes", *SCENES, "--methods",
               *METHODS, "--out", str(tmp_path), "--cache", str(tmp_path / "cache"),
               "--no-progress", "--no-stability"])
    assert rc == 0
    with open(tmp_path / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == N_ROWS
    assert all(r["host"] and r["variant"] == "llvm_ad_rgb" for r in rows)


def test_cli_rejects_ray_options_without_ray(tmp_path, capsys):
    from shading.cli import main
    rc = main(["bench", "--tiny", "--address", "auto", "--out", str(tmp_path),
               "--no-progress"])
    assert rc == 2 and "--executor ray" in capsys.readouterr().err


def test_cli_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    import sys
    from shading.cli import main
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    rc = main(["bench", "--tiny", "--executor", "ray", "--out", str(tmp_path),
               "--no-progress"])
    assert rc == 2 and "pip install '.[distributed]'" in capsys.readouterr().err

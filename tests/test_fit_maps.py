"""The fitting chart (shading.tools.bench.fit_maps) in 'tiny' mode: it
runs through path_ref and deferred, its figure and report section are
written, and the environment fit through deferred lowers its loss.  That
last check is the plumbing only: the background's pixels see the
environment directly, so the loss falls even without the gradients
through sh and split_sum (tests/test_env_gradients.py checks those,
against central differences).  The figures' accuracy is the full and
quick runs' business (REPORT.md)."""
import os

import numpy as np
import pytest

from shading.tools.bench import fit_maps


@pytest.fixture(scope="module")
def maps():
    return fit_maps.run_fit_maps("tiny", progress=False)


def test_both_fits_through_each_integrator(maps):
    for kind in ("materials", "environment"):
        assert set(maps[kind]) == set(fit_maps.INTEGRATORS)
        for label, c in maps[kind].items():
            assert c["s_per_iter"] > 0 and np.isfinite(c["error"]), (kind, label)


def test_the_environment_fit_through_deferred_lowers_its_loss(maps):
    c = maps["environment"]["deferred sh + split_sum"]
    assert c["loss_last"] < c["loss_first"], c


def test_figure_and_report(maps, tmp_path):
    figs = fit_maps.all_figures(maps, str(tmp_path / "figures"))
    assert os.path.getsize(figs["fitting"]) > 5000
    text = fit_maps.report_section(maps, str(tmp_path))
    assert "## Fitting: speed against accuracy" in text
    assert "figures/fitting_speed_accuracy.png" in text
    assert text.count("deferred sh + split_sum") == 2
    assert "%.3f" % fit_maps.start_error() in text

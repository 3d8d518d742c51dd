"""The many-lights bench family (shading.tools.bench.many_lights).

``at_time`` against a closed form: on a curve error = c / t (Monte Carlo
at a fixed cost per sample) log-log interpolation is exact, inside the
curve and extrapolated past its ends.  The family itself in 'tiny' mode:
every light count, method and spp measured, culled equal to unculled, the
figure and the report's table written; its figures' accuracy is the full
run's business (the sampler's correctness: tests/test_light_sampler.py).
"""
import os

import numpy as np
import pytest

from shading.tools.bench import many_lights as M


def test_error_at_equal_time_on_the_monte_carlo_rate():
    curve = [(t, 0.4 / t) for t in (0.01, 0.04, 0.16, 0.64)]
    for t in (0.01, 0.02, 0.1, 0.5, 0.005, 2.0):
        assert M.at_time(curve, t) == pytest.approx(0.4 / t, rel=1e-9)
    assert M.at_time(curve[::-1], 0.02) == pytest.approx(20.0, rel=1e-9)   # any order
    assert M.at_time([(0.1, 0.3)], 5.0) == 0.3
    assert np.isnan(M.at_time([], 1.0))


def test_tiny_family_figure_and_report(tmp_path):
    maps = M.run_many_lights("tiny", progress=False)
    assert sorted(maps["counts"]) == list(M.LIGHTS["tiny"])
    for n, c in maps["counts"].items():
        assert c["deferred"]["time_s"] > 0 and np.isfinite(c["deferred"]["relmse"])
        assert c["equal"] < 1e-5                          # culled == unculled
        for s in M.SAMPLERS:
            assert set(c["path_ref"][s]["spp"]) == set(M.SPP["tiny"])
            assert np.isfinite(c["path_ref"][s]["relmse_equal"])
    figs = M.all_figures(maps, str(tmp_path / "figures"))
    assert os.path.getsize(figs["many lights"]) > 5000
    text = M.report_section(maps, str(tmp_path))
    assert "## Many lights" in text and "figures/many_lights.png" in text
    rows = [l for l in text.splitlines() if l.startswith("| 1") or l.startswith("| 16")]
    assert len(rows) == 2 and all(r.count("|") == 10 for r in rows), rows

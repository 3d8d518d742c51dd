"""The notebooks committed with their outputs (issue 27): 03-06 run
headless at a tiny size (nbclient, as tests/nbrun.py runs the others),
and their committed outputs are current — made with the code version of
this checkout (shading.usercache.code_version: the plugins, scenes and
math), or this test names the notebook to regenerate and the command."""
import os

import nbformat
import pytest

from nbrun import NOTEBOOKS, run_notebook

import sys
sys.path.insert(0, str(NOTEBOOKS))
from regenerate import WITH_OUTPUTS  # noqa: E402

TINY = {"SHADING_NB_RES": "24", "SHADING_NB_REF_SPP": "16", "SHADING_NB_MODE": "tiny",
        "SHADING_NB_FLIP": "0.3"}


@pytest.mark.parametrize("name", WITH_OUTPUTS)
def test_notebook_runs_tiny(name, monkeypatch):
    for k, v in TINY.items():
        monkeypatch.setenv(k, v)
    _, text, images = run_notebook(name)
    assert name.split(".")[0] in text                    # its header line
    assert len(images) >= 2, name


@pytest.mark.parametrize("name", WITH_OUTPUTS)
def test_committed_outputs_are_current(name):
    import shading
    shading.set_variant()
    from shading.usercache import code_version
    nb = nbformat.read(str(NOTEBOOKS / name), as_version=4)
    made = nb.metadata.get("shading", {}).get("code_version")
    assert made == code_version(), (
        "notebooks/%s is stale: its outputs were made with code version %s, the code is %s; "
        "run: python notebooks/regenerate.py %s" % (name, made, code_version(), name))
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert any("image/png" in o.get("data", {}) for o in outputs), name
    assert not [o for o in outputs if o.get("output_type") == "error"], name
    # a modest size: the repository stays small
    assert os.path.getsize(NOTEBOOKS / name) < 1_500_000, name

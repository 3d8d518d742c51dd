"""Run the notebooks that are committed with their outputs at full size and
save them so, recording the code version they were made with (issue 27;
tests/test_notebooks.py fails, naming the notebook, when the code has
changed since):

    python notebooks/regenerate.py [03_realtime_methods.ipynb ...]

(no argument: every notebook of :data:`WITH_OUTPUTS`).  Runs each in a
fresh 'python3' kernel with cwd notebooks/, at the sizes the notebooks
default to (the SHADING_NB_* variables unset); widget state is not saved
(a plain viewer cannot show it; the figures are outputs of their own).
"""
from __future__ import annotations

import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

#: The notebooks committed with their outputs.
WITH_OUTPUTS = ("03_realtime_methods.ipynb", "04_where_methods_break.ipynb",
                "05_model_no_more.ipynb", "06_fit_with_approximations.ipynb")


def regenerate(name: str, timeout: int = 3600) -> float:
    import nbclient
    import nbformat
    import shading
    shading.set_variant()
    from shading.usercache import code_version
    for k in [k for k in os.environ if k.startswith("SHADING_NB_")]:
        del os.environ[k]
    path = os.path.join(HERE, name)
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": HERE}}).execute()
    nb.metadata.pop("widgets", None)
    nb.metadata["shading"] = {"code_version": code_version(),
                              "regenerated_by": "python notebooks/regenerate.py %s" % name}
    nbformat.write(nb, path)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(WITH_OUTPUTS)
    for name in names:
        name = os.path.basename(name)
        if name not in WITH_OUTPUTS:
            print("%s is not one of %s" % (name, ", ".join(WITH_OUTPUTS)), file=sys.stderr)
            return 2
        print("%s: %.0f s" % (name, regenerate(name)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fitting: speed against accuracy (issue 25.5).  The same targets, a
sphere of known geometry under an environment, rendered by ``path_ref``
(max_depth 2: one sphere has no inter-reflection, so that is the whole
image), are fitted by gradient descent (:func:`shading.tools.fit.fit`,
Adam) through each integrator of :data:`INTEGRATORS`:

- **materials**: the sphere's ``pbr`` base colour, roughness and
  metallic from a grey start, the environment known (``scenes.fit_sphere``,
  two views); the error is the largest absolute error over the five
  numbers;
- **environment**: a low-resolution environment's texels
  (``env.data``, ``ENV_SIZE``) from a constant start at its mean, seen in
  a chrome ball (``PROBE_BALL``) from four views; the error is the
  texels' relative L1 against the truth.

Per fit: seconds per iteration (the fit's wall time over its iterations:
``deferred``'s include its precompute, re-run at every step when the
environment is fitted) and the final parameter error, charted one
against the other.  ``deferred`` fits against an image it cannot
reproduce exactly (split sum, SH): its error floor is the approximation's
bias, ``path_ref``'s the noise of its gradients.  Pure measurement, like
the failure maps: :func:`run_fit_maps`, :func:`all_figures`,
:func:`report_section`; deterministic (fixed seeds), sized by run mode.
"""
from __future__ import annotations

import time
from typing import Dict

import numpy as np

from .charts import DPI, figure_link, markdown_table, single_figure

#: The integrators fitted through, by label: deferred with SH irradiance
#: and the split sum at a 32^2 prefiltered map (the fitted environment is
#: small); its irradiance map costs and fits the same (measured at
#: 'quick': 0.024 s and 3.3 s an iteration against SH's 0.027 and 2.9).
INTEGRATORS = {
    "path_ref": {"type": "path_ref", "max_depth": 2},
    "deferred sh + split_sum": {"type": "deferred", "ibl_diffuse": "sh",
                                "ibl_specular": "split_sum", "prefilter_res": 32},
}

#: The material's truth and start (scenes.fit_sphere's keys).
BC, RO, ME = ("sphere.bsdf.base_color.value", "sphere.bsdf.roughness.value",
              "sphere.bsdf.metallic.value")
TRUTH = {BC: (0.7, 0.3, 0.2), RO: 0.35, ME: 0.6}
START = {BC: 0.5, RO: 0.5, ME: 0.5}
#: The fitted environment's size (width, height), and the known material
#: it is fitted through: a chrome ball, the light probe of photography,
#: which shows every direction in reflection.
ENV_SIZE = (16, 8)
PROBE_BALL = {"base_color": (0.9, 0.9, 0.9), "roughness": 0.1, "metallic": 1.0}

#: Per mode: image side, spp per render, the targets' spp.
RES = {"full": 32, "quick": 24, "tiny": 8}
SPP = {"full": 4, "quick": 4, "tiny": 1}
TARGET_SPP = {"full": 1024, "quick": 512, "tiny": 16}
#: Per fit: Adam iterations per mode and learning rate (the environment's
#: patches are up to 8 bright: a larger step).
ITERS = {"materials": {"full": 200, "quick": 100, "tiny": 2},
         "environment": {"full": 100, "quick": 50, "tiny": 2}}
LR = {"materials": 0.05, "environment": 0.3}
SEED = 0


def _scene(kind: str, mode: str, integrator: dict):
    import mitsuba as mi
    import scenes
    if kind == "materials":
        d = scenes.fit_sphere(res=RES[mode], views=2, base_color=TRUTH[BC], roughness=TRUTH[RO],
                              metallic=TRUTH[ME])
    else:
        d = scenes.fit_sphere(res=RES[mode], views=4, **PROBE_BALL)
        d["env"] = {"type": "envmap", "bitmap": mi.Bitmap(env_truth())}
    d["integrator"] = dict(integrator)
    return mi.load_dict(d)


def env_truth() -> np.ndarray:
    """The environment fitted: scenes.patch_envmap at ENV_SIZE."""
    import scenes
    return scenes.patch_envmap(*ENV_SIZE)


def _targets(kind: str, mode: str):
    from .. import fit as F
    scene = _scene(kind, mode, INTEGRATORS["path_ref"])
    return [F.render(scene, sensor=i, spp=TARGET_SPP[mode], seed=1000 + i)
            for i in range(len(scene.sensors()))]


def start_error() -> float:
    """The environment fit's error at its start (every texel the mean)."""
    truth = env_truth()
    return float(np.abs(truth.mean() - truth).sum() / truth.sum())


def _env_texels(data: np.ndarray) -> np.ndarray:
    """The envmap's stored data (H, W + 2, 3: a wrap-around column on each
    side) without its padding."""
    return np.asarray(data)[:, 1:-1]


def fit_cell(kind: str, label: str, mode: str, targets) -> dict:
    """One fit: its seconds per iteration, final error and loss."""
    from .. import fit as F
    scene = _scene(kind, mode, INTEGRATORS[label])
    if kind == "materials":
        params = dict(START)
    else:
        params = {"env.data": float(env_truth().mean())}
    iters = ITERS[kind][mode]
    res = F.fit(scene, targets, params, iters=iters, lr=LR[kind], spp=SPP[mode], seed=SEED,
                lr_decay=0.1, progress=False)
    if kind == "materials":
        got = np.concatenate([np.ravel(res.values[k]) for k in (BC, RO, ME)])
        want = np.concatenate([np.ravel(TRUTH[k]) for k in (BC, RO, ME)])
        error = float(np.max(np.abs(got - want)))
    else:
        truth = env_truth()
        error = float(np.abs(_env_texels(res.values["env.data"]) - truth).sum() / truth.sum())
    return {"s_per_iter": res.seconds / max(iters, 1), "error": error, "iters": iters,
            "loss_first": float(res.loss[0]) if res.loss else float("nan"),
            "loss_last": float(res.loss[-1]) if res.loss else float("nan")}


def run_fit_maps(mode: str = "quick", progress: bool = True) -> dict:
    """Both fits through every integrator at ``mode``."""
    out = {"mode": mode, "seconds": {}, "res": RES[mode],
           "spp": SPP[mode], "target_spp": TARGET_SPP[mode], "env_size": ENV_SIZE}
    for kind in ("materials", "environment"):
        t0 = time.perf_counter()
        targets = _targets(kind, mode)
        cells = {}
        for label in INTEGRATORS:
            if progress:
                print("fitting: %s through %s" % (kind, label), flush=True)
            cells[label] = fit_cell(kind, label, mode, targets)
        out[kind] = cells
        out["seconds"][kind] = time.perf_counter() - t0
    return out


# ------------------------------------------------------------ figures
def chart(maps: dict, path: str) -> str:
    """Error against seconds per iteration, one panel per fit."""
    from .. import plots
    plt = plots.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.8))
    for ax, kind, ylabel in zip(axes, ("materials", "environment"),
                                ("largest abs. error of the 5 numbers",
                                 "texels' rel. L1")):
        for label, c in maps[kind].items():
            ax.scatter([c["s_per_iter"]], [c["error"]], s=40)
            ax.annotate(label, (c["s_per_iter"], c["error"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xscale("log")
        xs = [c["s_per_iter"] for c in maps[kind].values()]
        ax.set_xlim(min(xs) / 2.0, max(xs) * 8.0)      # room for the labels
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_xlabel("seconds per iteration")
        ax.set_ylabel(ylabel)
        ax.set_title("fitting the %s" % kind, fontsize=9)
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fitting: speed against accuracy (%d spp a render, targets path_ref %d spp)"
                 % (maps["spp"], maps["target_spp"]), fontsize=9)
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def all_figures(maps: dict, fig_dir: str) -> Dict[str, str]:
    """fitting_speed_accuracy.png in ``fig_dir``; stored in maps['figures']."""
    return single_figure(maps, fig_dir, "fitting", "fitting_speed_accuracy.png", chart, bool(maps.get("materials") and maps.get("environment")))


# ------------------------------------------------------------ report
def report_section(maps: dict, out_dir: str) -> str:
    figs = maps.get("figures", {})
    L = ["## Fitting: speed against accuracy\n",
         "Mode %s. Produced by `shading.tools.bench.fit_maps`: `scenes.fit_sphere` (a `pbr` "
         "sphere), targets rendered by `path_ref` at %d spp; Adam at %d spp a render, %d px "
         "images, the learning rate decaying to a tenth. Materials: base colour, roughness, "
         "metallic from 0.5 with the environment known, two views (error: largest absolute "
         "error of the five numbers). Environment: a %d x %d environment's texels from their "
         "mean, seen in a chrome ball (metallic 1, roughness 0.1) from four views (error: the texels' relative L1; the "
         "start's is %.3f). Seconds per iteration include deferred's precompute and its "
         "gradient path, re-run at every step and view when the environment changes.\n"
         % (maps["mode"], maps["target_spp"], maps["spp"], maps["res"], maps["env_size"][0],
            maps["env_size"][1], start_error())]
    L.append(figure_link(figs, "fitting", out_dir))
    for kind in ("materials", "environment"):
        if not maps.get(kind):
            continue
        L.append("**%s**\n" % kind)
        L += markdown_table("integrator", ["iterations", "s / iteration", "final error",
                                           "loss first", "loss last"],
                            [(label, ["%d" % c["iters"], "%.4f" % c["s_per_iter"],
                                      "%.4f" % c["error"], "%.3g" % c["loss_first"],
                                      "%.3g" % c["loss_last"]])
                             for label, c in maps[kind].items()])
        L.append("")
    return "\n".join(L)

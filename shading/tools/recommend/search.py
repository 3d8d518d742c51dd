"""The search: path_ref's spp ladders, then deferred's greedy walk up each
part's front, every configuration measured once (:class:`Search`), and the
ranking of what was measured (:func:`_rank`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .. import render
from ..bench import metrics
from .measuring import CANDIDATE_SEED, measure
from .parts import _deferred_label, _deferred_settings
from .source import SceneSource

#: A greedy step must lower the error by this fraction to count (below it
#: the difference is within the noise of one render).
MIN_GAIN = 0.02

#: path_ref ladder: spp doubling from 1 to this.
MAX_PATH_SPP = 256

#: The path_ref ladder stops when doubling the spp lowers the error by
#: less than this fraction (a biased model at its floor).
LADDER_MIN_GAIN = 0.05

#: Camera spp options of deferred (its primary hits: antialiasing).
DEFERRED_SPP = (1, 2, 4, 8)

#: Emitters from which path_ref (its ladders and the reference) chooses
#: the light it samples by the light BVH (light_sampler = bvh): on the
#: bench's many-lights family its relMSE at equal time is 0.5-0.6x the
#: uniform choice's at 4 lights and 1/2000 at 1024.
BVH_LIGHTS = 4


def path_integrator(max_depth: int, scene) -> dict:
    """path_ref's dict for ``scene``: the light BVH where it has
    BVH_LIGHTS emitters or more."""
    d = {"type": "path_ref", "max_depth": max_depth}
    if len(scene.emitters()) >= BVH_LIGHTS:
        d["light_sampler"] = "bvh"
    return d


# ---------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------

@dataclass
class Candidate:
    """One configuration rendered and measured: what was rendered (label,
    integrator settings, spp, multiscatter, subsurface method, the part
    configuration of a deferred candidate) and what it measured (times,
    errors, the seed of its image, the image; ``error``: why it could not
    render).  ``c[name]`` reads a field by name (the search compares
    ``c[S.metric]``, the metric chosen at run time)."""
    label: str
    integrator: dict
    spp: int
    multiscatter: str
    ms: object
    config: Optional[dict]
    sss_method: Optional[str]
    time_s: float
    first_s: float
    precompute_s: float
    flip: float
    relmse: float
    seed: int
    flip_frame: float = math.nan
    relmse_frame: float = math.nan
    image: object = None
    error: Optional[str] = None
    meets: Optional[bool] = None

    def __getitem__(self, name):
        return getattr(self, name)

    def __setitem__(self, name, value):
        setattr(self, name, value)

    def get(self, name, default=None):
        return getattr(self, name, default)


@dataclass
class Search:
    source: SceneSource
    reference: np.ndarray
    metric: str
    tol: float
    time_budget: Optional[float]
    repeats: int
    bar: object
    max_depth: int
    #: per-pixel coverage of the asset (measuring.coverage): the tolerance
    #: applies on the pixels the scene covers; None: the whole frame
    weights: Optional[np.ndarray] = None
    #: how the user sees the images (exposure, tone mapper): what FLIP judges
    display: metrics.Display = metrics.RAW
    scenes: Dict[object, object] = field(default_factory=dict)
    candidates: List[Candidate] = field(default_factory=list)
    #: renders made for the per-material notes only (errors, no timing)
    extras: List[Candidate] = field(default_factory=list)
    #: why denoised path tracing was not a candidate (None: it was)
    denoised_note: Optional[str] = None

    def scene(self, ms, sss_method: Optional[str] = None):
        key = (None if ms is None else frozenset(ms), sss_method)
        if key not in self.scenes:
            self.scenes[key] = self.source.load(ms, sss_method=sss_method)
        return self.scenes[key]

    def meets(self, c: dict) -> bool:
        return bool(np.isfinite(c[self.metric]) and c[self.metric] <= self.tol)

    def fits(self, c: dict) -> bool:
        return self.time_budget is None or c["time_s"] <= self.time_budget

    def done(self, c: dict) -> bool:
        """Whether the search along this line can stop at ``c``."""
        if self.time_budget is not None:
            return not self.fits(c)
        return self.meets(c)

    def _measure(self, ms, sss_method, integrator, spp, repeats, seed) -> dict:
        try:
            return measure(self.scene(ms, sss_method), integrator, spp, self.reference,
                           repeats, seed, weights=self.weights, display=self.display)
        except (RuntimeError, TypeError, ValueError) as e:
            # an integrator that cannot render this scene (e.g. deferred on
            # a light type it does not model): kept as a failed candidate
            return {"time_s": math.inf, "first_s": math.inf, "precompute_s": 0.0,
                    "flip": math.inf, "relmse": math.inf, "flip_frame": math.inf,
                    "relmse_frame": math.inf, "seed": int(seed), "image": None,
                    "error": _root_cause(e)}

    def _record(self, label, integrator, spp, ms_label, ms, config, sss_method, repeats,
                seed) -> dict:
        """One configuration rendered and measured: its settings and errors."""
        m = self._measure(ms, sss_method, integrator, spp, repeats, seed)
        return Candidate(label=label, integrator=dict(integrator), spp=int(spp),
                         multiscatter=ms_label, ms=ms, config=config, sss_method=sss_method,
                         **m)

    def bound(self) -> Optional[float]:
        """The frame time of the fastest candidate within the tolerance so
        far (None with a time budget or before one is found): a candidate
        slower than it cannot be chosen."""
        if self.time_budget is not None:
            return None
        times = [c["time_s"] for c in self.candidates if c["meets"]]
        return min(times) if times else None

    def find(self, label: str) -> Optional[dict]:
        """A candidate or note render already made under ``label``."""
        for c in self.candidates + self.extras:
            if c["label"] == label:
                return c
        return None

    def run(self, label: str, integrator: dict, spp: int, ms_label: str, ms, config=None,
            sss_method: Optional[str] = None):
        for c in self.candidates:  # a configuration is rendered once
            if c["label"] == label:
                return c
        self.bar.set_description(label[:60])
        c = self._record(label, integrator, spp, ms_label, ms, config, sss_method,
                         self.repeats, CANDIDATE_SEED)
        c["meets"] = self.meets(c)
        self.candidates.append(c)
        self.bar.update(1)
        return c

    def extra(self, label: str, integrator: dict, spp: int, ms_label: str, ms, config=None,
              sss_method: Optional[str] = None, seed: int = CANDIDATE_SEED):
        """A render for the notes (reused if made already): its image and
        errors, no warm timing; counted in ``extras``."""
        c = self.find(label)
        if c is not None:
            return c
        self.bar.set_description(("note " + label)[:60])
        c = self._record(label, integrator, spp, ms_label, ms, config, sss_method, 0, seed)
        self.extras.append(c)
        self.bar.update(1)
        return c


def _root_cause(e: BaseException) -> str:
    """The innermost cause of ``e`` (Dr.Jit wraps a plugin's error in its
    own), on one line."""
    while e.__cause__ is not None:
        e = e.__cause__
    return render.one_line(e)


def _ms_options(source: SceneSource) -> List[Tuple[str, object]]:
    """(label, ms set) per multiscatter setting to try; [] if not varied."""
    n = len(source.materials)
    if not any(m.rough_metal for m in source.materials) or source.kind == "scene":
        return []
    return [("off", set()), ("on", set(range(n)))]


def search_deferred(S: Search, fronts: Dict[str, dict], ms_opts) -> None:
    """Greedy: from the cheapest option of every part, one part a step up
    its front per round (the other parts kept), keeping the step that
    lowers the error most by at least :data:`MIN_GAIN`; a part whose step
    gains nothing is probed one option further the next round, until every
    part's front is exhausted or a candidate meets the tolerance (with a
    time budget: until every step is over it)."""
    axes = {p: f["options"] for p, f in fronts.items()}
    axes["spp"] = list(DEFERRED_SPP)
    if ms_opts:
        axes["multiscatter"] = ms_opts
    index = {p: 0 for p in axes}

    def measure_at(idx):
        config = {p: axes[p][i][0] if p == "multiscatter" else axes[p][i]
                  for p, i in idx.items()}
        ms = axes["multiscatter"][idx["multiscatter"]] if "multiscatter" in idx else (None, None)
        return S.run(_deferred_label(config), _deferred_settings(config), config["spp"],
                     ms[0] or "as declared", ms[1], config)

    def beaten(c):
        # slower than a candidate already within tolerance (path_ref's ladder
        # runs first): it cannot be chosen, nor can any step up from it (the
        # options of a front are ordered by cost)
        bound = getattr(S, "bound", lambda: None)()
        return bound is not None and c["time_s"] >= bound

    current = measure_at(index)
    if current.get("error"):
        return          # deferred cannot render this scene: nothing to step from
    # per part, how far up its front the next probe looks: a part whose next
    # option gains nothing (a plateau of near-equal options on the front)
    # looks one further the next round instead of being given up
    reach = {p: 1 for p in axes}
    blocked = set()     # parts whose next option is already beaten
    while not S.done(current) and not beaten(current):
        steps = []
        for p in axes:
            if p not in blocked and index[p] + reach[p] < len(axes[p]):
                idx = dict(index, **{p: index[p] + reach[p]})
                steps.append((p, idx, measure_at(idx)))
        if not steps:
            return
        if S.time_budget is None and any(S.meets(c) for _, _, c in steps):
            return
        blocked |= {p for p, _, c in steps if beaten(c)}
        gaining = [(p, i, c) for p, i, c in steps if S.fits(c) and not beaten(c)
                   and c[S.metric] < current[S.metric] * (1.0 - MIN_GAIN)]
        if not gaining:
            for p, _, _ in steps:
                reach[p] += 1
            continue
        p, idx, best = min(gaining, key=lambda pic: (pic[2][S.metric], pic[2]["time_s"]))
        index, current = idx, best
        reach = {q: 1 for q in axes}


def _sss_methods(source: SceneSource) -> List[Optional[str]]:
    """path_ref's subsurface transport per ladder: as declared (None), and
    the Christensen-Burley profile for every subsurface material where one
    of them declares the random walk (the profile is a model, the walk the
    reference's transport: its error is measured, not assumed)."""
    if any(m.method != "burley" for m in source.subsurface):
        return [None, "burley"]
    return [None]


def _path_label(spp: int, ms_label: str, sss_method: Optional[str]) -> str:
    return "path_ref spp=%d ms=%s%s" % (spp, ms_label,
                                         " sss=%s" % sss_method if sss_method else "")


def search_path(S: Search, ms_opts, sss_methods=(None,)) -> None:
    """path_ref at doubling spp per multiscatter setting; where the scene
    has subsurface materials, one more ladder with ``method = burley``
    (at the reference's multiscatter setting)."""
    ladders = [(ms_label, ms, None) for ms_label, ms in (ms_opts or [("as declared", None)])]
    ref_ms = ladders[-1]
    ladders += [(ref_ms[0], ref_ms[1], m) for m in sss_methods if m is not None]
    for ms_label, ms, sss_method in ladders:
        integ = path_integrator(S.max_depth, S.scene(ms, sss_method))
        _ladder(S, lambda spp: _path_label(spp, ms_label, sss_method), integ, ms_label, ms,
                sss_method)


def search_denoised(S: Search, ms_opts) -> None:
    """Denoised path tracing, the competitor a user would pick: path_ref
    and Open Image Denoise (with the albedo and normal images) at doubling
    spp, at the reference's multiscatter setting; where it cannot run,
    ``S.denoised_note`` says why."""
    from ..bench.registry import denoised
    ms_label, ms = (ms_opts or [("as declared", None)])[-1]
    S.denoised_note = denoised_skipped(S, ms)
    if S.denoised_note is None:
        integ = denoised(path_integrator(S.max_depth, S.scene(ms)), aux=True)
        _ladder(S, lambda spp: "path_ref + OIDN spp=%d ms=%s" % (spp, ms_label), integ,
                ms_label, ms, None)


def denoised_skipped(S: Search, ms) -> Optional[str]:
    """Why denoised path tracing is not a candidate here (None: it is): the
    optional denoiser missing, or a film whose filter splats samples (the
    denoiser then leaves the noise: shading.tools.denoise)."""
    from ..denoise import EXTRA, available, splatting_filter
    if not available():
        return "not tried: the optional package pyoidn is not installed (%s)" % EXTRA
    splats = splatting_filter(S.scene(ms).sensors()[0].film())
    if splats:
        return ("not tried: the film's %s filter splats samples into neighbouring pixels, "
                "which the denoiser cannot remove (render with a box filter)" % splats)
    return None


def _ladder(S: Search, label, integ: dict, ms_label: str, ms, sss_method) -> None:
    """``integ`` at doubling spp until the tolerance is met or the error
    stops falling (a biased model's floor)."""
    prev, spp = None, 1
    while spp <= MAX_PATH_SPP:
        c = S.run(label(spp), integ, spp, ms_label, ms, sss_method=sss_method)
        if c.get("error") or S.done(c):
            break
        if prev is not None and not c[S.metric] < prev[S.metric] * (1 - LADDER_MIN_GAIN):
            break
        prev, spp = c, spp * 2


def _rank(S: Search) -> List[dict]:
    def key(c):
        if S.time_budget is not None:
            return (not S.fits(c), c[S.metric] if np.isfinite(c[S.metric]) else math.inf)
        return (not c["meets"], c["time_s"] if c["meets"] else c[S.metric])
    return sorted(S.candidates, key=key)

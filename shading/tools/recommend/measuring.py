"""Rendering and measuring one candidate: its image at its seed (errors
against the reference) and its median warm frame time."""
from __future__ import annotations

import statistics
import time

import numpy as np

from ..bench import metrics

#: Seed of each candidate's measured image (its warm timing renders use
#: the following seeds).
CANDIDATE_SEED = 1


# ---------------------------------------------------------------------------
# Measuring one candidate
# ---------------------------------------------------------------------------

def _render(scene, integrator, spp: int, seed: int) -> np.ndarray:
    import drjit as dr
    import mitsuba as mi
    img = mi.render(scene, integrator=integrator, spp=int(spp), seed=int(seed))
    dr.eval(img)
    dr.sync_thread()
    return np.array(img, dtype=np.float32)


def render_candidate(scene, integrator_dict: dict, spp: int, seed: int = CANDIDATE_SEED):
    """The image a candidate gives (the recommended configuration re-rendered)."""
    import mitsuba as mi
    return _render(scene, mi.load_dict(dict(integrator_dict)), spp, seed)


def measure(scene, integrator_dict: dict, spp: int, reference: np.ndarray,
            repeats: int = 2, seed: int = CANDIDATE_SEED) -> dict:
    """Errors of the image at ``seed`` and the median warm time of
    ``repeats`` renders (seeds after ``seed``)."""
    import mitsuba as mi
    integ = mi.load_dict(dict(integrator_dict))
    t0 = time.perf_counter()
    img = _render(scene, integ, spp, seed)
    first = time.perf_counter() - t0
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        _render(scene, integ, spp, seed + 1 + r)
        times.append(time.perf_counter() - t0)
    timings = getattr(integ, "timings", None)
    return {"time_s": statistics.median(times) if times else first, "first_s": first,
            "precompute_s": float(timings()["precompute"]) if callable(timings) else 0.0,
            "flip": metrics.flip(img, reference), "relmse": metrics.relmse(img, reference),
            "seed": int(seed), "image": img}

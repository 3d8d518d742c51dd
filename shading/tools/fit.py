"""Fitting scene parameters to images by gradient descent.

:func:`fit` renders the scene from each of its sensors, compares every
render with its target image, differentiates the loss through the renderer
(path replay backpropagation: ``path_ref``, or Mitsuba's ``prb`` when ours is
not registered) and takes Adam steps on the chosen ``mi.traverse`` keys.

Ref: Kingma & Ba 2015, "Adam: A Method for Stochastic Optimization",
Algorithm 1 (the update, as implemented by ``drjit.opt.Adam``).
Ref: Vicini, Speierer & Jakob 2021, "Path Replay Backpropagation:
Differentiating Light Paths using Constant Memory and Linear Time", Sec. 4
(the gradient estimator of ``prb``/``path_ref``).

Each iteration:

1. render every sensor with its own seed (``seed + iteration * n_sensors +
   sensor``), so successive iterations see independent noise;
2. loss = mean over sensors of the per-image mean L2 (or L1) error;
3. one reverse-mode pass; any NaN/Inf gradient component is set to zero and
   counted (it never reaches a parameter);
4. one Adam step with a per-parameter learning rate;
5. every parameter is clamped to its valid range (less
   :data:`BOUNDARY_MARGIN` at each finite bound) and any non-finite value
   is replaced by the previous one.

Valid ranges are those the plugins declare and validate
(``plugins.parameter_ranges()``: the ``RANGES`` table of each plugin module,
and ``plugins.MITSUBA_RANGES`` for the Mitsuba built-ins), looked up by the
parameter's *name*: the last component of the key once a trailing
``value``/``data``/``values`` is dropped (``'sphere.bsdf.roughness.value'``
-> ``roughness``; ``'obj.bsdf.base_color.data'`` -> ``base_color``), see
:func:`valid_range`.  A name no plugin declares is only kept finite.

Scenes are loaded by :func:`shading.tools.render.load_scene`; the loss and
trajectory plot is :func:`shading.tools.plots.plot_fit`; the fitting scene
of the tests and the notebook is ``scenes.fit_sphere``.
"""
from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

# ---------------------------------------------------------------------------
# Valid ranges, by parameter name
# ---------------------------------------------------------------------------

#: Key components that name the storage of a parameter rather than the
#: parameter (``roughness.value`` for a constant texture, ``.data`` for a
#: bitmap's texels): dropped before the range lookup.
_STORAGE_SUFFIXES = ("value", "data", "values")

#: Fitted parameters are clamped to [lo + margin, hi - margin] rather than
#: the closed range: a plugin that clips its own input with ``dr.clip`` (as
#: Mitsuba's built-ins may; ``shading.models.pbr`` passes the gradient through) has
#: a zero derivative at exactly a bound, which would freeze a parameter there
#: for good; 1e-4 is below what a render resolves.
BOUNDARY_MARGIN = 1e-4

#: A parameter with more elements than this (a texture) records only its
#: per-channel mean in the trajectories, to keep the history small.
TRAJECTORY_MAX_ELEMENTS = 16

#: Default depth of the gradient integrator when the scene's own integrator
#: is not differentiable and its depth cannot be read.
DEFAULT_MAX_DEPTH = 8


def parameter_name(key: str) -> str:
    """The name a key's range is looked up under: its last component, after
    dropping trailing storage components (``value``, ``data``, ``values``)."""
    parts = key.split(".")
    while len(parts) > 1 and parts[-1] in _STORAGE_SUFFIXES:
        parts.pop()
    return parts[-1]


def ranges() -> Dict[str, Tuple[float, float]]:
    """``{parameter name: (lo, hi)}``: the ranges the plugins declare
    (``plugins.parameter_ranges()``; needs a Mitsuba variant)."""
    import plugins
    return plugins.parameter_ranges()


def valid_range(key: str, table: Optional[Mapping[str, Tuple[float, float]]] = None
                ) -> Tuple[float, float]:
    """``(lo, hi)`` for a ``mi.traverse`` key from ``table`` (default
    :func:`ranges`); ``(-inf, inf)`` (finite values only) for a name no
    plugin declares."""
    table = ranges() if table is None else table
    return table.get(parameter_name(key), (-math.inf, math.inf))


# ---------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------

class FitError(ValueError):
    """A fit request that cannot be satisfied; the message is one line."""


class UnknownParameterError(FitError):
    """A key that ``mi.traverse(scene)`` does not have."""


class NonDifferentiableParameterError(FitError):
    """A key that exists but is flagged non-differentiable."""


class TargetError(FitError):
    """A target image that is missing, unreadable, or whose size does not
    match its sensor's film."""


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

@dataclass
class FitResult:
    """What :func:`fit` returns.

    - ``values``: ``{key: numpy array}`` final value of every fitted key
      (the shape ``mi.traverse`` has: ``(3,)`` for a colour, ``(1,)`` for a
      float, ``(H, W, C)`` for a texture);
    - ``loss``: loss at the parameters of each iteration (before its step);
    - ``trajectories``: ``{key: [numpy array per iteration]}``, the value
      *before* each step and, last, the final value (``iters + 1`` entries;
      the per-channel mean for parameters larger than
      :data:`TRAJECTORY_MAX_ELEMENTS`);
    - ``nonfinite``: ``{key: number of NaN/Inf gradient components that
      were zeroed}`` over the whole fit; ``nonfinite_total`` their sum;
    - ``image``: the last render of each sensor (numpy, (H, W, C));
    - ``seconds``: wall time of the iterations.
    """
    values: Dict[str, np.ndarray]
    loss: List[float]
    trajectories: Dict[str, List[np.ndarray]]
    nonfinite: Dict[str, int]
    images: List[np.ndarray] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def nonfinite_total(self) -> int:
        return int(sum(self.nonfinite.values()))

    def to_dict(self) -> dict:
        """JSON-friendly form (lists and floats)."""
        return {
            "values": {k: _jsonable(v) for k, v in self.values.items()},
            "loss": [float(x) for x in self.loss],
            "nonfinite": dict(self.nonfinite),
            "nonfinite_total": self.nonfinite_total,
            "seconds": self.seconds,
        }


def _jsonable(v: np.ndarray):
    v = np.asarray(v, dtype=np.float64)
    return float(v.ravel()[0]) if v.size == 1 else v.tolist()


# ---------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------

def load_scene(scene):
    """An ``mi.Scene`` from a scene, a scene name, a ``mi.load_dict``
    dictionary or an XML path (:func:`shading.tools.render.load_scene`),
    its errors as :class:`FitError`."""
    from . import render
    try:
        return render.load_scene(scene)
    except render.SceneError as e:
        raise FitError(str(e)) from None


def load_target(target) -> np.ndarray:
    """A target image as a float32 numpy array (H, W, C): from a numpy
    array, a Dr.Jit tensor, an ``mi.Bitmap`` or an EXR/PNG path (read with
    :func:`shading.tools.imageio.read_rgb`)."""
    if isinstance(target, (str, os.PathLike)):
        from . import imageio
        path = str(target)
        if not os.path.isfile(path):
            raise TargetError("no such target image: %s" % path)
        try:
            img = imageio.read_rgb(path)
        except Exception as e:  # unreadable file: one line, no traceback
            raise TargetError("cannot read target %s: %s" % (path, str(e).splitlines()[0]))
    else:
        img = np.array(target, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3:
        raise TargetError("a target must be an (H, W) or (H, W, C) image, got shape %s"
                          % (img.shape,))
    return np.ascontiguousarray(img, dtype=np.float32)


def differentiable_keys(params) -> List[str]:
    """The keys of ``mi.traverse(...)`` that may be fitted."""
    import mitsuba as mi
    nd = mi.ParamFlags.NonDifferentiable.value
    return [k for k in params.keys() if not (params.flags(k) & nd)]


def check_keys(params, keys: Sequence[str]) -> None:
    """Raise unless every key exists and is differentiable; the message
    lists the differentiable keys."""
    import mitsuba as mi
    allowed = differentiable_keys(params)
    allowed_s = ", ".join(allowed) if allowed else "(none)"
    all_keys = set(params.keys())
    for key in keys:
        if key not in all_keys:
            raise UnknownParameterError("unknown parameter %r; differentiable parameters: %s"
                                        % (key, allowed_s))
        if params.flags(key) & mi.ParamFlags.NonDifferentiable.value:
            raise NonDifferentiableParameterError(
                "parameter %r is not differentiable; differentiable parameters: %s"
                % (key, allowed_s))


def _as_value(current, init, key: str):
    """``init`` converted to the type and shape of ``current``."""
    import drjit as dr
    tp = type(current)
    arr = np.asarray(init, dtype=np.float32)
    shape = tuple(dr.shape(current)) if dr.is_tensor_v(current) else None
    try:
        if dr.is_tensor_v(current):
            if arr.size == 1:
                arr = np.full(shape, float(arr.ravel()[0]), dtype=np.float32)
            arr = np.broadcast_to(arr, shape).astype(np.float32)
            return tp(np.ascontiguousarray(arr))
        width = dr.width(current)
        size = dr.size_v(current)
        if size == dr.Dynamic:  # a flat Float (width = number of values)
            if arr.size == 1:
                return dr.full(tp, float(arr.ravel()[0]), width)
            if arr.size != width:
                raise ValueError
            return tp(arr.ravel())
        # A static-size vector (Color3f, Point3f, ...) of width 1.
        if arr.size == 1:
            arr = np.full(size, float(arr.ravel()[0]), dtype=np.float32)
        if arr.size != size:
            raise ValueError
        return tp(*[float(x) for x in arr.ravel()])
    except (ValueError, TypeError):
        raise FitError("initial value %s for %r does not fit its shape %s"
                       % (np.array2string(np.asarray(init), precision=4), key,
                          _shape_of(current))) from None


def _shape_of(v) -> tuple:
    return tuple(np.asarray(v).shape)


def _to_numpy(v) -> np.ndarray:
    import drjit as dr
    arr = np.array(dr.detach(v), dtype=np.float32)
    if not dr.is_tensor_v(v):
        arr = arr.reshape(-1)  # Float -> (n,), Color3f of width 1 -> (3,)
    return arr


def _clamp(value, lo: float, hi: float, previous):
    """Clamp to [lo, hi] and replace non-finite values by ``previous``."""
    import drjit as dr
    v = dr.detach(value)
    v = dr.select(dr.isfinite(v), v, dr.detach(previous))
    if math.isfinite(lo):
        v = dr.maximum(v, lo + BOUNDARY_MARGIN)
    if math.isfinite(hi):
        v = dr.minimum(v, hi - BOUNDARY_MARGIN)
    return v


def _image_loss(img, target, kind: str):
    import drjit as dr
    diff = img - target
    if kind == "l2":
        return dr.mean(dr.square(diff), axis=None)
    return dr.mean(dr.abs(diff), axis=None)


_DEPTH_RE = re.compile(r"max_depth\s*=\s*(-?\d+)")


def gradient_integrator(scene, max_depth: Optional[int] = None):
    """The integrator :func:`fit` differentiates with: the scene's own if it
    is a differentiable (``ADIntegrator``) one, else ``path_ref`` (Mitsuba's
    ``prb`` if ``path_ref`` is not registered) with ``max_depth`` (default:
    the scene integrator's ``max_depth`` as it prints it, else
    :data:`DEFAULT_MAX_DEPTH`)."""
    import mitsuba as mi
    # The plugins subclass mitsuba.ad's ADIntegrator; mitsuba.python.ad's is
    # another class object of the same code (a check against it alone took
    # deferred and path_ref for non-differentiable and fitted every scene
    # through a fresh path_ref)
    from mitsuba.ad.integrators.common import ADIntegrator
    from mitsuba.python.ad.integrators.common import ADIntegrator as ADIntegratorPy

    own = scene.integrator()
    if max_depth is None and isinstance(own, (ADIntegrator, ADIntegratorPy)):
        return own
    if max_depth is None:
        m = _DEPTH_RE.search(str(own))
        max_depth = int(m.group(1)) if m else DEFAULT_MAX_DEPTH
        if max_depth < 0 or max_depth > 2 ** 31:  # "unbounded" printed as -1 or 2^32-1
            max_depth = DEFAULT_MAX_DEPTH
    for name in ("path_ref", "prb"):
        try:
            return mi.load_dict({"type": name, "max_depth": int(max_depth)})
        except Exception:
            continue
    raise FitError("no differentiable integrator (path_ref or prb) is available")


# ---------------------------------------------------------------------------
# The fit
# ---------------------------------------------------------------------------

def fit(scene, targets, params, *, iters: int = 100,
        lr: Union[float, Mapping[str, float]] = 0.05, spp: int = 16, seed: int = 0,
        loss: str = "l2", lr_decay: float = 1.0, integrator=None, max_depth: Optional[int] = None,
        sensors: Optional[Sequence[int]] = None, progress: bool = True,
        callback: Optional[Callable[[int, float, Dict[str, np.ndarray]], None]] = None
        ) -> FitResult:
    """Fit scene parameters so that renders match target images.

    Args:
        scene: an ``mi.Scene`` (modified in place: it ends at the fitted
            values), a ``mi.load_dict`` dictionary or an XML path.
        targets: one image per sensor (``scene.sensors()`` order, or the
            order of ``sensors``): numpy arrays (H, W, C), Dr.Jit tensors or
            EXR/PNG paths; a single image is accepted for a one-sensor scene.
        params: ``mi.traverse`` keys to fit, as a list (start at the scene's
            values) or a dict ``{key: initial value}`` (a scalar initial
            value is broadcast to every channel/texel).
        iters: number of Adam steps.
        lr: learning rate, one for all keys or ``{key: lr}`` (keys not in
            the dict get :data:`DEFAULT_LR`).
        lr_decay: the learning rate falls geometrically from ``lr`` to
            ``lr * lr_decay`` over the iterations (1 = constant); a decay
            lets the last iterates settle below the Monte Carlo noise.
        spp: samples per pixel of each render (primal and adjoint).
        seed: base seed; iteration ``i`` renders sensor ``s`` with seed
            ``seed + i * n_sensors + s``.
        loss: ``'l2'`` (mean squared error, default) or ``'l1'``.
        integrator: differentiable integrator to use; default
            :func:`gradient_integrator` (``max_depth`` passes through).
        sensors: indices of the sensors the targets belong to (default all).
        progress: show a tqdm bar with the loss.
        callback: called after every step as ``callback(i, loss, values)``.

    Returns:
        :class:`FitResult`.

    Raises:
        UnknownParameterError, NonDifferentiableParameterError, TargetError,
        FitError (all ``ValueError``) with a one-line message.
    """
    import drjit as dr
    import mitsuba as mi

    if loss not in ("l2", "l1"):
        raise FitError("unknown loss %r; allowed: l1, l2" % (loss,))
    if int(iters) < 0:
        raise FitError("iters must be >= 0, got %d" % iters)
    if int(spp) < 1:
        raise FitError("spp must be >= 1, got %d" % spp)
    scene = load_scene(scene)
    all_sensors = scene.sensors()
    sensor_ids = list(range(len(all_sensors))) if sensors is None else [int(s) for s in sensors]
    for s in sensor_ids:
        if not 0 <= s < len(all_sensors):
            raise FitError("sensor index %d out of range; the scene has %d sensor(s)"
                           % (s, len(all_sensors)))

    # --- targets ----------------------------------------------------------
    if not isinstance(targets, (list, tuple)):
        targets = [targets]
    if len(targets) != len(sensor_ids):
        raise TargetError("%d target(s) for %d sensor(s); give one target per sensor"
                          % (len(targets), len(sensor_ids)))
    target_arrays = []
    for i, (t, s) in enumerate(zip(targets, sensor_ids)):
        img = load_target(t)
        w, h = (int(x) for x in all_sensors[s].film().crop_size())
        if img.shape[:2] != (h, w):
            raise TargetError("target %d is %dx%d (WxH) but sensor %d's film is %dx%d"
                              % (i, img.shape[1], img.shape[0], s, w, h))
        target_arrays.append(img)

    # --- parameters -------------------------------------------------------
    scene_params = mi.traverse(scene)
    if isinstance(params, str):
        params = [params]
    inits = dict(params) if isinstance(params, Mapping) else {k: None for k in params}
    if not inits:
        raise FitError("no parameter to fit; differentiable parameters: %s"
                       % ", ".join(differentiable_keys(scene_params)))
    keys = list(inits)
    check_keys(scene_params, keys)
    if isinstance(lr, Mapping):
        unknown = [k for k in lr if k not in inits]
        if unknown:
            raise FitError("learning rate given for %s, which is not fitted; fitted: %s"
                           % (", ".join(repr(k) for k in unknown), ", ".join(keys)))
        lrs = {k: float(lr.get(k, DEFAULT_LR)) for k in keys}
    else:
        lrs = {k: float(lr) for k in keys}

    opt = mi.ad.Adam(lr=DEFAULT_LR)
    table = ranges()
    bounds = {k: valid_range(k, table) for k in keys}
    if not 0.0 < float(lr_decay) <= 1.0:
        raise FitError("lr_decay must be in (0, 1], got %g" % lr_decay)
    for k in keys:
        value = scene_params[k]
        if inits[k] is not None:
            value = _as_value(value, inits[k], k)
        lo, hi = bounds[k]
        opt[k] = _clamp(value, lo, hi, value)
    opt.set_learning_rate(lrs)
    scene_params.update(opt)

    integ = integrator if integrator is not None else gradient_integrator(scene, max_depth)
    targets_t = [mi.TensorXf(t) for t in target_arrays]

    # --- iterations -------------------------------------------------------
    result = FitResult(values={}, loss=[], trajectories={k: [] for k in keys},
                       nonfinite={k: 0 for k in keys})
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=int(iters), desc="fit", unit="it")
    n_views = len(sensor_ids)
    t0 = time.perf_counter()
    images = [None] * n_views
    try:
        for it in range(int(iters)):
            if lr_decay != 1.0:
                scale = float(lr_decay) ** (it / max(int(iters) - 1, 1))
                opt.set_learning_rate({k: lrs[k] * scale for k in keys})
            for k in keys:
                result.trajectories[k].append(_record(opt[k]))
            total = None
            for v, s in enumerate(sensor_ids):
                img = mi.render(scene, scene_params, sensor=s, integrator=integ,
                                seed=seed + it * n_views + v, spp=spp)
                if it == 0:
                    targets_t[v] = _match_channels(targets_t[v], img, v, s)
                term = _image_loss(img, targets_t[v], loss)
                total = term if total is None else total + term
                images[v] = img
            total = total / n_views
            dr.backward(total)
            for k, n_bad in zero_nonfinite_gradients(opt, keys).items():
                result.nonfinite[k] += n_bad
            previous = {k: dr.detach(opt[k]) for k in keys}
            opt.step()
            for k in keys:
                lo, hi = bounds[k]
                opt[k] = _clamp(opt[k], lo, hi, previous[k])
            scene_params.update(opt)
            loss_value = float(dr.detach(total)[0] if not dr.is_tensor_v(total)
                               else total.array[0])
            result.loss.append(loss_value)
            if bar is not None:
                bar.set_postfix(loss="%.4g" % loss_value)
                bar.update(1)
            if callback is not None:
                callback(it, loss_value, {k: _to_numpy(opt[k]) for k in keys})
    finally:
        if bar is not None:
            bar.close()
    dr.sync_thread()
    result.seconds = time.perf_counter() - t0
    for k in keys:
        result.trajectories[k].append(_record(opt[k]))
        result.values[k] = _to_numpy(opt[k])
    result.images = [np.array(dr.detach(im), dtype=np.float32) if im is not None else None
                     for im in images]
    return result


def zero_nonfinite_gradients(opt, keys) -> Dict[str, int]:
    """Set every NaN/Inf component of the gradients of ``opt[key]`` to zero
    (so that an Adam step leaves it, and its moments, unchanged); returns
    ``{key: number of components zeroed}``."""
    import drjit as dr
    counts = {}
    for k in keys:
        g = dr.grad(opt[k])
        bad = ~dr.isfinite(g)
        counts[k] = int(np.count_nonzero(np.array(bad)))
        if counts[k]:
            dr.set_grad(opt[k], dr.select(bad, 0, g))
    return counts


#: Learning rate of a key not named in a per-key ``lr`` dict.
DEFAULT_LR = 0.05


def _record(v) -> np.ndarray:
    arr = _to_numpy(v)
    if arr.size > TRAJECTORY_MAX_ELEMENTS:
        arr = arr.reshape(-1, arr.shape[-1]).mean(axis=0) if arr.ndim >= 2 \
            else np.array([arr.mean()], dtype=np.float32)
    return arr


def _match_channels(target, img, view: int, sensor: int):
    """The target with the render's channel count: extra target channels
    (alpha) are dropped, a one-channel target is broadcast; anything else
    is a :class:`TargetError`."""
    import mitsuba as mi
    c_img, c_t = img.shape[2], target.shape[2]
    if c_t < c_img and c_t != 1:
        raise TargetError("target %d has %d channel(s) but sensor %d renders %d"
                          % (view, c_t, sensor, c_img))
    if c_t == c_img:
        return target
    arr = np.array(target)
    arr = arr[:, :, :c_img] if c_t > c_img else np.repeat(arr, c_img, axis=2)
    return mi.TensorXf(np.ascontiguousarray(arr))


def render(scene, sensor: int = 0, spp: int = 64, seed: int = 0, integrator=None) -> np.ndarray:
    """A primal render (numpy, (H, W, C)) with the integrator :func:`fit`
    uses, e.g. to make targets or show the fitted result."""
    import drjit as dr
    import mitsuba as mi
    scene = load_scene(scene)
    integ = integrator if integrator is not None else gradient_integrator(scene)
    with dr.suspend_grad():
        img = mi.render(scene, sensor=sensor, integrator=integ, spp=spp, seed=seed)
    return np.array(img, dtype=np.float32)

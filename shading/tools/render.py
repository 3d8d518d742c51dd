"""Scene loading and rendering in passes: the library the ``render``, ``fit``
and ``bench`` commands share.

- :func:`load_scene` turns what a user names (nothing: the default scene; a
  builder name of ``scenes``; an XML path; a glTF 2.0 ``.gltf``/``.glb``
  path (:mod:`shading.tools.gltf`); a ``mi.load_dict`` dict; an
  ``mi.Scene``) into an ``mi.Scene``, with the film size, sample count and
  integrator depth asked for;
- :func:`set_film_and_sampler` is the one place a loaded scene's film size
  and sample count are overridden, whatever the scene file declares;
- :func:`render_passes` renders ``spp`` samples as several ``mi.render``
  calls, each with its own seed (:func:`pass_seed`), averaged weighted by
  their sample counts (a progress bar can run; Ctrl-C keeps what is done).

Errors the user can fix raise :class:`SceneError` (a ``ValueError``) with a
one-line message; the command line prints it as such.
"""
from __future__ import annotations

import inspect
import math
import os
import re
import time
import xml.etree.ElementTree as ET
from typing import Mapping, Optional, Sequence, Tuple

#: Samples per pass when :func:`render_passes` is not told how many passes
#: to make (64 spp = 8 passes).
DEFAULT_PASS_SPP = 8

#: File extensions read as glTF 2.0 (shading.tools.gltf) rather than Mitsuba XML.
GLTF_EXTENSIONS = (".gltf", ".glb")

#: AOV types Mitsuba's ``aov`` integrator knows.
AOV_TYPES = ("albedo", "depth", "position", "uv", "geo_normal", "sh_normal",
             "dp_du", "dp_dv", "duv_dx", "duv_dy", "prim_index", "shape_index")


class SceneError(ValueError):
    """A scene that cannot be loaded or adjusted as asked; one line."""


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------

def _scenes_module():
    """The project's ``scenes`` package (installed with ``shading``)."""
    import scenes
    return scenes


def scene_names() -> list:
    """The scene names :func:`load_scene` accepts ([] if ``scenes`` cannot
    be imported)."""
    try:
        return _scenes_module().all_names()
    except Exception:  # help text only
        return []


def one_line(exc: BaseException) -> str:
    """Mitsuba's reason as one line, without its [file.cpp:123] prefixes."""
    text = re.sub(r"\[[\w./-]+\.(?:cpp|h|py):\d+\]\s*", "", str(exc))
    text = " ".join(text.split())
    # a Python plugin's exception arrives with its traceback: keep the
    # node it failed at and the exception's own message
    tb = text.find("Traceback (most recent call last):")
    if tb >= 0:
        last = re.findall(r"(?:\w+\.)*\w*(?:Error|Exception): (.*?)(?= File \"|$)", text[tb:])
        head = text[:tb].rstrip(" :")
        text = (head + ": " if head else "") + (last[-1] if last else "")
    return text or type(exc).__name__


def is_scene_file(spec) -> bool:
    """Whether ``spec`` names a file rather than a scene builder."""
    if isinstance(spec, os.PathLike):
        return True
    return isinstance(spec, str) and (spec.lower().endswith((".xml",) + GLTF_EXTENSIONS)
                                      or os.sep in spec or os.path.exists(spec))


def is_gltf(path) -> bool:
    """Whether ``path`` names a glTF 2.0 file (by its extension)."""
    return str(path).lower().endswith(GLTF_EXTENSIONS)


def scene_kind(spec) -> str:
    """How ``spec`` names a scene, the one dispatch of :func:`load_scene`
    and recommend's SceneSource: 'scene' (a loaded ``mi.Scene``), 'dict'
    (a ``mi.load_dict`` mapping), 'gltf' or 'xml' (a file that exists),
    'builder' (a name of ``scenes``); None is the default builder.  A
    missing file, an unknown name or another type is a one-line
    :class:`SceneError`."""
    import mitsuba as mi
    if spec is None or isinstance(spec, str) and not is_scene_file(spec):
        name = _scenes_module().DEFAULT_SCENE if spec is None else spec
        names = _scenes_module().all_names()
        if name not in names:
            raise SceneError("no scene file or scene named %r (scenes: %s)"
                             % (name, ", ".join(names)))
        return "builder"
    if isinstance(spec, mi.Scene):
        return "scene"
    if isinstance(spec, Mapping):
        return "dict"
    if is_scene_file(spec):
        if not os.path.isfile(str(spec)):
            raise SceneError("scene file not found: %s" % spec)
        return "gltf" if is_gltf(spec) else "xml"
    raise SceneError("a scene is a name, an XML or glTF path, a dict or an mi.Scene, got %s"
                     % type(spec).__name__)


def scene_label(spec=None) -> str:
    """A short name for ``spec``: the builder name, the XML file's stem, or
    ``'scene'`` for a dict or a loaded scene."""
    if spec is None:
        return _scenes_module().DEFAULT_SCENE
    if is_scene_file(spec):
        return os.path.splitext(os.path.basename(str(spec)))[0]
    return spec if isinstance(spec, str) else "scene"


def xml_defaults(path: str) -> dict:
    """The ``<default name=... value=...>`` parameters declared at the top
    of a scene file ({} if the file cannot be parsed: Mitsuba then says why)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return {}
    return {d.get("name"): d.get("value") for d in root.findall("default") if d.get("name")}


def _load_builder(name: str, resolution, spp, max_depth, box_filter=False):
    import mitsuba as mi

    scenes = _scenes_module()
    names = scenes.all_names()
    if name not in names:
        raise SceneError("no scene file or scene named %r (scenes: %s)"
                         % (name, ", ".join(names)))
    builder = scenes.builder(name)
    accepted = inspect.signature(builder).parameters
    kwargs = {}
    for arg, value in (("res", resolution), ("spp", spp), ("max_depth", max_depth)):
        if value is not None and arg in accepted:
            kwargs[arg] = tuple(value) if arg == "res" else int(value)
    if max_depth is not None and "max_depth" not in accepted:
        raise SceneError("scene %r has no max_depth parameter, so max_depth %d cannot be "
                         "applied" % (name, max_depth))
    try:
        d = builder(**kwargs)
        return mi.load_dict(with_box_filter(d) if box_filter else d)
    except Exception as e:
        raise SceneError("cannot load scene %r: %s" % (name, one_line(e))) from None


def _load_file(path: str, resolution, spp, max_depth, environment=None, box_filter=False):
    import mitsuba as mi

    if not os.path.isfile(path):
        raise SceneError("scene file not found: %s" % path)
    if is_gltf(path):
        return _load_gltf(path, resolution, spp, max_depth,
                          "auto" if environment is None else environment)
    if environment is not None:
        raise SceneError("environment %s: only a glTF asset takes one (an XML scene "
                         "declares its own emitters)" % environment)
    declared = xml_defaults(path)
    params = {}
    if resolution is not None and {"resx", "resy"} <= set(declared):
        params["resx"], params["resy"] = str(resolution[0]), str(resolution[1])
    if spp is not None and "spp" in declared:
        params["spp"] = str(int(spp))
    if max_depth is not None:
        if "max_depth" not in declared:
            raise SceneError("%s declares no <default name=\"max_depth\"> parameter, so "
                             "max_depth %d cannot be applied" % (path, max_depth))
        params["max_depth"] = str(int(max_depth))
    try:
        if box_filter:
            text = _xml_with_box_filter(path)
            resolver = mi.file_resolver()
            resolver.prepend(os.path.dirname(os.path.abspath(path)))   # its relative paths
            return mi.load_string(text, **params)
        return mi.load_file(path, **params)
    except ET.ParseError as e:
        raise SceneError("cannot load scene %s: %s" % (path, e)) from None
    except Exception as e:
        raise SceneError("cannot load scene %s: %s" % (path, one_line(e))) from None


def _load_gltf(path: str, resolution, spp, max_depth, environment="auto"):
    """A glTF file through :func:`shading.tools.gltf.load_gltf` (its
    warnings name each unsupported feature; its errors become SceneError)."""
    import mitsuba as mi

    from shading.tools import gltf

    kwargs = {"resolution": resolution, "environment": environment}
    if spp is not None:
        kwargs["spp"] = int(spp)
    if max_depth is not None:
        kwargs["max_depth"] = int(max_depth)
    try:
        d = gltf.load_gltf(path, **kwargs)
    except gltf.GltfError as e:
        raise SceneError(str(e)) from None
    try:
        return mi.load_dict(d)
    except Exception as e:
        raise SceneError("cannot load scene %s: %s" % (path, one_line(e))) from None


def load_scene(spec=None, resolution: Optional[Tuple[int, int]] = None,
               spp: Optional[int] = None, max_depth: Optional[int] = None,
               environment: Optional[str] = None, box_filter: bool = False):
    """An ``mi.Scene`` from ``spec``: None (``scenes.DEFAULT_SCENE``), a
    scene name (``scenes.all_names()``), an XML or glTF path, a ``mi.load_dict``
    dictionary or an ``mi.Scene`` (adjusted in place).

    ``resolution`` (W, H) and ``spp`` apply to every scene, whatever it
    declares (:func:`set_film_and_sampler`); a builder also gets them as its
    ``res``/``spp`` arguments and an XML file as its ``spp``/``resx``/``resy``
    ``<default>`` parameters where it declares them, so that anything else
    the scene derives from them follows.  ``max_depth`` needs a scene that
    exposes it (a builder argument or a ``<default name="max_depth">``).
    ``environment`` (an EXR/HDR path) lights a glTF asset instead of the
    studio environment.  ``box_filter``: every film reconstructs with a
    box filter, whatever the scene declares (a denoiser needs each pixel's
    noise its own: shading.tools.denoise; a loaded scene cannot be changed).
    Raises :class:`SceneError` with one line."""
    import mitsuba as mi

    if resolution is not None:
        resolution = check_resolution(resolution)
    if spp is not None and int(spp) < 1:
        raise SceneError("spp must be at least 1, got %d" % spp)
    if spec is None:
        spec = _scenes_module().DEFAULT_SCENE
    kind = scene_kind(spec)
    check_environment(spec, environment)
    if kind == "scene":
        if max_depth is not None:
            raise SceneError("max_depth %d cannot be applied to a loaded scene" % max_depth)
        if box_filter and any(not s.film().rfilter().is_box_filter() for s in spec.sensors()):
            raise SceneError("a loaded scene's pixel filter cannot be changed to a box filter; "
                             "load it again from its dict or file")
        scene = spec
    elif kind == "dict":
        d = with_box_filter(spec) if box_filter else dict(spec)
        if max_depth is not None:
            if not isinstance(d.get("integrator"), Mapping):
                raise SceneError("the scene dict has no integrator dict, so max_depth %d "
                                 "cannot be applied" % max_depth)
            d["integrator"] = dict(d["integrator"], max_depth=int(max_depth))
        try:
            scene = mi.load_dict(d)
        except Exception as e:
            raise SceneError("cannot load the scene dict: %s" % one_line(e)) from None
    elif kind in ("xml", "gltf"):
        scene = _load_file(str(spec), resolution, spp, max_depth, environment, box_filter)
    else:
        scene = _load_builder(spec, resolution, spp, max_depth, box_filter)
    return set_film_and_sampler(scene, resolution, spp)


def with_box_filter(d: Mapping) -> dict:
    """A copy of the scene dict ``d`` whose films (those of its sensors)
    reconstruct with a box filter."""
    d = copy_scene_dict(dict(d))
    for value in d.values():
        if isinstance(value, dict) and isinstance(value.get("film"), dict):
            value["film"]["rfilter"] = {"type": "box"}
    return d


def _xml_with_box_filter(path: str) -> str:
    """The XML text of ``path`` with every film's rfilter a box filter."""
    root = ET.parse(path).getroot()
    for film in root.iter("film"):
        for rf in list(film.findall("rfilter")):
            film.remove(rf)
        ET.SubElement(film, "rfilter", {"type": "box"})
    return ET.tostring(root, encoding="unicode")


def copy_scene_dict(d):
    """A copy of a scene dict's nesting (dicts and lists), its leaves
    (numbers, strings, Mitsuba transforms, which do not deep-copy) shared."""
    if isinstance(d, dict):
        return {k: copy_scene_dict(v) for k, v in d.items()}
    if isinstance(d, list):
        return [copy_scene_dict(v) for v in d]
    return d


def check_environment(spec, environment: Optional[str]) -> Optional[str]:
    """``environment`` if it can light ``spec``: an existing file, and a
    glTF asset to light (XML and dict scenes declare their own emitters);
    None passes.  Raises :class:`SceneError` with one line."""
    if environment is None:
        return None
    if spec is None or scene_kind(spec) != "gltf":
        raise SceneError("environment %s: only a glTF asset takes one (got %s)"
                         % (environment, scene_label(spec)))
    if not os.path.isfile(str(environment)):
        raise SceneError("environment file not found: %s" % environment)
    return str(environment)


def check_resolution(resolution) -> Tuple[int, int]:
    """``resolution`` as (W, H) of positive integers (an int N is N x N)."""
    if isinstance(resolution, int) and not isinstance(resolution, bool):
        resolution = (resolution, resolution)
    try:
        w, h = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise SceneError("resolution %r: expected (width, height)" % (resolution,)) from None
    if w < 1 or h < 1:
        raise SceneError("resolution %dx%d: width and height must be positive" % (w, h))
    return w, h


def set_film_and_sampler(scene, resolution: Optional[Tuple[int, int]] = None,
                         spp: Optional[int] = None):
    """Give every sensor of the loaded ``scene`` a ``resolution`` (W, H)
    film (the whole film: a crop window is dropped) and a sampler of
    ``spp`` samples, whatever the scene declared; None leaves either as it
    is.  The film is resized through ``mi.traverse(sensor)``, so the sensor
    recomputes what depends on the film (its aspect ratio) as if it had
    been loaded at that size.  Returns ``scene``."""
    import mitsuba as mi

    if resolution is not None:
        w, h = check_resolution(resolution)
        for sensor in scene.sensors():
            params = mi.traverse(sensor)
            if "film.size" not in params.keys():
                raise SceneError("sensor %r has no resizable film, so resolution %dx%d "
                                 "cannot be applied" % (sensor.id(), w, h))
            params["film.size"] = mi.ScalarVector2u(w, h)
            params["film.crop_size"] = mi.ScalarVector2u(w, h)
            params["film.crop_offset"] = mi.ScalarPoint2u(0, 0)
            params.update()
    if spp is not None:
        for sensor in scene.sensors():
            sensor.sampler().set_sample_count(int(spp))
    return scene


# ---------------------------------------------------------------------------
# AOVs
# ---------------------------------------------------------------------------

def aov_integrator(scene, aovs: Sequence[Tuple[str, str]]):
    """Mitsuba's ``aov`` integrator wrapping the scene's own integrator;
    ``aovs`` is ``[(channel name, AOV type), ...]``."""
    import mitsuba as mi

    return mi.load_dict({"type": "aov",
                         "aovs": ",".join("%s:%s" % a for a in aovs),
                         "integrator": scene.integrator()})


def channel_names(n_channels: int, integrator=None):
    """EXR channel names of a rendered tensor: R, G, B[, A] then the AOVs."""
    aov = []
    if integrator is not None and hasattr(integrator, "aov_names"):
        aov = [a for a in integrator.aov_names() if not a.startswith("integrator.")]
    base = n_channels - len(aov)
    names = ["R", "G", "B", "A"][:base] if base in (3, 4) else None
    if names is None:
        return ["C%d" % i for i in range(n_channels)]
    return names + aov


# ---------------------------------------------------------------------------
# Rendering in passes
# ---------------------------------------------------------------------------

def pass_seed(seed: int, index: int) -> int:
    """A 32-bit seed for pass ``index`` of a render with base ``seed``:
    hashed, so that renders with neighbouring base seeds share no pass."""
    import numpy as np

    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(index)])
               .generate_state(1, dtype=np.uint32)[0])


def parse_value(text: str):
    """A ``--set`` value: an int, a float, true / false, or the string."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def make_integrator(name: str, settings: Sequence[str] = ()):
    """``mi.load_dict({"type": name, key: value ...})`` from ``--set
    key=value`` items, with one-line errors naming the bad item."""
    import mitsuba as mi

    d = {"type": str(name)}
    for item in settings:
        key, eq, value = str(item).partition("=")
        if not eq or not key.strip():
            raise SceneError("--set %r: expected key=value" % item)
        d[key.strip()] = parse_value(value)
    try:
        return mi.load_dict(d)
    except Exception as e:
        raise SceneError("integrator %s: %s" % (name, one_line(e))) from None


def split_spp(spp: int, passes: int):
    """``spp`` samples split into ``passes`` near-equal counts (>= 1 each)."""
    passes = max(1, min(int(passes), int(spp)))
    base, rest = divmod(int(spp), passes)
    return [base + (1 if i < rest else 0) for i in range(passes)]


def render_passes(scene, spp: int, passes: int | None = None, seed: int = 0,
                  integrator=None, progress=None, on_pass=None, sensor: int = 0):
    """Render ``spp`` samples per pixel in passes and average them.

    Pass ``i`` is one ``mi.render`` of ``n_i`` spp with seed
    ``pass_seed(seed, i)``; the result is sum(n_i image_i) / sum(n_i).
    ``passes`` defaults to ceil(spp / :data:`DEFAULT_PASS_SPP`).
    ``progress(n_i)`` is called after each pass, ``on_pass(i, seed_i,
    image_i)`` too (image as numpy).  Ctrl-C stops after the passes already
    done: the returned ``result['interrupted']`` says so.  Returns a dict:
    image (numpy, H x W x C), spp (samples done), passes, seeds,
    times (seconds per pass, synchronised), interrupted."""
    import mitsuba as mi
    import numpy as np

    if passes is None:
        passes = max(1, math.ceil(spp / DEFAULT_PASS_SPP))
    counts = split_spp(spp, passes)
    acc, done, seeds, times = None, 0, [], []
    interrupted = False
    try:
        for i, n in enumerate(counts):
            s = pass_seed(seed, i)
            t0 = time.perf_counter()
            img = mi.render(scene, integrator=integrator, sensor=sensor, spp=n, seed=s)
            img = np.array(img, dtype=np.float64)  # waits for the kernel
            times.append(time.perf_counter() - t0)
            acc = img * n if acc is None else acc + img * n
            done += n
            seeds.append(s)
            if on_pass is not None:
                on_pass(i, s, img)
            if progress is not None:
                progress(n)
    except KeyboardInterrupt:
        if acc is None:
            raise
        interrupted = True
    return {"image": (acc / done).astype(np.float32), "spp": done, "passes": len(times),
            "seeds": seeds, "times": times, "interrupted": interrupted}

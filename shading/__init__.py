"""Shading and lighting models for Mitsuba 3, as pure Dr.Jit functions.

Importing this package first points Dr.Jit at a libLLVM that works (see
:mod:`shading.boot.llvm`); it imports neither drjit nor mitsuba itself, so that
``python3 -m shading`` can set up its own environment on a bare machine.

Entry points (imported lazily):

- :func:`set_variant` picks ``cuda_ad_rgb`` or ``llvm_ad_rgb``, sets it in
  Mitsuba and registers every plugin of this project.
- :func:`register` registers the plugins for the variant already set.
- :func:`fit` fits scene parameters to images (:mod:`shading.tools.fit`).
- :func:`load_gltf` reads a glTF 2.0 asset as a Mitsuba scene dict
  (:mod:`shading.tools.gltf`).
- :func:`recommend` measures a scene's candidate integrator configurations
  and picks the cheapest within an error tolerance
  (:mod:`shading.tools.recommend`).
- :func:`denoise` denoises a box-filtered render with Open Image Denoise
  (the optional package pyoidn; :mod:`shading.tools.denoise`).
"""
from .boot import llvm, moved

llvm.configure()
moved.install()    # the flat paths of before the subpackages (shading.pbr, ...)

__version__ = "0.1.0"

_LAZY = {
    "set_variant": ("shading.boot.variant", "set_variant"),
    "register": ("shading.boot.variant", "register"),
    "fit": ("shading.tools.fit", "fit"),
    "load_gltf": ("shading.tools.gltf", "load_gltf"),
    "recommend": ("shading.tools.recommend", "recommend"),
    "denoise": ("shading.tools.denoise", "denoise"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError("module 'shading' has no attribute %r" % name)


def __dir__():
    return sorted(list(globals()) + list(_LAZY))

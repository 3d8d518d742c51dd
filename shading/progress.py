"""Progress bars of long precomputations inside the plugins (a probe
bake), and the process-wide switch that silences them: the command
line's ``--no-progress`` turns them off with the command's own bar, and
so does the environment variable ``SHADING_PROGRESS=0``.  On, a bar shows
on a terminal only (tqdm's own rule for a stream that is not one)."""
from __future__ import annotations

import contextlib
import os

_STATE = {"on": os.environ.get("SHADING_PROGRESS", "1") != "0"}


def enabled() -> bool:
    """Whether the plugins' bars may show."""
    return _STATE["on"]


def set_enabled(on: bool) -> None:
    _STATE["on"] = bool(on)


@contextlib.contextmanager
def disabled():
    """The plugins' bars off inside the block."""
    before = _STATE["on"]
    _STATE["on"] = False
    try:
        yield
    finally:
        _STATE["on"] = before


def bar(**kw):
    """A tqdm bar (``tqdm.auto``'s keyword arguments), off where
    :func:`enabled` says so."""
    from tqdm.auto import tqdm
    return tqdm(disable=None if enabled() else True, **kw)


def follows_argument(fn):
    """Decorator: a call of ``fn`` with ``progress=False`` silences the
    plugins' bars for its duration, as it does its own."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kw):
        with (contextlib.nullcontext() if kw.get("progress", True) else disabled()):
            return fn(*args, **kw)
    return wrapper

"""The command line.  Each sub-command is a module in ``shading.cli.commands``
with ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``;
adding a command means adding a module.

Errors a user can fix (a missing file, a malformed scene, a bad parameter)
are printed as one line and exit with status 2; no traceback.  Warnings
(an unsupported glTF feature, a fallback) are printed once per message, as
one line ``warning: <message>`` with no source path, whichever command and
however often the scene is loaded (:func:`one_line_warnings`).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys


class UserError(Exception):
    """An error caused by the user's input: printed as one line, no traceback."""


def _commands():
    from . import commands
    found = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            found[info.name] = importlib.import_module("shading.cli.commands." + info.name)
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m shading",
        description="Shading and lighting models on Mitsuba 3: render, test, fit, bench.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module in _commands().items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def one_line_warnings(stream=None):
    """Show every warning as one line, ``warning: <message>``, once per
    message text for the life of the process (a scene loaded five times by
    recommend warns once).  Returns the previous ``warnings.showwarning``."""
    import warnings
    seen = set()
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        if text in seen:
            return
        seen.add(text)
        print("warning: %s" % text, file=stream or file or sys.stderr)

    warnings.showwarning = show
    warnings.simplefilter("always", UserWarning)    # the dedup is ours, by text
    return previous


def main(argv=None) -> int:
    import warnings
    with warnings.catch_warnings():
        previous = one_line_warnings()
        try:
            return _main(argv)
        finally:
            warnings.showwarning = previous


def _main(argv=None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and not getattr(args, "_accepts_extra", False):
        parser.error("unrecognized arguments: %s" % " ".join(extra))
    args.extra = extra
    from .. import progress
    before = progress.enabled()
    if getattr(args, "no_progress", False):
        progress.set_enabled(False)     # the plugins' bars too (a probe bake)
    try:
        return int(args._run(args) or 0)
    except UserError as e:
        print("error: %s" % e, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        progress.set_enabled(before)

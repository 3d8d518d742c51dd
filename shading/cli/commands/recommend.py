"""``python -m shading recommend SCENE [--flip 0.05 | --relmse X] [--time-budget S]
[--resolution WxH] [--out DIR]``: the cheapest configuration within a tolerance.

Renders a converged ``path_ref`` reference of SCENE (cached by content),
measures ``deferred`` configurations (one part at a time, only the options
on their family's Pareto front; ``sss`` where the scene has subsurface
materials) and ``path_ref`` at doubling spp, with and without ``pbr``'s
multiscatter where the scene has rough metals (and with the Burley profile
for subsurface materials), prints a short table with per-material notes
(each feature measured on that material's pixels) and writes
``DIR/recommendation.json`` (:mod:`shading.tools.recommend`).
"""
from __future__ import annotations

from shading.cli import UserError

from .render import add_display_arguments, check_display

HELP = "the cheapest integrator configuration that renders a scene within an error tolerance"


def _resolution(text):
    """'WxH' or 'N' (render's parser: one rule for every command)."""
    import argparse
    from shading.cli import UserError
    from .render import parse_resolution
    try:
        return parse_resolution(text)
    except UserError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_arguments(parser):
    parser.add_argument("scene", nargs="?", default=None,
                        help="scene name, XML or glTF file (default: cornell_pbr)")
    tol = parser.add_mutually_exclusive_group()
    tol.add_argument("--flip", type=float, default=None,
                     help="mean LDR-FLIP tolerance (default 0.05)")
    tol.add_argument("--relmse", type=float, default=None, help="relMSE tolerance instead")
    parser.add_argument("--time-budget", type=float, default=None, metavar="S",
                        help="pick the most accurate candidate whose frame takes <= S seconds")
    parser.add_argument("--resolution", type=_resolution, default=None, metavar="WxH",
                        help="image size (default 128 wide at the scene's aspect ratio)")
    parser.add_argument("--ref-spp", type=int, default=None,
                        help="reference samples per pixel, at least (default 512; doubled "
                             "while its own noise exceeds half the tolerance)")
    parser.add_argument("--max-ref-spp", type=int, default=None,
                        help="upper limit of the reference's spp (default 4096)")
    parser.add_argument("--out", default=".", help="where recommendation.json goes "
                                                   "(default: the current directory)")
    parser.add_argument("--cache", default=None,
                        help="reference cache directory (default ~/.cache/shading/recommend)")
    add_display_arguments(parser, "the images FLIP judges", tonemap="none")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")


def run(args) -> int:
    import os

    import shading
    from shading.tools import recommend as rec

    try:
        shading.set_variant(args.variant or "llvm_ad_rgb")
    except (ValueError, RuntimeError) as e:
        raise UserError(str(e)) from None
    kw = {}
    if args.ref_spp is not None:
        kw["ref_spp"] = args.ref_spp
    if args.max_ref_spp is not None:
        kw["max_ref_spp"] = args.max_ref_spp
    kw["exposure"], kw["tonemap"] = check_display(args)
    try:
        result = rec.recommend(args.scene, flip=args.flip, relmse=args.relmse,
                               time_budget=args.time_budget, resolution=args.resolution,
                               out=args.out, progress=not args.no_progress,
                               cache_dir=args.cache, environment=args.environment, **kw)
    except rec.RecommendError as e:
        if e.result is not None and e.result.get("candidates"):
            print(rec.format_table(e.result))
        raise UserError(str(e)) from None
    print(rec.format_table(result))
    print("wrote %s%s" % (os.path.join(args.out, "recommendation.json"),
                          " and %s (the images compared: open it in a browser)" % result["html"]
                          if result.get("html") else ""))
    return 0

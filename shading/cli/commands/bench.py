"""``python -m shading bench [--quick] [--out DIR] [--executor ray [--address ADDR]]``:
speed against accuracy.

Renders a converged ``path_ref`` reference per bench scene (cached), runs
every registered method at several budgets, writes ``results.csv`` /
``results.json``, charts, stability maps, the image-based-lighting,
area-light, real-time (shadows, ambient occlusion, shading frequency),
subsurface and indirect-light (probe leaks) failure maps and ``REPORT.md`` into DIR (with the per-family table of the
cheapest method within the tolerance, computed from the results.csv just
written), and prints which method reaches the error tolerance at least cost.  With
``--executor ray`` the references and measurements run as Ray tasks on a
cluster (:mod:`shading.tools.bench.executors`).
"""
from __future__ import annotations

import os

from shading.cli import UserError

from .render import add_display_arguments, check_display

HELP = "speed against accuracy: time and error of every method, charts, stability maps, report"

#: Set to 1 to run at test-suite size (same as --tiny).
TINY_ENV = "SHADING_BENCH_TINY"

#: The failure-map modules of :mod:`shading.tools.bench`, in report order:
#: each has ``run_<module>(mode, progress)``, ``all_figures(maps, fig_dir)``
#: (its ``maps["figures"]`` lists them) and ``report_section(maps,
#: out_dir)``.  A new family's maps join by adding its module here.
FAILURE_MAPS = ("ibl_maps", "area_maps", "realtime_maps", "sss_maps", "indirect_maps", "fit_maps",
                "denoise_maps", "many_lights")


def add_arguments(parser):
    parser.add_argument("--quick", action="store_true",
                        help="small images and budgets (a few minutes on 2 cores)")
    parser.add_argument("--tiny", action="store_true",
                        help="test-suite size (seconds); also env %s=1" % TINY_ENV)
    parser.add_argument("--out", default="benchmarks",
                        help="output directory (REPORT.md, figures/, results.*); default %(default)s")
    parser.add_argument("--cache", default=None,
                        help="reference cache directory (default ~/.cache/shading/bench)")
    parser.add_argument("--scenes", nargs="+", default=None, help="only these bench scenes (a .gltf/.glb path is a scene too)")
    parser.add_argument("--methods", nargs="+", default=None, help="only these methods")
    parser.add_argument("--repeats", type=int, default=None, help="warm repeats per point")
    parser.add_argument("--metric", choices=("flip", "relmse"), default="flip",
                        help="error metric of the recommendation (default %(default)s)")
    parser.add_argument("--tol", type=float, default=None,
                        help="error tolerance of the recommendation (default: flip 0.05, relmse 0.01)")
    parser.add_argument("--no-stability", action="store_true",
                        help="skip the stability maps, every family's failure maps "
                             "(image-based lighting, area lights, shadows, AO, shading "
                             "frequency, subsurface, indirect light) and the fitting chart")
    add_display_arguments(parser, "the images the rows' FLIP judges", tonemap="none")
    parser.add_argument("--no-html", action="store_true",
                        help="skip REPORT.html (the images compared; it renders each scene's "
                             "front again)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant (default %(default)s)")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="where the work cells run: this process, or a Ray cluster "
                             "(pip install '.[distributed]'); default %(default)s")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (e.g. 'auto' or 'ray://host:10001'; "
                             "default: start a local cluster); --executor ray only")
    parser.add_argument("--retries", type=int, default=None,
                        help="retries of a failed cell or lost worker (default 2)")
    parser.add_argument("--gpu", action="store_true",
                        help="every cell asks for a GPU and renders with cuda_ad_rgb "
                             "(with --executor ray: a Ray num_gpus=1 request)")
    parser.add_argument("--cpus-per-cell", type=float, default=1,
                        help="Ray CPUs a cell requests (default %(default)s); --executor ray only")


def run(args) -> int:
    import shading
    from shading.tools.bench import charts, metrics, recommend, report
    from shading.tools.bench import run as bench_run
    import importlib

    from shading.tools.bench import stability, stability_maps
    from shading.tools.bench.executors import CellError

    mode = "tiny" if (args.tiny or os.environ.get(TINY_ENV) == "1") else \
        ("quick" if args.quick else "full")
    if args.repeats is not None and args.repeats < 1:
        raise UserError("--repeats must be >= 1, got %d" % args.repeats)
    tol = recommend.DEFAULT_TOL[args.metric] if args.tol is None else args.tol
    if not tol > 0:
        raise UserError("--tol must be > 0, got %g" % tol)
    if args.executor != "ray" and (args.address is not None or args.cpus_per_cell != 1):
        raise UserError("--address and --cpus-per-cell need --executor ray, got --executor %s"
                        % args.executor)
    if args.retries is not None and args.retries < 0:
        raise UserError("--retries must be >= 0, got %d" % args.retries)
    if not args.cpus_per_cell > 0:
        raise UserError("--cpus-per-cell must be > 0, got %g" % args.cpus_per_cell)
    if args.executor == "ray":
        from shading.tools.bench import executors
        try:
            executors.import_ray()
        except ImportError as e:
            raise UserError(str(e)) from None
    try:
        shading.set_variant(args.variant)
    except (ValueError, RuntimeError) as e:
        raise UserError(str(e)) from None
    exposure, tonemap = check_display(args)
    cache = args.cache or bench_run.default_cache_dir()
    try:
        results = bench_run.run_bench(mode, cache_dir=cache, scene_names=args.scenes,
                                      method_names=args.methods, repeats=args.repeats,
                                      progress=not args.no_progress,
                                      executor=args.executor, address=args.address,
                                      retries=args.retries, gpu=args.gpu,
                                      cpus_per_cell=args.cpus_per_cell,
                                      environment=args.environment,
                                      display=metrics.Display(exposure, tonemap))
    except KeyError as e:
        raise UserError(e.args[0]) from None
    except CellError as e:
        raise UserError(str(e)) from None
    out = args.out
    fig_dir = os.path.join(out, "figures")
    paths = bench_run.write_results(results, out)
    figures = charts.all_charts(results["rows"], fig_dir, results.get("pairs"))
    stab, sections, n_maps = None, [], 0
    if not args.no_stability:
        stab = stability.run_stability(mode, progress=not args.no_progress)
        stability_maps.all_heatmaps(stab, fig_dir)
        n_maps += len(stab["maps"])
        for name in FAILURE_MAPS:
            mod = importlib.import_module("shading.tools.bench." + name)
            maps = getattr(mod, "run_" + name)(mode, progress=not args.no_progress)
            mod.all_figures(maps, fig_dir)
            n_maps += len(maps["figures"])
            sections.append(mod.report_section(maps, out))
    text = recommend.recommendation_text(results["rows"], results["meta"]["scenes"], tol,
                                         args.metric)
    # the per-family table from the file a reader has, not from memory
    cheapest = recommend.cheapest_by_family(bench_run.read_results(paths["csv"]), tol,
                                            args.metric)
    rpath = report.write_report(results, figures, out, text, tol, args.metric, stab,
                                cheapest=cheapest, sections=sections)
    hpath = None
    if not args.no_html:
        from shading.tools.bench import report_html
        hpath = report_html.write(results, out, rpath, progress=not args.no_progress)
    print("\nRecommendation (%s <= %g):\n%s\n" % (args.metric, tol, text))
    if results["meta"]["missing"]:
        print("not run (missing): " + "; ".join("%s (%s)" % kv for kv in results["meta"]["missing"].items()))
    if stab is not None:
        fails = stability.failures(stab)
        print("stability: %d map(s), %d failing cell(s)%s" % (
            len(stab["maps"]), len(fails), "".join("\n  " + f for f in fails[:20])))
    print("wrote %s, %s, %s%s (%d figures)" % (paths["csv"], paths["json"], rpath,
                                               ", " + hpath if hpath else "",
                                               len(figures) + n_maps))
    return 0

"""Command line: ``python -m freecad_pcs {sections,analyze,reconstruct,demo} ...``.

Exit status: 0 success, 2 bad input (one-line reason on stderr, no traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """A user error: reported in one line, exit status 2."""


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1: {v}")
    return v


def _percent(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= v <= 100.0:
        raise argparse.ArgumentTypeError(f"must be within 0..100: {v}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would exit with status 2 anyway; keep it one line
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="freecad-pcs", description="Mesh to sweep features by prominent "
                "cross-sections (PCS), LLE and adaptive affinity propagation.")
    p.add_argument("-v", "--verbose", action="store_true", help="log each stage")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("sections", help="the PCS stage alone")
    s.add_argument("mesh", help="STL, OBJ, PLY or OFF file")
    s.add_argument("--out", default="sections.json", help="JSON output (default sections.json)")
    s.add_argument("--plot", help="PNG of the mesh with its sections")
    s.add_argument("--seeds", type=_positive_int, default=500, help="number of seeds (500)")
    s.add_argument("--random-seed", type=int, default=0, help="random seed (0)")

    a = sub.add_parser("analyze", help="the whole engine: sections to sweep sets")
    a.add_argument("mesh")
    a.add_argument("--out", default="result.json")
    a.add_argument("--plot", help="PNG of the sets")
    a.add_argument("--seeds", type=_positive_int, default=500)
    a.add_argument("--neighbors", type=_positive_int, default=10, help="K of the k-NN (10)")
    a.add_argument("--dim", type=_positive_int, default=5, help="embedding dimension (5)")
    a.add_argument("--outlier-threshold", type=float, default=None,
                   help="neighbourhood frequency threshold (default 0.4 * K)")
    a.add_argument("--random-seed", type=int, default=0)
    a.add_argument("--no-compose", action="store_true",
                   help="sections and sweep sets only: no whole-part model (result has no "
                        "MODEL block; the compose stage is most of the time on a scan)")
    a.add_argument("--min-set-percent", type=_percent, default=2.5,
                   help="smallest set kept, in percent of all sections (2.5)")
    a.add_argument("--quiet", action="store_true", help="no summary line")

    r = sub.add_parser("reconstruct", help="analyse and build FreeCAD features (needs FreeCAD)")
    r.add_argument("mesh")
    r.add_argument("--out", required=True, help="output .FCStd")
    r.add_argument("--step", help="also export a STEP file")
    r.add_argument("--report", help="report.json")
    r.add_argument("--seeds", type=_positive_int, default=500)
    r.add_argument("--random-seed", type=int, default=0)
    r.add_argument("--features", choices=("body", "part", "sets"), default="body",
                   help="body: a PartDesign Body of sketches, Pad/Pocket/Revolution/Groove/"
                        "Helix/Pipe/Loft in the composed order (default); part: "
                        "Part-workbench features with "
                        "booleans; sets: one feature per enabled set (no composition)")
    r.add_argument("--compare-png", help="PNG of the mesh (unexplained regions red) above the "
                                         "built part")

    d = sub.add_parser("demo", help="the whole job on a built-in sample part")
    d.add_argument("--out", default="demo-out", help="output folder (demo-out)")
    d.add_argument("--sample", default="tee", help="sample part name (tee)")
    d.add_argument("--seeds", type=_positive_int, default=400)
    return p


def _check_mesh_arg(path):
    if not os.path.exists(path):
        raise BadInput(f"mesh file not found: {path}")


def _check_out(path):
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise BadInput(f"output folder does not exist: {d}")


def cmd_sections(args) -> int:
    from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

    _check_mesh_arg(args.mesh)
    _check_out(args.out)
    params = AnalysisParams(n_seeds=args.seeds, random_state=args.random_seed,
                            workers=AnalysisParams.command_line_workers())
    res, model = analyze_mesh(args.mesh, params, stop_after="sections")
    sections, timings = res.sections, res.timings
    # compact: the rocker arm's 889 sections are 13 MB and 1.2 s indented, 7 MB and 0.16 s so
    res.to_json(args.out, indent=None)
    if args.plot:
        from freecad_pcs.engine.plot import plot_pcs

        plot_pcs(model, sections, args.plot, title=f"{os.path.basename(args.mesh)}: "
                 f"{len(sections)} PCS")
    nf = res.summary["full"]
    print(f"{os.path.basename(args.mesh)}: {len(sections)} sections ({nf} full, "
          f"{len(sections) - nf} partial) from {res.summary['seeds']} seeds in "
          f"{timings['sections']:.2f} s -> {args.out}")
    return EXIT_OK


def run_analysis(mesh, out, plot=None, seeds=500, neighbors=10, dim=5, outlier_threshold=None,
                 random_seed=0, title=None, min_set_percent=2.5, compose=True):
    from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

    params = AnalysisParams(n_seeds=seeds, neighbors=neighbors, dim=dim,
                            outlier_threshold=outlier_threshold, random_state=random_seed,
                            min_set_share=min_set_percent / 100.0, compose=compose,
                            workers=AnalysisParams.command_line_workers())
    result, model = analyze_mesh(mesh, params)
    if out:
        result.to_json(out, indent=None)  # compact, as ``sections`` writes it
    if plot:
        from freecad_pcs.engine.plot import plot_sets

        plot_sets(model, result, plot, title=title or (
            f"{os.path.basename(str(mesh))}: {len(result.sets)} sets"))
    return result, model


def cmd_analyze(args) -> int:
    _check_mesh_arg(args.mesh)
    _check_out(args.out)
    result, _ = run_analysis(args.mesh, args.out, args.plot, args.seeds, args.neighbors,
                             args.dim, args.outlier_threshold, args.random_seed,
                             min_set_percent=args.min_set_percent,
                             compose=not args.no_compose)
    if not args.quiet:
        s = result.summary
        kinds = {}
        for st in result.sets:
            kinds[st["kind"]] = kinds.get(st["kind"], 0) + 1
        ktxt = ", ".join(f"{v} {k}" for k, v in sorted(kinds.items()))
        print(f"{os.path.basename(args.mesh)}: {s.get('sections', 0)} sections, "
              f"{s.get('outliers', 0)} outliers, {len(result.sets)} sets ({ktxt}) in "
              f"{result.timings.get('total', 0):.2f} s -> {args.out}")
    return EXIT_OK


def cmd_reconstruct(args) -> int:
    _check_mesh_arg(args.mesh)
    _check_out(args.out)
    from freecad_pcs import headless

    return headless.run_reconstruct(args.mesh, args.out, step=args.step, report=args.report,
                                    seeds=args.seeds, random_seed=args.random_seed,
                                    features=args.features, compare_png=args.compare_png)


def cmd_demo(args) -> int:
    from freecad_pcs import headless

    return headless.run_demo(args.out, sample=args.sample, seeds=args.seeds)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from freecad_pcs.engine.types import MeshError

    handlers = {"sections": cmd_sections, "analyze": cmd_analyze,
                "reconstruct": cmd_reconstruct, "demo": cmd_demo}
    try:
        return handlers[args.command](args)
    except (BadInput, MeshError) as exc:
        sys.stderr.write(f"freecad-pcs: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("freecad-pcs: interrupted\n")
        return EXIT_INTERNAL
    except Exception as exc:  # an internal error: say so in one line, log the rest
        if args.verbose:
            logging.exception("internal error")
        sys.stderr.write(f"freecad-pcs: internal error: {type(exc).__name__}: {exc}\n")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())

"""The ``polymech`` command line (CONVENTIONS.md §5): parse, call the API, print.

Exit codes: 0 ok; 2 bad input or usage (one line on stderr, no traceback); 3 a flagged state
(the result is still written and printed). ``--json`` prints exactly one JSON object on stdout;
progress and logs go to stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys

import numpy as np

from .errors import PolymechError

log = logging.getLogger("polymech")

EXIT_OK, EXIT_USAGE, EXIT_FLAGGED = 0, 2, 3


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _finite(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {s!r}")
        return v
    return conv


def _positive_int(name):
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {v}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="polymech", description="Vertex-model mechanics of polygon meshes.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging on stderr")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    g = sub.add_parser("generate", help="write a generated mesh")
    gs = g.add_subparsers(dest="kind", required=True, parser_class=_Parser)
    for kind in ("hexagonal", "tilted", "phi"):
        k = gs.add_parser(kind)
        k.add_argument("--nx", type=_positive_int("--nx"), required=True)
        k.add_argument("--ny", type=_positive_int("--ny"), required=True)
        if kind == "tilted":
            k.add_argument("--tilt", type=_finite("--tilt"), required=True)
        if kind == "phi":
            k.add_argument("--phi", type=_finite("--phi"), required=True,
                           help="angle between horizontal and diagonal sides (radians)")
            k.add_argument("--h", type=_finite("--h"), help="cell height")
            k.add_argument("--w", type=_finite("--w"), help="cell width")
            k.add_argument("--p0", type=_finite("--p0"),
                           help="instead of --h/--w: the compatible ground state for this p0")
            k.add_argument("--branch", type=int, choices=(1, -1), default=1,
                           help="root for --p0: +1 tall (default) or -1 wide cells")
        k.add_argument("-o", "--output", required=True)
    k = gs.add_parser("voronoi")
    k.add_argument("--cells", type=_positive_int("--cells"), required=True)
    k.add_argument("--seed", type=int, default=0)
    k.add_argument("-o", "--output", required=True)

    m = sub.add_parser("moduli", help="ground state and elastic moduli of a mesh")
    m.add_argument("mesh")
    m.add_argument("--p0", type=_finite("--p0"))
    m.add_argument("--r", type=_finite("--r"))
    m.add_argument("--tension", type=_finite("--tension"), default=0.0,
                   help="uniform line tension Lambda per edge")
    m.add_argument("--method", choices=("schur", "finite-strain"), default="schur")
    m.add_argument("--strain", type=_finite("--strain"), default=1e-3,
                   help="finite-strain amplitude epsilon (default 1e-3, the seed's)")
    m.add_argument("--scheme", choices=("one-sided", "central"), default="one-sided",
                   help="finite strain: +eps only (the seed's) or +-eps")
    m.add_argument("--spectrum", action="store_true",
                   help="also report the lowest eigenvalues of H (shift-invert Lanczos)")
    m.add_argument("--no-t1", action="store_true",
                   help="freeze the topology during relaxation (no T1 transitions)")
    m.add_argument("--t1-threshold", type=_finite("--t1-threshold"), default=0.02,
                   help="swap edges shorter than this x the mean edge length (default 0.02)")
    m.add_argument("--check", action="store_true",
                   help="recompute by the other method and report the disagreement")
    m.add_argument("--fixed-box", action="store_true", help="keep the box (sigma reported)")
    m.add_argument("--no-relax", action="store_true",
                   help="use the mesh as the reference state as it is")
    m.add_argument("--solver", default="auto",
                   help="auto (default), pardiso, superlu or dense")
    m.add_argument("--zero-tol", type=_finite("--zero-tol"), default=1e-8,
                   help="eigenvalues below this x mean|diag H| count as zero modes")
    m.add_argument("--force-tol", type=_finite("--force-tol"), default=1e-10)
    m.add_argument("--box", type=_finite("--box"), nargs=4, metavar=("A1X", "A1Y", "A2X", "A2Y"),
                   help="periodic box (rows = lattice vectors) for files without one")
    m.add_argument("--unit-area", action="store_true",
                   help="rescale the mesh to unit mean cell area first (e.g. label images, "
                        "which come in pixels)")
    m.add_argument("-o", "--output", help="write the HDF5 results file")
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    mf = sub.add_parser("meanfield", help="the seed's mean-field moduli")
    mf.add_argument("--p0", type=_finite("--p0"), required=True)
    mf.add_argument("--r", type=_finite("--r"), required=True)
    mf.add_argument("--json", action="store_true")

    c = sub.add_parser("check", help="validate a mesh file")
    c.add_argument("mesh")
    c.add_argument("--box", type=_finite("--box"), nargs=4, metavar=("A1X", "A1Y", "A2X", "A2Y"))
    c.add_argument("--json", action="store_true")
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * args.verbose
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="polymech %(levelname)s: %(message)s")
    try:
        return {"generate": _generate, "moduli": _moduli, "meanfield": _meanfield,
                "check": _check}[args.verb](args, argv)
    except PolymechError as exc:
        print(f"polymech: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"polymech: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE


# ---------------------------------------------------------------------- verbs
def _generate(args, argv):
    from . import generate
    from .io import write_mesh
    from .meanfield import compatible_shape

    if args.kind == "hexagonal":
        mesh = generate.hexagonal(args.nx, args.ny)
    elif args.kind == "tilted":
        mesh = generate.tilted(args.nx, args.ny, args.tilt)
    elif args.kind == "phi":
        if args.p0 is not None:
            if args.h is not None or args.w is not None:
                raise PolymechError("give either --p0 or --h/--w, not both")
            s = compatible_shape(args.p0, args.phi, args.branch)
            if not np.isfinite(s["h"]):
                raise PolymechError(f"no compatible phi-family shape for p0={args.p0}, "
                                    f"phi={args.phi} (needs p0^2 >= 8 f(phi) and l1 > 0)")
            h, w = float(s["h"]), float(s["w"])
        else:
            if args.h is None or args.w is None:
                raise PolymechError("generate phi needs --h and --w (or --p0)")
            h, w = args.h, args.w
        mesh = generate.phi_lattice(args.nx, args.ny, args.phi, h, w)
    else:
        mesh = generate.voronoi(args.cells, args.seed)
    mesh.validate()
    write_mesh(mesh, args.output)
    print(f"wrote {args.output}: {mesh.n_cells} cells, {mesh.n_vertices} vertices",
          file=sys.stderr)
    return EXIT_OK


def _read(args):
    from .io import read_mesh

    box = None if args.box is None else np.asarray(args.box, dtype=float).reshape(2, 2)
    return read_mesh(args.mesh, box=box)


def _moduli(args, argv):
    from .io import write_results
    from .model import Model
    from .moduli import compute_moduli
    from .relax import RelaxOptions

    mesh = _read(args)
    if args.unit_area:
        s = 1.0 / np.sqrt(np.mean(mesh.cell_areas()))
        mesh = mesh.with_geometry(mesh.vertices * s, None if mesh.box is None else mesh.box * s)
    model = Model.vertex_model(mesh, args.p0, args.r,
                               tension=args.tension if args.tension else None)
    if not (0 < abs(args.strain) < 0.5):
        raise PolymechError(f"--strain must satisfy 0 < |eps| < 0.5 (got {args.strain})")
    res = compute_moduli(model, mesh, relax=not args.no_relax, box=not args.fixed_box,
                         solver=args.solver, zero_tol=args.zero_tol,
                         relax_options=RelaxOptions(force_tol=args.force_tol,
                                                    t1=not args.no_t1,
                                                    t1_threshold=args.t1_threshold),
                         method=args.method, eps=args.strain, scheme=args.scheme,
                         check=True if args.check else "auto", spectrum=args.spectrum)
    if args.output:
        cmd = "polymech " + " ".join(shlex.quote(a) for a in (argv if argv is not None
                                                               else sys.argv[1:]))
        write_results(args.output, res, res.model or model, command=cmd)
    if args.json:
        print(json.dumps(res.to_dict(), allow_nan=False))
    else:
        _print_moduli(res)
    if res.status != "ok":
        print(f"polymech: {res.status}: {res.message}", file=sys.stderr)
        return EXIT_FLAGGED
    return EXIT_OK


def _print_moduli(res):
    out = sys.stdout
    print(f"status    {res.status}" + (f"  ({res.message})" if res.message else ""), file=out)
    print(f"cells     {res.mesh.n_cells}   vertices {res.mesh.n_vertices}   "
          f"area {res.area:.6g}", file=out)
    st = "n/a" if res.stress is None else " ".join(f"{x:.2e}" for x in res.stress)
    print(f"energy    {res.energy:.12g}   max force {res.max_force:.2e}   stress {st}", file=out)
    lam = res.smallest_nonzero_eigenvalue
    print(f"modes     zero {res.n_zero_modes}   negative {res.n_negative_modes}   "
          f"T1 {res.n_t1}   solver {res.solver}"
          + (f"   smallest non-zero eigenvalue {lam:.3g}" if np.isfinite(lam) else ""), file=out)
    print(f"{'':10}{'G':>14}{'K':>14}{'Y':>14}{'nu':>14}{'G_xy':>14}", file=out)
    for name in ("affine", "relaxed"):
        m = getattr(res, name)
        print(f"{name:10}" + "".join(f"{v:14.8g}" for v in (m.G, m.K, m.Y, m.nu, m.G_xy)),
              file=out)
    if res.check is not None:
        print(f"check     {res.check['method']}: largest relative disagreement "
              f"{res.check['max_rel_diff']:.2e}", file=out)


def _meanfield(args, argv):
    from .meanfield import affine_shear_range, mean_field

    if args.r < 0:
        raise PolymechError(f"rigidity ratio r must be >= 0 (got {args.r})")
    mf = mean_field(args.p0, args.r).point()

    def num(x):
        return None if x is None or (isinstance(x, float) and not np.isfinite(x)) else x

    out = {k: num(mf[k]) for k in ("G", "K", "Y", "nu", "a", "p")}
    out["regime"] = mf["regime"]
    out["tension"] = num(mf["tension"])
    aff = {k: num(mf[f"{k}_aff"]) for k in ("G", "K", "Y", "nu")}
    if mf["regime"] == "compatible":
        aff = {"K": num(mf["K_aff"])}
        lo, hi = affine_shear_range(args.p0, args.r)
        aff["G_range"] = [num(lo), num(hi)]
    if mf["regime"] == "collapsed":
        aff = {}
    out["affine"] = aff
    out["p0"], out["r"] = args.p0, args.r
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(f"regime    {out['regime']}   p {out['p']}   a {out['a']}   "
              f"tension {out['tension']}")
        print(f"relaxed   G {out['G']}   K {out['K']}   Y {out['Y']}   nu {out['nu']}")
        print("affine    " + "   ".join(f"{k} {v}" for k, v in aff.items()))
    return EXIT_OK


def _check(args, argv):
    mesh = _read(args)
    info = {"file": args.mesh, "valid": True, "n_cells": mesh.n_cells,
            "n_vertices": mesh.n_vertices, "n_edges": mesh.topology.edges.n,
            "periodic": mesh.periodic,
            "sides": {int(k): int(v) for k, v in zip(*np.unique(np.diff(mesh.offsets),
                                                                return_counts=True))},
            "area": mesh.area(), "cell_data": sorted(mesh.cell_data)}
    if args.json:
        print(json.dumps(info, allow_nan=False))
    else:
        print(f"{args.mesh}: valid, {mesh.n_cells} cells, {mesh.n_vertices} vertices, "
              f"{'periodic' if mesh.periodic else 'open'}, area {mesh.area():.6g}")
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

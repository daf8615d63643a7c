"""``polymech moduli MESH --p0 P0 --r R``: ground state and elastic moduli of a mesh."""

from __future__ import annotations

import sys

import numpy as np

from .. import tolerances as tol
from ..linalg import SOLVER_NAMES
from .common import EXIT_FLAGGED, EXIT_OK, check_output, command_line, fmt, number, print_json
from .inputs import add_input_arguments, annotate, read_input
from .model_args import add_model_arguments, build_model


def add_parser(sub):
    m = sub.add_parser("moduli", help="ground state and elastic moduli of a mesh")
    m.add_argument("mesh")
    add_input_arguments(m)
    add_model_arguments(m)
    m.add_argument("--method", choices=("schur", "finite-strain"), default="schur")
    m.add_argument("--strain", type=number("--strain", low=-0.5, high=0.5, low_open=True,
                                           high_open=True), default=tol.STRAIN_EPS,
                   help=f"finite-strain amplitude epsilon (default {tol.STRAIN_EPS:g}, the "
                        "seed's)")
    m.add_argument("--scheme", choices=("one-sided", "central"), default="one-sided",
                   help="finite strain: +eps only (the seed's) or +-eps")
    m.add_argument("--spectrum", action="store_true",
                   help="also report the lowest eigenvalues of H (shift-invert Lanczos)")
    m.add_argument("--no-t1", action="store_true",
                   help="freeze the topology during relaxation (no T1 transitions)")
    m.add_argument("--t1-threshold", type=number("--t1-threshold", low=0, high=0.5,
                                                 low_open=True),
                   default=tol.T1_THRESHOLD,
                   help=f"swap edges shorter than this x the mean edge length (default "
                        f"{tol.T1_THRESHOLD:g})")
    m.add_argument("--keep-vertices", action="store_true",
                   help="keep vertices of four or more cells as they are (default: split where "
                        "a split lowers the energy)")
    m.add_argument("--no-t2", action="store_true",
                   help="never remove a collapsing triangle (T2); report 'collapsed' instead")
    m.add_argument("--check", action="store_true",
                   help="recompute by the other method and report the disagreement")
    m.add_argument("--fixed-box", action="store_true", help="keep the box (sigma reported)")
    m.add_argument("--no-relax", action="store_true",
                   help="use the mesh as the reference state as it is")
    m.add_argument("--solver", default="auto", choices=SOLVER_NAMES,
                   help="linear solver of the moduli stage (the relaxation always factorizes: "
                        "with an iterative choice it uses the default direct backend)")
    m.add_argument("--zero-tol", type=number("--zero-tol", low=0, high=1e-2, low_open=True),
                   default=tol.ZERO_TOL,
                   help="eigenvalues below this x the eigenvalue scale count as zero modes")
    m.add_argument("--force-tol", type=number("--force-tol", low=0, high=1.0, low_open=True),
                   default=tol.FORCE_TOL, help="convergence: largest vertex force")
    m.add_argument("--max-iter", type=int, default=None,
                   help="relaxation: Newton iteration budget (default 1000)")
    m.add_argument("--bulk-rows", type=int, default=None, metavar="K",
                   help="open patch: also the bulk estimate from the cells at least K rows "
                        "from the boundary (polymech.response.bulk)")
    m.add_argument("-o", "--output", help="write the HDF5 results file (.h5)")
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    m.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def run(args, argv):
    from ..io import write_results
    from ..relaxation import RelaxOptions
    from ..response import compute_moduli
    from .progress import RelaxProgress

    check_output(args.output, (".h5", ".hdf5"), "the results file (-o)", inputs=(args.mesh,))
    if args.max_iter is not None and args.max_iter < 1:
        from ..errors import PolymechError

        raise PolymechError(f"--max-iter must be >= 1, got {args.max_iter}")
    mesh = read_input(args)
    model = build_model(args, mesh)
    ropt = RelaxOptions(force_tol=args.force_tol, t1=not args.no_t1,
                        t1_threshold=args.t1_threshold, t2=not args.no_t2,
                        split_vertices=not args.keep_vertices,
                        progress=None if args.quiet else RelaxProgress())
    if args.max_iter is not None:
        ropt.max_iter = args.max_iter
    res = compute_moduli(model, mesh, relax=not args.no_relax, box=not args.fixed_box,
                         solver=args.solver, zero_tol=args.zero_tol, relax_options=ropt,
                         method=args.method, eps=args.strain, scheme=args.scheme,
                         check=True if args.check else "auto", spectrum=args.spectrum)
    annotate(res, args)
    bulk = None
    if args.bulk_rows is not None:
        from ..response.bulk import interior_moduli

        bulk = interior_moduli(res, args.bulk_rows)
    if args.output:
        write_results(args.output, res, command=command_line(argv), input_mesh=mesh)
    if args.json:
        print_json(dict(res.to_dict(), **({"bulk": bulk.to_dict()} if bulk else {})))
    else:
        print_moduli(res)
        if bulk is not None:
            m = bulk.moduli
            print(f"{'bulk':10}" + "".join(f" {fmt(v, '13.7g', 'undefined'):>13}"
                                           for v in (m.G, m.K, m.Y, m.nu, m.G_xy))
                  + f"   ({len(bulk.cells)} cells >= {bulk.rows} rows in)")
    if not res.ok:
        print(f"polymech: {res.status}: {res.message}", file=sys.stderr)
        return EXIT_FLAGGED
    return EXIT_OK


def print_moduli(res, out=None):
    """The text summary of a :class:`~polymech.response.ModuliResult`."""
    out = out or sys.stdout
    print(f"status    {res.status}" + (f"  ({res.message})" if res.message else ""), file=out)
    print(f"cells     {res.mesh.n_cells}   vertices {res.mesh.n_vertices}   "
          f"area {res.area:.6g}", file=out)
    st = "n/a" if res.stress is None else " ".join(f"{x:.2e}" for x in res.stress)
    print(f"energy    {res.energy:.12g}   max force {res.max_force:.2e}   stress {st}", file=out)
    lam = res.smallest_nonzero_eigenvalue
    nz = fmt(res.n_zero_modes, "d", "not counted")
    nn = fmt(res.n_negative_modes, "d", "not counted")
    print(f"modes     zero {nz}   negative {nn}   T1 {res.n_t1}   T2 {res.n_t2}   "
          f"solver {res.solver}"
          + (f"   smallest non-zero eigenvalue {lam:.3g}" if np.isfinite(lam) else ""), file=out)
    print(f"{'':10}{'G':>14}{'K':>14}{'Y':>14}{'nu':>14}{'G_xy':>14}", file=out)
    for name in ("affine", "relaxed"):
        m = getattr(res, name)
        print(f"{name:10}" + "".join(f" {fmt(v, '13.7g', 'undefined'):>13}"
                                     for v in (m.G, m.K, m.Y, m.nu, m.G_xy)), file=out)
    if res.check is not None:
        print(f"check     {res.check['method']}: largest relative disagreement "
              f"{res.check['max_rel_diff']:.2e}", file=out)

"""``polymech rheology MESH --p0 P0 --r R``: storage and loss moduli G′(ω), G″(ω) of a relaxed
state with overdamped vertices (CONVENTIONS.md §7)."""

from __future__ import annotations

import sys

import numpy as np

from .. import tolerances as tol
from ..errors import PolymechError
from .common import (EXIT_FLAGGED, EXIT_OK, check_output, command_line, fmt, integer, number,
                     print_json)
from .inputs import add_input_arguments, read_input
from .model_args import add_model_arguments, build_model


def add_parser(sub):
    m = sub.add_parser("rheology", help="frequency-dependent (viscoelastic) moduli G'(w), G''(w)")
    m.add_argument("mesh")
    add_input_arguments(m)
    add_model_arguments(m)
    pos = number("--omega", low=0, low_open=True)
    m.add_argument("--omega", type=pos, nargs="+", metavar="W",
                   help="frequencies (> 0, units K A0 / zeta); default a log grid")
    m.add_argument("--omega-min", type=number("--omega-min", low=0, low_open=True),
                   default=None, help=f"lowest frequency of the grid (default "
                                      f"{tol.RHEOLOGY_OMEGA_MIN:g})")
    m.add_argument("--omega-max", type=number("--omega-max", low=0, low_open=True),
                   default=None, help=f"highest frequency of the grid (default "
                                      f"{tol.RHEOLOGY_OMEGA_MAX:g})")
    m.add_argument("--n", type=integer("--n", low=1, high=100000), default=None,
                   help=f"frequencies of the log grid (default {tol.RHEOLOGY_N_OMEGA})")
    m.add_argument("--friction", type=number("--friction", low=0, low_open=True), default=1.0,
                   help="vertex friction zeta against the affine flow (default 1)")
    m.add_argument("--method", choices=("fast", "exact"), default="fast",
                   help="fast: one factorization for all frequencies (reduced model with an "
                        "error estimate); exact: a sparse complex solve per frequency")
    m.add_argument("--tol", type=number("--tol", low=0, high=1, low_open=True, high_open=True),
                   default=tol.RHEOLOGY_TOL,
                   help=f"fast route: target relative error of C*(w) (default "
                        f"{tol.RHEOLOGY_TOL:g})")
    m.add_argument("--max-basis", type=integer("--max-basis", low=6), default=
                   tol.RHEOLOGY_MAX_BASIS, help="fast route: largest reduced basis")
    m.add_argument("--solver", default="auto", choices=("auto", "pardiso", "superlu", "dense"),
                   help="direct backend")
    m.add_argument("--no-t1", action="store_true",
                   help="freeze the topology during relaxation (no T1 transitions)")
    m.add_argument("--keep-vertices", action="store_true",
                   help="keep vertices of four or more cells as they are (default: split where "
                        "a split lowers the energy)")
    m.add_argument("--fixed-box", action="store_true", help="keep the box (sigma reported)")
    m.add_argument("--no-relax", action="store_true",
                   help="use the mesh as the reference state as it is")
    m.add_argument("--zero-tol", type=number("--zero-tol", low=0, high=1e-2, low_open=True),
                   default=tol.ZERO_TOL,
                   help="eigenvalues below this x the eigenvalue scale count as zero modes")
    m.add_argument("--force-tol", type=number("--force-tol", low=0, high=1.0, low_open=True),
                   default=tol.FORCE_TOL, help="relaxation: largest vertex force")
    m.add_argument("--max-iter", type=integer("--max-iter", low=1), default=None,
                   help="relaxation: Newton iteration budget (default 1000)")
    m.add_argument("--plot", metavar="PNG", help="write the log-log G', G'' plot")
    m.add_argument("-o", "--output", help="write the HDF5 results file (.h5)")
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    m.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def frequencies(args) -> np.ndarray:
    """The ω of the command line: ``--omega`` values, or the log grid of --omega-min/max/--n."""
    grid = (args.omega_min, args.omega_max, args.n)
    if args.omega is not None:
        if any(v is not None for v in grid):
            raise PolymechError("give either --omega W ... or the grid options --omega-min, "
                                "--omega-max, --n, not both")
        return np.asarray(args.omega, dtype=float)
    lo = tol.RHEOLOGY_OMEGA_MIN if args.omega_min is None else args.omega_min
    hi = tol.RHEOLOGY_OMEGA_MAX if args.omega_max is None else args.omega_max
    n = tol.RHEOLOGY_N_OMEGA if args.n is None else args.n
    if hi < lo or (hi == lo and n > 1):
        raise PolymechError(f"--omega-max ({hi:g}) must exceed --omega-min ({lo:g})")
    return np.logspace(np.log10(lo), np.log10(hi), n)


def run(args, argv):
    from ..io.rheology_file import write_rheology
    from ..relaxation import RelaxOptions
    from ..response.rheology import rheology
    from .progress import RelaxProgress

    check_output(args.output, (".h5", ".hdf5"), "the results file (-o)", inputs=(args.mesh,))
    check_output(args.plot, (".png",), "the plot (--plot)", inputs=(args.mesh,))
    omega = frequencies(args)
    mesh = read_input(args)
    model = build_model(args, mesh)
    ropt = RelaxOptions(force_tol=args.force_tol, t1=not args.no_t1, box=not args.fixed_box,
                        split_vertices=not args.keep_vertices,
                        progress=None if args.quiet else RelaxProgress())
    if args.max_iter is not None:
        ropt.max_iter = args.max_iter
    res = rheology(model, mesh, omega, friction=args.friction, method=args.method,
                   tol=args.tol, relax=not args.no_relax, relax_options=ropt,
                   solver=args.solver, zero_tol=args.zero_tol, max_basis=args.max_basis)
    if args.output:
        write_rheology(args.output, res, command=command_line(argv))
    if args.plot:
        from ..response.rheology_plot import plot_spectrum

        plot_spectrum(res, args.plot, title=f"{res.mesh.n_cells} cells, "
                      + ", ".join(f"{k} = {v:g}" for k, v in res.meta.items()
                                  if k in ("p0", "r")))
    if args.json:
        print_json(res.to_dict())
    else:
        print_rheology(res)
    if not res.ok:
        print(f"polymech: {res.status}: {res.message}", file=sys.stderr)
        return EXIT_FLAGGED
    return EXIT_OK


def print_rheology(res, out=None):
    """The text summary of a :class:`~polymech.response.rheology.RheologyResult`."""
    out = out or sys.stdout
    print(f"status    {res.status}" + (f"  ({res.message})" if res.message else ""), file=out)
    print(f"cells     {res.mesh.n_cells}   vertices {res.mesh.n_vertices}   "
          f"area {res.area:.6g}   max force {res.max_force:.2e}", file=out)
    print(f"modes     zero {fmt(res.n_zero_modes, 'd', 'not counted')}   negative "
          f"{fmt(res.n_negative_modes, 'd', 'not counted')}   coupled to strain "
          f"{res.n_coupled_modes}", file=out)
    est = fmt(np.max(res.error_estimate) if len(res.error_estimate) else None, ".2e")
    print(f"method    {res.method} ({res.solver})   basis {res.n_basis}   "
          f"{'estimated error' if res.method == 'fast' else 'residual'} {est}", file=out)
    print(f"{'':10}{'G':>14}{'K':>14}{'Y':>14}{'nu':>14}{'G_xy':>14}", file=out)
    for name in ("affine", "relaxed"):
        m = getattr(res, name)
        print(f"{name:10}" + "".join(f" {fmt(v, '13.7g', 'undefined'):>13}"
                                     for v in (m.G, m.K, m.Y, m.nu, m.G_xy)), file=out)
    print(f"{'omega':>12}{'Gp':>13}{'Gpp':>13}{'Kp':>13}{'Kpp':>13}{'G_xy_p':>13}"
          f"{'G_xy_pp':>13}", file=out)
    for j, w in enumerate(res.omega):
        vals = (res.storage["G"][j], res.loss["G"][j], res.storage["K"][j], res.loss["K"][j],
                res.storage["G_xy"][j], res.loss["G_xy"][j])
        print(f"{w:12.4g}" + "".join(f"{fmt(v, '13.5g', 'undefined'):>13}" for v in vals),
              file=out)
    cross = res.crossover("G")
    print("crossover " + (", ".join(f"{w:.4g}" for w in cross) if cross
                          else "none (G' and G'' do not cross on this grid)"), file=out)

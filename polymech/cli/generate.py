"""``polymech generate KIND ... -o FILE``: write a generated mesh."""

from __future__ import annotations

import sys

import numpy as np

from ..errors import PolymechError
from .common import EXIT_OK, integer, number


def add_parser(sub):
    g = sub.add_parser("generate", help="write a generated mesh")
    gs = g.add_subparsers(dest="kind", required=True, parser_class=type(g))
    for kind in ("hexagonal", "tilted", "phi"):
        k = gs.add_parser(kind)
        k.add_argument("--nx", type=integer("--nx", high=10**5), required=True)
        k.add_argument("--ny", type=integer("--ny", high=10**5), required=True)
        if kind == "tilted":
            k.add_argument("--tilt", type=number("--tilt", magnitude=1e6), required=True)
        if kind == "phi":
            k.add_argument("--phi", type=number("--phi", low=0, high=np.pi, low_open=True,
                                                high_open=True), required=True,
                           help="angle between horizontal and diagonal sides (radians)")
            k.add_argument("--h", type=number("--h", low=0, low_open=True), help="cell height")
            k.add_argument("--w", type=number("--w", low=0, low_open=True), help="cell width")
            k.add_argument("--p0", type=number("--p0"),
                           help="instead of --h/--w: the compatible ground state for this p0")
            k.add_argument("--branch", type=int, choices=(1, -1), default=1,
                           help="root for --p0: +1 tall (default) or -1 wide cells")
        k.add_argument("-o", "--output", required=True)
    k = gs.add_parser("voronoi")
    k.add_argument("--cells", type=integer("--cells", low=3, high=10**7), required=True)
    k.add_argument("--seed", type=integer("--seed", low=0, high=2**63 - 1), default=0)
    k.add_argument("-o", "--output", required=True)


def run(args, argv):
    from .. import generate
    from ..io import check_mesh_output, write_mesh
    from ..meanfield import compatible_shape

    check_mesh_output(args.output)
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

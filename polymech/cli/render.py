"""``polymech render RESULTS.h5 -o OUT.png``: an off-screen picture of a result."""

from __future__ import annotations

from .common import EXIT_OK, integer, number


def add_parser(sub):
    r = sub.add_parser("render", help="off-screen picture: cells coloured by a field, arrows "
                                      "for a displacement field")
    r.add_argument("results", help="HDF5 results file (polymech moduli -o)")
    r.add_argument("-o", "--output", required=True, help="OUT.png (or .jpg)")
    r.add_argument("--cells", default="shape_index", metavar="FIELD",
                   help="cell field to colour by (default shape_index; e.g. area, pressure, "
                        "tension, stress_xy, K); 'none' for plain cells")
    r.add_argument("--arrows", metavar="FIELD",
                   help="point vector field drawn as arrows (u_xy, u_shear, displacement, ...)")
    r.add_argument("--tile", type=integer("--tile", low=1, high=100), nargs=2,
                   metavar=("NX", "NY"), help="repeat the periodic cell NX x NY times")
    r.add_argument("--size", type=integer("--size", low=16, high=8192), nargs=2,
                   metavar=("W", "H"), default=[1200, 900], help="pixels (default 1200 900)")
    r.add_argument("--arrow-length", type=number("--arrow-length", low=0, low_open=True,
                                                 high=100), default=1.0,
                   help="longest arrow in mean cell diameters (default 1)")
    r.add_argument("--cmap", default="viridis", help="matplotlib colour map name")
    r.add_argument("--point", help="render one sweep point (its key under /points)")
    r.add_argument("--no-title", action="store_true", help="no title line")


def run(args, argv):
    from ..errors import PolymechError
    from ..io.paths import check_output
    from ..io.render import RENDER_EXT, render

    check_output(args.output, RENDER_EXT, "the picture (-o)", inputs=(args.results,))
    import matplotlib

    if args.cmap not in matplotlib.colormaps:
        raise PolymechError(f"unknown colour map {args.cmap!r}")
    cells = None if args.cells.lower() == "none" else args.cells
    render(args.results, args.output, cells=cells, arrows=args.arrows, tile=args.tile,
           size=args.size, title=not args.no_title, arrow_length=args.arrow_length,
           cmap=args.cmap, point=args.point)
    print(f"wrote {args.output}")
    return EXIT_OK

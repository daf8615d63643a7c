"""``polymech export RESULTS.h5 -o OUT.vtu | OUT.vtkhdf | OUT.pvd``: ParaView-ready VTK."""

from __future__ import annotations

from .common import EXIT_OK, integer, print_json


def add_parser(sub):
    e = sub.add_parser("export", help="write a results file as VTK for ParaView "
                                      "(.vtu, .vtkhdf, .pvd)")
    e.add_argument("results", help="HDF5 results file (polymech moduli -o), or a sweep file")
    e.add_argument("-o", "--output", required=True, help="OUT.vtu, OUT.vtkhdf or OUT.pvd")
    e.add_argument("--tile", type=integer("--tile", low=1, high=100), nargs=2,
                   metavar=("NX", "NY"), help="repeat the periodic cell NX x NY times")
    e.add_argument("--fields", nargs="+", metavar="FIELD",
                   help="only these point / cell arrays (default: all)")
    e.add_argument("--series", choices=("modes", "points"),
                   help="a series of one step per non-affine mode, or per sweep point "
                        "(default: points for a sweep file, modes for .pvd of one result)")
    e.add_argument("--point", help="export one sweep point (its key under /points)")
    e.add_argument("--json", action="store_true", help="print the files written as JSON")


def run(args, argv):
    from ..io.export import check_export_output, export_vtk

    check_export_output(args.output)
    files = export_vtk(args.results, args.output, tile=args.tile, fields=args.fields,
                       series=args.series, point=args.point)
    if args.json:
        print_json({"files": files})
    else:
        extra = f" (+ {len(files) - 1} step files)" if len(files) > 1 else ""
        print(f"wrote {files[0]}{extra}")
    return EXIT_OK

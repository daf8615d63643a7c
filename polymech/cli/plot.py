"""``polymech plot fig3|fig4|fig5 -o OUT.png``: the seed paper's figures (matplotlib)."""

from __future__ import annotations

from .common import EXIT_OK, check_output, integer, number, print_json

FIGURES = ("fig3", "fig4", "fig5")


def add_parser(sub):
    p = sub.add_parser("plot", help="the seed's figures: fig3 (a, p, tension vs p0), fig4 "
                                    "(moduli vs p0), fig5 (maps over p0 x r)")
    p.add_argument("figure", choices=FIGURES)
    p.add_argument("-o", "--output", required=True, help="OUT.png")
    p.add_argument("--mesh", help="fig4: the mesh to relax at every p0 (default: a hexagonal "
                                  "lattice of --nx x --ny cells)")
    p.add_argument("--nx", type=integer("--nx", low=1, high=200), default=None,
                   help="hexagonal lattice columns (default 4 for fig4, 2 otherwise)")
    p.add_argument("--ny", type=integer("--ny", low=1, high=200), default=None)
    p.add_argument("--r", type=number("--r", low=0, low_open=True), default=0.1,
                   help="fig4: rigidity ratio (default 0.1)")
    p.add_argument("--p0", type=number("--p0", low=0, low_open=True), nargs="+",
                   help="target shape indices of the simulation dots")
    p.add_argument("--rs", type=number("--rs", low=0, low_open=True), nargs="+",
                   help="fig3 / fig5: rigidity ratios of the dots")
    p.add_argument("--json", action="store_true",
                   help="print the deviation of the dots from the mean field as JSON")


def run(args, argv):
    from ..plot import seed

    check_output(args.output, (".png", ".pdf", ".svg"), "the figure (-o)")
    seed._pyplot()  # fail now, not after the simulations, when matplotlib is missing
    kw = {}
    if args.p0:
        kw["p0s"] = args.p0
    if args.figure == "fig4":
        if args.mesh:
            from .inputs import read_input

            args.box, args.unit_area = None, False
            mesh = read_input(args)
        else:
            from ..generate import hexagonal

            mesh = hexagonal(args.nx or 4, args.ny or 4)
        data = seed.fig4_data(mesh, r=args.r, **kw)
        seed.fig4(data, args.output)
        dev = {"dev_relaxed": data["dev_relaxed"], "dev_affine": data["dev_affine"]}
    else:
        if args.rs:
            kw["rs"] = args.rs
        fn = seed.fig3_data if args.figure == "fig3" else seed.fig5_data
        data = fn(nx=args.nx or 2, ny=args.ny or 2, **kw)
        (seed.fig3 if args.figure == "fig3" else seed.fig5)(data, args.output)
        dev = {"max_rel_dev": data["max_rel_dev"]}
    if args.json:
        print_json({"figure": args.figure, "file": args.output, **dev})
    else:
        print(f"wrote {args.output}; largest relative deviation of the dots from the mean "
              f"field {max(dev.values()):.2e}")
    return EXIT_OK

"""``polymech meanfield --p0 P0 --r R``: the seed's mean-field moduli."""

from __future__ import annotations

import numpy as np

from .common import EXIT_OK, number, print_json


def add_parser(sub):
    mf = sub.add_parser("meanfield", help="the seed's mean-field moduli")
    mf.add_argument("--p0", type=number("--p0", magnitude=1e100), required=True)
    mf.add_argument("--r", type=number("--r", low=0, magnitude=1e100), required=True)
    mf.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _num(x):
    return None if x is None or (isinstance(x, float) and not np.isfinite(x)) else x


def run(args, argv):
    from ..meanfield import affine_shear_range, mean_field

    mf = mean_field(args.p0, args.r).point()
    out = {k: _num(mf[k]) for k in ("G", "K", "Y", "nu", "a", "p")}
    out["regime"] = mf["regime"]
    out["tension"] = _num(mf["tension"])
    aff = {k: _num(mf[f"{k}_aff"]) for k in ("G", "K", "Y", "nu")}
    if mf["regime"] == "compatible":
        aff = {"K": _num(mf["K_aff"])}
        lo, hi = affine_shear_range(args.p0, args.r)
        aff["G_range"] = [_num(lo), _num(hi)]
    if mf["regime"] == "collapsed":
        aff = {}
    out["affine"] = aff
    out["p0"], out["r"] = args.p0, args.r
    if args.json:
        print_json(out)
        return EXIT_OK

    def show(x):
        if isinstance(x, list):
            return "[" + ", ".join(show(v) for v in x) + "]"
        return "undefined" if x is None else f"{x:.10g}"

    if out["regime"] == "collapsed":
        print(f"regime    collapsed: no positive-area ground state at p0 = {args.p0:g}, "
              f"r = {args.r:g} (moduli undefined)")
        return EXIT_OK
    print(f"regime    {out['regime']}   p {show(out['p'])}   a {show(out['a'])}   "
          f"tension {show(out['tension'])}")
    print("relaxed   " + "   ".join(f"{k} {show(out[k])}" for k in ("G", "K", "Y", "nu")))
    print("affine    " + "   ".join(f"{k} {show(v)}" for k, v in aff.items()))
    return EXIT_OK

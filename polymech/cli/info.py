"""``polymech info FILE``: what a mesh or results file holds."""

from __future__ import annotations

import os

import numpy as np

from .common import EXIT_OK, fmt, print_json
from .inputs import add_input_arguments


def add_parser(sub):
    i = sub.add_parser("info", help="summarise a mesh or results file (cells, side counts, "
                                    "box, parameters, status, moduli)")
    i.add_argument("file", help="a mesh file or an HDF5 results / sweep file")
    add_input_arguments(i)
    i.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _num(x):
    if x is None:
        return None
    if isinstance(x, (np.integer, int)) and not isinstance(x, bool):
        return int(x)
    x = float(x)
    return x if np.isfinite(x) else None


def mesh_summary(mesh) -> dict:
    """Cells, vertices, edges, side-count histogram, box, areas and cell data of a mesh."""
    sides, counts = np.unique(np.diff(mesh.offsets), return_counts=True)
    A, P = mesh.cell_areas(), mesh.cell_perimeters()
    out = {"n_cells": int(mesh.n_cells), "n_vertices": int(mesh.n_vertices),
           "n_edges": int(mesh.topology.edges.n), "periodic": bool(mesh.periodic),
           "box": None if mesh.box is None else mesh.box.tolist(),
           "area": _num(mesh.area()),
           "sides": {str(int(s)): int(c) for s, c in zip(sides, counts)},
           "mean_cell_area": _num(A.mean()),
           "mean_shape_index": _num(np.mean(P / np.sqrt(A)))}
    cd = {}
    for k, v in mesh.cell_data.items():
        v = np.asarray(v)
        if v.dtype.kind in "biuf" and v.size:
            cd[k] = {"min": _num(v.min()), "mean": _num(v.mean()), "max": _num(v.max())}
    out["cell_data"] = cd
    return out


def result_summary(res) -> dict:
    """Mesh summary plus the parameters, state and moduli of a result."""
    from ..io.export import uniform_p0_r

    out = {"kind": "results", **mesh_summary(res.mesh)}
    p0, r = uniform_p0_r(res)
    out["p0"], out["r"] = _num(p0), _num(r)
    out["terms"] = [t.get("class") for t in getattr(res, "terms", [])]
    lt = None if res.model is None else res.model.term("tension")
    if lt is not None:
        lam = np.asarray(lt.Lambda)
        out["Lambda"] = {"min": _num(lam.min()), "mean": _num(lam.mean()),
                         "max": _num(lam.max())}
    out.update({"status": str(res.status), "message": res.message,
                "energy": _num(res.energy), "max_force": _num(res.max_force),
                "stress": None if res.stress is None else [_num(x) for x in res.stress],
                "n_zero_modes": _num(res.n_zero_modes),
                "n_negative_modes": _num(res.n_negative_modes),
                "n_t1": int(res.n_t1), "n_t2": int(res.n_t2), "solver": res.solver,
                "method": res.method, "fields": sorted(res.fields),
                "input_mesh": res.input_mesh is not None,
                "affine": res.affine.to_dict(), "relaxed": res.relaxed.to_dict()})
    attrs = getattr(res, "attrs", {}) or {}
    for k in ("created", "command", "polymech_version"):
        if k in attrs:
            out[k] = str(attrs[k])
    return out


def _print_mesh(s):
    sides = "  ".join(f"{k}:{v}" for k, v in s["sides"].items())
    print(f"cells     {s['n_cells']}   vertices {s['n_vertices']}   edges {s['n_edges']}")
    print(f"sides     {sides}")
    if s["periodic"]:
        b = s["box"]
        print(f"box       a1 = ({b[0][0]:.6g}, {b[0][1]:.6g})   a2 = ({b[1][0]:.6g}, "
              f"{b[1][1]:.6g})   area {fmt(s['area'])}")
    else:
        print(f"open patch   area {fmt(s['area'])}")
    print(f"cells     mean area {fmt(s['mean_cell_area'])}   mean shape index "
          f"{fmt(s['mean_shape_index'])}")
    for k, v in s["cell_data"].items():
        print(f"{k:<9} min {fmt(v['min'])}   mean {fmt(v['mean'])}   max {fmt(v['max'])}")


def _print_result(s):
    head = f"results   {s.get('command', '')}".rstrip()
    print(head)
    print(f"status    {s['status']}" + (f"  ({s['message']})" if s["message"] else ""))
    _print_mesh(s)
    if s["p0"] is not None:
        print(f"model     p0 {fmt(s['p0'])}   r {fmt(s['r'])}   terms "
              f"{', '.join(t for t in s['terms'] if t)}")
    elif s["terms"]:
        print(f"model     terms {', '.join(t for t in s['terms'] if t)}")
    if "Lambda" in s:
        lam = s["Lambda"]
        print(f"Lambda    min {fmt(lam['min'])}   mean {fmt(lam['mean'])}   max "
              f"{fmt(lam['max'])}   (per edge)")
    st = "n/a" if s["stress"] is None else " ".join(fmt(x, ".2e") for x in s["stress"])
    print(f"state     energy {fmt(s['energy'], '.12g')}   max force "
          f"{fmt(s['max_force'], '.2e')}   stress {st}")
    print(f"modes     zero {fmt(s['n_zero_modes'])}   negative {fmt(s['n_negative_modes'])}   "
          f"T1 {s['n_t1']}   T2 {s['n_t2']}")
    print(f"{'':10}{'G':>14}{'K':>14}{'Y':>14}{'nu':>14}{'G_xy':>14}")
    for name in ("affine", "relaxed"):
        m = s[name]
        print(f"{name:10}" + "".join(f" {fmt(m[k], '13.7g', 'undefined'):>13}"
                                     for k in ("G", "K", "Y", "nu", "G_xy")))
    print(f"fields    {', '.join(s['fields']) or 'none'}"
          + ("   (input mesh stored)" if s["input_mesh"] else ""))


def run(args, argv):
    from ..errors import PolymechError
    from ..io.results import is_results_file, read_points

    path = args.file
    if not os.path.exists(path):
        raise PolymechError(f"{path}: no such file")
    if os.path.splitext(path)[1].lower() in (".h5", ".hdf5") and is_results_file(path):
        pts = read_points(path)
        import h5py

        with h5py.File(path, "r") as f:
            sweep = "points" in f and "mesh" not in f
        if not sweep:
            s = result_summary(next(iter(pts.values())))
            if args.json:
                print_json(s)
            else:
                _print_result(s)
            return EXIT_OK
        rows = {k: result_summary(r) for k, r in pts.items()}
        if args.json:
            print_json({"kind": "sweep", "n_points": len(rows), "points": rows})
            return EXIT_OK
        print(f"sweep     {len(rows)} completed points")
        print(f"{'point':>6}{'cells':>7}{'p0':>9}{'r':>9}{'status':>15}{'G':>13}{'K':>13}")
        for k, s in rows.items():
            print(f"{k:>6}{s['n_cells']:>7}{fmt(s['p0'], '9.4g'):>9}{fmt(s['r'], '9.4g'):>9}"
                  f"{s['status']:>15}{fmt(s['relaxed']['G'], '13.6g'):>13}"
                  f"{fmt(s['relaxed']['K'], '13.6g'):>13}")
        return EXIT_OK
    from .inputs import read_input

    args.mesh = path
    s = {"kind": "mesh", **mesh_summary(read_input(args))}
    if args.json:
        print_json(s)
    else:
        print(f"mesh      {path}")
        _print_mesh(s)
    return EXIT_OK

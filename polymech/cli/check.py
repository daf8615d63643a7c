"""``polymech check MESH``: validate a mesh file and summarise it."""

from __future__ import annotations

import numpy as np

from .common import EXIT_OK, box_argument, print_json


def add_parser(sub):
    c = sub.add_parser("check", help="validate a mesh file")
    c.add_argument("mesh")
    box_argument(c)
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def read_input(args):
    """The mesh named on the command line, with ``--box`` when given."""
    from ..io import read_mesh

    box = None if getattr(args, "box", None) is None else np.asarray(args.box).reshape(2, 2)
    return read_mesh(args.mesh, box=box)


def run(args, argv):
    mesh = read_input(args)
    info = {"file": args.mesh, "valid": True, "n_cells": mesh.n_cells,
            "n_vertices": mesh.n_vertices, "n_edges": mesh.topology.edges.n,
            "periodic": mesh.periodic,
            "sides": {int(k): int(v) for k, v in zip(*np.unique(mesh.topology.sides,
                                                                return_counts=True))},
            "area": mesh.area(), "cell_data": sorted(mesh.cell_data)}
    if args.json:
        print_json(info)
    else:
        print(f"{args.mesh}: valid, {mesh.n_cells} cells, {mesh.n_vertices} vertices, "
              f"{'periodic' if mesh.periodic else 'open'}, area {mesh.area():.6g}")
    return EXIT_OK

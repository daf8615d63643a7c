"""``polymech check MESH``: validate a mesh file and summarise it."""

from __future__ import annotations

import numpy as np

from .common import EXIT_OK, print_json
from .inputs import add_input_arguments, input_notes, read_input


def add_parser(sub):
    c = sub.add_parser("check", help="validate a mesh file")
    c.add_argument("mesh")
    add_input_arguments(c)
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args, argv):
    mesh = read_input(args)
    info = {"file": args.mesh, "valid": True, "n_cells": mesh.n_cells,
            "n_vertices": mesh.n_vertices, "n_edges": mesh.topology.edges.n,
            "periodic": mesh.periodic,
            "sides": {int(k): int(v) for k, v in zip(*np.unique(mesh.topology.sides,
                                                                return_counts=True))},
            "area": mesh.area(), "cell_data": sorted(mesh.cell_data),
            "notes": input_notes(args)}
    if args.json:
        print_json(info)
    else:
        print(f"{args.mesh}: valid, {mesh.n_cells} cells, {mesh.n_vertices} vertices, "
              f"{'periodic' if mesh.periodic else 'open'}, area {mesh.area():.6g}")
        for note in info["notes"]:
            print(f"  {note}")
    return EXIT_OK

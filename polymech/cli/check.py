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


def _vertex_notes(mesh) -> list:
    """What the relaxation will do with the vertices that are not three-fold junctions."""
    from ..mesh.splits import higher_order_vertices

    topo = mesh.topology
    deg = topo.edge_degree
    out = []
    high = higher_order_vertices(mesh)
    if len(high):
        out.append(f"{len(high)} vertex(es) where four or more cells meet (up to "
                   f"{int(deg[high].max())} edges; on the boundary the outside counts as one): "
                   f"a relaxation splits each where a split lowers the energy "
                   f"(--keep-vertices keeps them)")
    inner = np.ones(mesh.n_vertices, dtype=bool)
    inner[topo.boundary_vertices] = False
    two = int(((deg == 2) & inner).sum())
    if two:
        out.append(f"{two} two-fold vertex(es) inside the tissue (points on the boundary of two "
                   f"cells, no junctions): a relaxation dissolves each where it slides onto a "
                   f"neighbour")
    return out


def run(args, argv):
    mesh = read_input(args)
    deg = mesh.topology.edge_degree
    info = {"file": args.mesh, "valid": True, "n_cells": mesh.n_cells,
            "n_vertices": mesh.n_vertices, "n_edges": mesh.topology.edges.n,
            "periodic": mesh.periodic,
            "sides": {int(k): int(v) for k, v in zip(*np.unique(mesh.topology.sides,
                                                                return_counts=True))},
            "vertex_edges": {int(k): int(v) for k, v in zip(*np.unique(deg,
                                                                       return_counts=True))},
            "area": mesh.area(), "cell_data": sorted(mesh.cell_data),
            "notes": input_notes(args) + _vertex_notes(mesh)}
    if args.json:
        print_json(info)
    else:
        print(f"{args.mesh}: valid, {mesh.n_cells} cells, {mesh.n_vertices} vertices, "
              f"{'periodic' if mesh.periodic else 'open'}, area {mesh.area():.6g}")
        for note in info["notes"]:
            print(f"  {note}")
    return EXIT_OK

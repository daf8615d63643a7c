"""Command-line options that say how to read an input mesh (shared by ``moduli``, ``check``
and the other verbs that take a MESH argument), and the reader that applies them."""

from __future__ import annotations

import numpy as np

from .common import box_argument


def add_input_arguments(p):
    """Options of how MESH is read (periodic box, units)."""
    box_argument(p)
    p.add_argument("--unit-area", action="store_true",
                   help="rescale the mesh to unit mean cell area first (e.g. label images, "
                        "which come in pixels)")


def read_input(args):
    """The mesh named by ``args.mesh``, read with the input options."""
    from ..io import read_mesh

    box = None if getattr(args, "box", None) is None else np.asarray(args.box).reshape(2, 2)
    mesh = read_mesh(args.mesh, box=box)
    if getattr(args, "unit_area", False):
        mesh = mesh.scaled(1.0 / np.sqrt(np.mean(mesh.cell_areas())))
    return mesh

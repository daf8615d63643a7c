"""Meshes the tests build by hand: a square lattice (every vertex four-fold)."""

import numpy as np

from polymech.mesh import PolygonMesh


def square_lattice(n, jitter=0.0, seed=0):
    """A periodic n × n lattice of unit squares, the vertices moved by ``jitter`` × a normal
    deviate (``seed``)."""
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float)
             for i in range(n) for j in range(n)]
    mesh = PolygonMesh.from_polygons(polys, box=np.array([[n, 0.0], [0.0, n]]))
    if jitter:
        rng = np.random.default_rng(seed)
        mesh = mesh.with_geometry(mesh.vertices + jitter * rng.standard_normal((mesh.n_vertices, 2)))
    return mesh

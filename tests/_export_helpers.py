"""Shared by the export / render / results tests: one T1-relaxed periodic Voronoi result with
per-edge tension (computed once per session), and small readers of VTK files."""

from __future__ import annotations

import functools

import numpy as np

import polymech as pm

N_CELLS = 400


@functools.lru_cache(maxsize=None)
def t1_result(cells=N_CELLS, seed=1):
    """(input mesh, result): a periodic Voronoi tissue of ``cells`` cells with random per-edge
    line tension, relaxed with T1 transitions (box too), and its Schur moduli."""
    mesh = pm.generate.voronoi(cells, seed=seed)
    rng = np.random.default_rng(seed)
    lam = rng.uniform(0.0, 0.05, mesh.topology.edges.n)
    model = pm.Model(mesh, [pm.AreaElasticity(1.0, 1.0), pm.PerimeterElasticity(1.0, 3.6),
                            pm.LineTension(lam)])
    res = pm.compute_moduli(model, mesh)
    return mesh, model, res


def polygon_areas(points, offsets, connectivity):
    """Shoelace areas of the polygons of a VTK grid, (N,)."""
    x = np.asarray(points)[np.asarray(connectivity)]
    nxt = np.arange(len(connectivity)) + 1
    nxt[offsets[1:] - 1] = offsets[:-1]
    cross = x[:, 0] * x[nxt, 1] - x[nxt, 0] * x[:, 1]
    return 0.5 * np.add.reduceat(cross, offsets[:-1])


def vtk_arrays(grid):
    """(points (P, 3), offsets, connectivity, point data, cell data, field data) of a VTK
    unstructured grid, as numpy arrays (string arrays as lists of str)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    def arrays(data):
        out = {}
        for i in range(data.GetNumberOfArrays()):
            a = data.GetAbstractArray(i)
            if a.IsA("vtkStringArray"):
                out[a.GetName()] = [a.GetValue(j) for j in range(a.GetNumberOfValues())]
            else:
                out[a.GetName()] = vtk_to_numpy(a)
        return out

    ca = grid.GetCells()
    return (vtk_to_numpy(grid.GetPoints().GetData()), vtk_to_numpy(ca.GetOffsetsArray()),
            vtk_to_numpy(ca.GetConnectivityArray()), arrays(grid.GetPointData()),
            arrays(grid.GetCellData()), arrays(grid.GetFieldData()))


def read_vtu(path):
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    r = vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    return r.GetOutput()


def read_vtkhdf(path, step=None):
    from vtkmodules.vtkIOHDF import vtkHDFReader

    r = vtkHDFReader()
    r.SetFileName(str(path))
    if step is None:
        r.Update()
        return r.GetOutput()
    r.UpdateInformation()
    r.UpdateTimeStep(step)
    return r.GetOutput()

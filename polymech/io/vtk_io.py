"""VTK files through VTK itself (``vtkmodules``, no pyvista on this path: it is imported in
0.02 s instead of 0.3 s): unstructured grids (.vtu XML, .vtk legacy) and poly data (.vtp) in,
unstructured grids out. VTK's own readers and writers keep cell order and field data.

VTK reports problems through its output window and logger; :class:`QuietVTK` collects them
instead of letting them reach stderr, so that a malformed file becomes one
:class:`~polymech.errors.MeshError` line.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import MeshError

VTK_TRIANGLE, VTK_QUAD, VTK_POLYGON = 5, 9, 7


class QuietVTK:
    """Context manager: VTK errors and warnings are collected in ``messages`` (a list of
    strings), not printed."""

    def __enter__(self):
        from vtkmodules.vtkCommonCore import vtkLogger, vtkOutputWindow, vtkStringOutputWindow

        self._prev_window = vtkOutputWindow.GetInstance()
        self._window = vtkStringOutputWindow()
        vtkOutputWindow.SetInstance(self._window)
        self._verb = vtkLogger.GetCurrentVerbosityCutoff()
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
        return self

    def __exit__(self, *exc):
        from vtkmodules.vtkCommonCore import vtkLogger, vtkOutputWindow

        text = self._window.GetOutput() or ""
        self.messages = [m.strip() for m in text.split("\n\n") if m.strip()]
        vtkOutputWindow.SetInstance(self._prev_window)
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_WARNING)
        return False

    def errors(self):
        """The error messages VTK reported inside the context."""
        return [m for m in getattr(self, "messages", []) if m.startswith("ERROR")]


def _sniff(path, ext):
    with open(path, "rb") as fh:
        head = fh.read(256).lstrip()
        fh.seek(max(0, os.path.getsize(path) - 64))
        tail = fh.read().rstrip()
    if ext == ".vtk":
        if not head.startswith(b"# vtk DataFile"):
            raise MeshError(f"{path}: not a readable VTK file (no '# vtk DataFile' header)")
    elif not (head.startswith(b"<?xml") or head.startswith(b"<VTKFile")):
        raise MeshError(f"{path}: not a readable VTK XML file (no XML header)")
    elif not tail.endswith(b"</VTKFile>"):
        raise MeshError(f"{path}: not a readable VTK XML file (truncated: no closing "
                        "</VTKFile>)")


def _arrays(data) -> dict:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    out = {}
    for i in range(data.GetNumberOfArrays()):
        arr = data.GetAbstractArray(i)
        name = arr.GetName() or f"array{i}"
        try:
            out[name] = vtk_to_numpy(arr)
        except Exception:  # string arrays and the like: not numbers, not ours
            continue
    return out


def _cell_types(grid):
    """Per-cell VTK type ids (VTK >= 9.6 returns them from GetCellTypes(), older versions
    from GetCellTypesArray())."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    try:
        arr = grid.GetCellTypes()
    except TypeError:  # VTK < 9.6: GetCellTypes(vtkCellTypes)
        arr = grid.GetCellTypesArray()
    return vtk_to_numpy(arr)


def read_vtk(path):
    """Points (P, 3), cells (offsets (C+1,), connectivity), cell data and field data of a VTK
    file (.vtu, .vtk, .vtp); raises :class:`MeshError` for anything VTK cannot read."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    ext = os.path.splitext(path)[1].lower()
    _sniff(path, ext)
    quiet = QuietVTK()
    with quiet:
        if ext == ".vtu":
            from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader as Reader
        elif ext == ".vtp":
            from vtkmodules.vtkIOXML import vtkXMLPolyDataReader as Reader
        else:
            from vtkmodules.vtkIOLegacy import vtkGenericDataObjectReader as Reader
        r = Reader()
        r.SetFileName(path)
        r.Update()
        grid = r.GetOutput() if ext != ".vtk" else r.GetOutput()
    errors = quiet.errors()
    if errors:
        first = [ln for ln in errors[0].splitlines() if ln.strip()][-1].strip()
        raise MeshError(f"{path}: not a readable VTK file (VTK: {first[:160]})")
    if grid is None or not hasattr(grid, "GetPoints") or grid.GetPoints() is None:
        if grid is not None and hasattr(grid, "GetNumberOfCells") and grid.GetNumberOfCells() == 0:
            raise MeshError(f"{path}: the file has no cells")
        raise MeshError(f"{path}: not a readable VTK mesh")
    pts = vtk_to_numpy(grid.GetPoints().GetData()).astype(float)
    if hasattr(grid, "GetCellTypesArray"):  # unstructured grid
        ca = grid.GetCells()
        types = _cell_types(grid) if grid.GetNumberOfCells() else np.zeros(0, dtype=int)
    else:  # poly data: its polygons
        ca = grid.GetPolys()
        types = np.full(ca.GetNumberOfCells(), VTK_POLYGON)
    if ca is None or len(types) == 0:
        raise MeshError(f"{path}: the file has no cells")
    off = vtk_to_numpy(ca.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(ca.GetConnectivityArray()).astype(np.int64)
    ok = np.isin(types, (VTK_POLYGON, VTK_TRIANGLE, VTK_QUAD))
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise MeshError(f"{path}: cell {i} has VTK type {int(types[i])}, not a polygon, "
                        "triangle or quad")
    n = len(types)
    cd = _arrays(grid.GetCellData())
    if ext == ".vtu":
        _check_declared_arrays(path, n, cd)
    fd = _arrays(grid.GetFieldData())
    return pts, (off, conn), cd, fd


def _check_declared_arrays(path, n_cells, cd):
    """Cell data arrays named in the XML header but not delivered by VTK were malformed (VTK
    drops an array of the wrong length silently)."""
    import re

    with open(path, "rb") as fh:
        head = fh.read(1 << 20).decode("latin-1")
    m = re.search(r"<CellData[^>]*>(.*?)</CellData>", head, re.S)
    if not m:
        return
    for tag, body in re.findall(r"(<DataArray[^>]*>)(.*?)</DataArray>", m.group(1), re.S):
        name = re.search(r'Name="([^"]+)"', tag)
        name = name.group(1) if name else "?"
        ncomp = re.search(r'NumberOfComponents="(\d+)"', tag)
        ncomp = int(ncomp.group(1)) if ncomp else 1
        ntup = re.search(r'NumberOfTuples="(\d+)"', tag)
        if ntup:
            k = int(ntup.group(1))
        elif 'format="ascii"' in tag:
            k = len(body.split()) // max(ncomp, 1)
        else:
            k = n_cells
        if name not in cd or k != n_cells:
            raise MeshError(f"{path}: cell data '{name}' has {k} values for {n_cells} "
                            "cells (one per cell expected)")


def _vtk_array(name, values):
    from vtkmodules.util.numpy_support import numpy_to_vtk

    a = np.ascontiguousarray(values)
    if a.dtype == bool:
        a = a.astype(np.uint8)
    if a.dtype.kind in "US":
        from vtkmodules.vtkCommonCore import vtkStringArray

        s = vtkStringArray()
        s.SetName(name)
        for x in np.atleast_1d(a):
            s.InsertNextValue(str(x))
        return s
    arr = numpy_to_vtk(a.reshape(len(a), -1) if a.ndim > 1 else a, deep=True)
    arr.SetName(name)
    return arr


def unstructured_grid(points, offsets, connectivity, cell_data=None, point_data=None,
                      field_data=None):
    """A ``vtkUnstructuredGrid`` of polygons.

    Parameters
    ----------
    points : array (P, 2) or (P, 3)
    offsets : int array (C+1,)
    connectivity : int array (nnz,)
    cell_data, point_data : mapping name → array (C, ...) / (P, ...)
    field_data : mapping name → array (any shape, flattened to (n, m) rows) or str
    """
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkUnstructuredGrid

    P = np.asarray(points, dtype=float)
    if P.shape[1] == 2:
        P = np.column_stack([P, np.zeros(len(P))])
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(P), deep=True))
    ca = vtkCellArray()
    ca.SetData(numpy_to_vtkIdTypeArray(np.asarray(offsets, dtype=np.int64), deep=True),
               numpy_to_vtkIdTypeArray(np.asarray(connectivity, dtype=np.int64), deep=True))
    g = vtkUnstructuredGrid()
    g.SetPoints(pts)
    g.SetCells(VTK_POLYGON, ca)
    for k, v in (cell_data or {}).items():
        g.GetCellData().AddArray(_vtk_array(k, np.asarray(v)))
    for k, v in (point_data or {}).items():
        g.GetPointData().AddArray(_vtk_array(k, np.asarray(v)))
    for k, v in (field_data or {}).items():
        v = np.asarray(v)
        if v.dtype.kind not in "US" and v.ndim != 1:
            v = v.reshape(len(v) if v.ndim > 0 else 1, -1) if v.ndim > 1 else v.reshape(1)
        elif v.ndim == 0:
            v = v.reshape(1)
        g.GetFieldData().AddArray(_vtk_array(k, v))
    return g


def write_vtk_grid(grid, path):
    """Write a VTK data set to .vtu (XML, binary, zlib) or .vtk (legacy, binary)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    quiet = QuietVTK()
    with quiet:
        if ext == ".vtu":
            from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter

            w = vtkXMLUnstructuredGridWriter()
            w.SetDataModeToAppended()
            w.SetCompressorTypeToZLib()
        else:
            from vtkmodules.vtkIOLegacy import vtkUnstructuredGridWriter

            w = vtkUnstructuredGridWriter()
            w.SetFileTypeToBinary()
        w.SetFileName(path)
        w.SetInputData(grid)
        ok = w.Write()
    if not ok or quiet.errors():
        msg = quiet.errors()[0].splitlines()[-1] if quiet.errors() else "write failed"
        raise OSError(f"VTK could not write {path}: {msg}")
    return path

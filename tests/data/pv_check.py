"""Run by ``pvpython`` (ParaView) from tests/test_export.py: open each file given, apply a
Glyph on ``u_xy`` and a Warp By Vector on ``u_xy``, print one ``PVCHECK {json}`` line per file.

    pvpython tests/data/pv_check.py OUT.vtu OUT.vtkhdf OUT.pvd
"""

import json
import sys

from paraview import servermanager
from paraview.simple import Glyph, OpenDataFile, VTKHDFReader, WarpByVector


def first_block(d):
    while d is not None and d.IsA("vtkMultiBlockDataSet"):
        d = d.GetBlock(0)
    return d


for path in sys.argv[1:]:
    # ParaView 5.11 knows VTKHDF files by the suffix .hdf; name its reader for .vtkhdf
    src = VTKHDFReader(FileName=[path]) if path.endswith(".vtkhdf") else OpenDataFile(path)
    src.UpdatePipeline()
    d = first_block(servermanager.Fetch(src))
    pd, fd = d.GetPointData(), d.GetFieldData()
    glyph = Glyph(Input=src, GlyphType="Arrow")
    glyph.OrientationArray = ["POINTS", "u_xy"]
    glyph.ScaleArray = ["POINTS", "u_xy"]
    glyph.UpdatePipeline()
    g = first_block(servermanager.Fetch(glyph))
    warp = WarpByVector(Input=src)
    warp.Vectors = ["POINTS", "u_xy"]
    warp.ScaleFactor = 0.1
    warp.UpdatePipeline()
    w = first_block(servermanager.Fetch(warp))
    moved = max(abs(w.GetPoint(i)[k] - d.GetPoint(i)[k])
                for i in range(d.GetNumberOfPoints()) for k in (0, 1))
    sa = fd.GetArray("status")  # UTF-8 bytes
    status = bytes(int(sa.GetValue(i)) for i in range(sa.GetNumberOfValues())).decode()
    rec = {"file": path, "version": servermanager.vtkSMProxyManager.GetParaViewSourceVersion(),
           "cells": d.GetNumberOfCells(), "points": d.GetNumberOfPoints(),
           "point_arrays": pd.GetNumberOfArrays(),
           "cell_arrays": d.GetCellData().GetNumberOfArrays(),
           "field_arrays": fd.GetNumberOfArrays(),
           "u_xy_components": pd.GetArray("u_xy").GetNumberOfComponents(),
           "glyph_points": g.GetNumberOfPoints(), "warped_points": w.GetNumberOfPoints(),
           "warp_moved": moved, "status": status,
           "G": fd.GetArray("G").GetValue(0)}
    print("PVCHECK " + json.dumps(rec))

"""Regenerate the malformed-mesh corpus in tests/data/bad/ (python tests/data/make_bad.py).

Every file is broken in one way; ``manifest.json`` maps it to a phrase the one-line error of
``polymech check FILE`` must contain. VTU files are written by hand (ASCII XML) so that any
defect can be expressed, including ones VTK's own writer would refuse.
"""

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent / "bad"

SQUARES_V = [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]]
SQUARES_C = [[0, 1, 4, 3], [1, 2, 5, 4]]


def vtu(points, cells, types=None, cell_data=None, field_data=None, z=None):
    pts = np.asarray(points, dtype=float)
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts)) if z is None else z])
    conn = [v for c in cells for v in c]
    offs = np.cumsum([len(c) for c in cells]).tolist()
    types = types or [7] * len(cells)
    out = ['<?xml version="1.0"?>',
           '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">',
           "<UnstructuredGrid>"]
    if field_data:
        out.append("<FieldData>")
        for name, arr in field_data.items():
            a = np.atleast_2d(np.asarray(arr))
            kind = "Int64" if a.dtype.kind in "iu" else "Float64"
            out.append(f'<DataArray type="{kind}" Name="{name}" NumberOfTuples="{a.shape[0]}" '
                       f'NumberOfComponents="{a.shape[1]}" format="ascii">'
                       f'{" ".join(map(str, a.ravel().tolist()))}</DataArray>')
        out.append("</FieldData>")
    out.append(f'<Piece NumberOfPoints="{len(pts)}" NumberOfCells="{len(cells)}">')
    out.append('<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">'
               f'{" ".join(repr(float(x)) for x in pts.ravel())}</DataArray></Points>')
    out.append("<Cells>")
    out.append(f'<DataArray type="Int64" Name="connectivity" format="ascii">'
               f'{" ".join(map(str, conn))}</DataArray>')
    out.append(f'<DataArray type="Int64" Name="offsets" format="ascii">'
               f'{" ".join(map(str, offs))}</DataArray>')
    out.append(f'<DataArray type="UInt8" Name="types" format="ascii">'
               f'{" ".join(map(str, types))}</DataArray>')
    out.append("</Cells>")
    if cell_data:
        out.append("<CellData>")
        for name, arr in cell_data.items():
            out.append(f'<DataArray type="Float64" Name="{name}" format="ascii">'
                       f'{" ".join(repr(float(x)) for x in arr)}</DataArray>')
        out.append("</CellData>")
    out += ["</Piece>", "</UnstructuredGrid>", "</VTKFile>"]
    return "\n".join(out) + "\n"


def hexagon_box():
    """The 2-cell periodic hexagonal lattice (vertices, cells, box)."""
    import polymech as pm

    m = pm.generate.hexagonal(4, 2)
    return m.vertices, [m.cell(c).tolist() for c in range(m.n_cells)], m.box, m.images


def main():
    HERE.mkdir(parents=True, exist_ok=True)
    for f in HERE.iterdir():
        f.unlink()
    man = {}

    def put(name, text, expect, binary=False):
        p = HERE / name
        (p.write_bytes if binary else p.write_text)(text)
        man[name] = expect

    good = vtu(SQUARES_V, SQUARES_C)
    put("empty.vtu", "", "empty")
    put("truncated.vtu", good[: len(good) // 2], "not a readable")
    put("garbage.vtu", "this is not a mesh\n", "not a readable")
    put("garbage.vtk", "hello\nworld\n", "not a readable")
    put("binary_noise.vtu", bytes(range(256)) * 4, "not a readable", binary=True)
    put("no_cells.vtu", vtu(SQUARES_V, []), "no cells")
    v = [list(p) for p in SQUARES_V]
    v[4] = [float("nan"), 1.0]
    put("nan_coordinate.vtu", vtu(v, SQUARES_C), "NaN")
    v = [list(p) for p in SQUARES_V]
    v[2] = [float("inf"), 0.0]
    put("inf_coordinate.vtu", vtu(v, SQUARES_C), "NaN or inf")
    put("two_corner_cell.vtu", vtu(SQUARES_V, [[0, 1], [1, 2, 5, 4]]), "fewer than 3")
    put("repeated_corner.vtu", vtu(SQUARES_V, [[0, 1, 4, 4, 3], [1, 2, 5, 4]]), "repeats")
    put("zero_area.vtu", vtu([[0, 0], [1, 0], [2, 0]], [[0, 1, 2]]), "zero area")
    put("clockwise_cell.vtu", vtu(SQUARES_V, [[0, 1, 4, 3], [1, 4, 5, 2]]), "negative")
    put("self_intersecting.vtu", vtu([[0, 0], [1, 1], [1, 0], [0, 1]], [[0, 1, 2, 3]]),
        "self-intersecting|area")
    put("edge_three_cells.vtu", vtu([[0, 0], [1, 0], [0.5, 1], [0.5, -1], [0.5, 2]],
                                    [[0, 1, 2], [1, 0, 3], [0, 1, 4]]),
        "same direction|more than two")
    put("dangling_vertex.vtu", vtu(SQUARES_V + [[5, 5]], SQUARES_C), "dangling")
    put("duplicate_vertex.vtu", vtu(SQUARES_V + [[1, 1]], [[0, 1, 4, 3], [1, 2, 5, 6]]),
        "coincide|duplicate")
    put("non_planar.vtu", vtu(SQUARES_V, SQUARES_C, z=[0, 0, 0, 0, 0.5, 0]), "planar")
    put("index_out_of_range.vtu", vtu(SQUARES_V, [[0, 1, 4, 3], [1, 2, 9, 4]]),
        "does not exist|not a readable")
    put("tetra_cell.vtu", vtu([[0, 0], [1, 0], [0, 1], [1, 1]], [[0, 1, 2, 3]], types=[10]),
        "not a polygon")
    put("line_cells.vtu", vtu(SQUARES_V, [[0, 1], [1, 2]], types=[3, 3]), "not a polygon")
    put("not_tiling_box.vtu", vtu(SQUARES_V, SQUARES_C, field_data={"box": [[3, 0], [0, 3]]}),
        "tile")
    put("box_left_handed.vtu", vtu(SQUARES_V, SQUARES_C, field_data={"box": [[0, 1], [2, 0]]}),
        "determinant")
    put("box_degenerate.vtu", vtu(SQUARES_V, SQUARES_C, field_data={"box": [[1, 0], [2, 0]]}),
        "determinant")
    put("box_wrong_size.vtu", vtu(SQUARES_V, SQUARES_C, field_data={"box": [[1, 0, 0]]}),
        "4 entries")
    put("cell_data_wrong_length.vtu", vtu(SQUARES_V, SQUARES_C, cell_data={"K": [1, 2, 3]}),
        "cell data|not a readable")
    put("negative_K.vtu", vtu(SQUARES_V, SQUARES_C, cell_data={"K": [1.0, -2.0]}), "'K' must be >= 0")
    put("negative_Gamma.vtu", vtu(SQUARES_V, SQUARES_C, cell_data={"Gamma": [-0.1, 1.0]}),
        "'Gamma' must be >= 0")
    import pyvista as pv

    grid = pv.UnstructuredGrid(np.array([4, 0, 1, 4, 3, 4, 1, 2, 5, 4]), np.array([7, 7]),
                               np.column_stack([np.asarray(SQUARES_V, float), np.zeros(6)]))
    grid.cell_data["P0"] = np.array([3.0, np.nan])
    grid.save(HERE / "nan_P0.vtu")
    man["nan_P0.vtu"] = "not finite"
    hv, hc, hb, _ = hexagon_box()
    put("periodic_missing_cell.vtu", vtu(hv, hc[:1], field_data={"box": hb}), "tile|dangling")
    put("periodic_wraps.vtu", vtu(hv, hc, field_data={"box": np.asarray(hb) * 0.4}),
        "wraps around|tile|self-intersecting|area|coincide")
    put("empty.ply", "", "empty")
    put("garbage.ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
        "not a readable")
    put("garbage.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n", "not a readable|does not exist")
    put("no_faces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no polygon cells|not a readable")
    put("unknown_suffix.xyz", "0 0 0\n", "not a readable")
    put("empty.h5", "", "empty")
    put("not_hdf5.h5", "plain text, not HDF5\n", "not a readable HDF5")
    import h5py

    with h5py.File(HERE / "not_results.h5", "w") as f:
        f["x"] = 1
    man["not_results.h5"] = "not a polymech results file"
    (HERE / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")
    print(f"{len(man)} files in {HERE}")


if __name__ == "__main__":
    main()

"""VTK export: a T1-relaxed periodic Voronoi result with per-edge tension, exported to .vtu,
.vtkhdf and .pvd, read back by VTK (and meshio, and ParaView's pvpython when installed); every
array equals the results file's; unwrapped cells are whole; the cell stress adds up to the
tissue stress; bad input is refused with one line."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import polymech as pm
from polymech.cli import main
from polymech.errors import PolymechError
from polymech.io.cell_fields import cell_fields, cell_stress, edge_tensions
from polymech.io.export import MODE_KEYS, decode_text, export_series, export_vtk, grid_arrays

from _export_helpers import polygon_areas, read_vtkhdf, read_vtu, t1_result, vtk_arrays

EXE = [sys.executable, "-m", "polymech.cli"]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """The T1 result, its results file and its reloaded result."""
    mesh, model, res = t1_result()
    assert res.ok and res.n_t1 > 0 and res.mesh.n_cells >= 400
    assert res.model.term("tension").Lambda.shape == (res.mesh.topology.edges.n,)
    folder = tmp_path_factory.mktemp("export")
    path = folder / "r.h5"
    pm.write_results(path, res, input_mesh=mesh)
    return folder, path, res, pm.read_results(path)


def _check_state(arrs, back, tiles=1):
    """Every exported array equals the results file's."""
    pts, off, conn, pd, cd, fd = arrs
    mesh = back.mesh
    C = mesh.n_cells
    assert len(off) - 1 == C * tiles
    vid, cid = pd["vertex_id"], cd["cell_id"]
    # point data: the stored fields at each point's vertex, as 3-vectors with z = 0
    for k in MODE_KEYS:
        u = pd[f"u_{k}"]
        assert u.shape == (len(pts), 3)
        np.testing.assert_array_equal(u[:, :2], back.fields[k][vid])
        np.testing.assert_array_equal(u[:, 2], 0.0)
    # points sit at their vertex plus a lattice vector
    s = np.linalg.solve(mesh.box.T, (pts[:, :2] - mesh.vertices[vid]).T).T
    np.testing.assert_allclose(s, np.round(s), atol=1e-9)
    # cell data: parameters and geometry of each cell
    for k in ("K", "A0", "Gamma", "P0"):
        np.testing.assert_array_equal(cd[k], back.parameters[k][cid])
    A = mesh.cell_areas()
    np.testing.assert_array_equal(cd["area"], A[cid])
    np.testing.assert_array_equal(cd["perimeter"], mesh.cell_perimeters()[cid])
    np.testing.assert_array_equal(cd["n_sides"], np.diff(mesh.offsets)[cid])
    cf = cell_fields(back.model, mesh)
    for k in ("pressure", "tension", "shape_index", "energy"):
        np.testing.assert_array_equal(cd[k], cf[k][cid])
    st = cd["stress"]
    assert st.shape == (C * tiles, 9)
    np.testing.assert_array_equal(st[:, [0, 4, 1]], cf["stress"][cid])
    np.testing.assert_array_equal(st[:, 3], st[:, 1])
    np.testing.assert_array_equal(st[:, [2, 5, 6, 7, 8]], 0.0)
    # unwrapped cells: whole, their areas the results' areas, summing to the box area(s)
    areas = polygon_areas(pts[:, :2], off, conn)
    np.testing.assert_allclose(areas, A[cid], rtol=1e-11, atol=1e-13)
    assert areas.sum() == pytest.approx(tiles * abs(np.linalg.det(mesh.box)), rel=1e-12)
    x = pts[conn]
    span = np.maximum.reduceat(x[:, :2], off[:-1]) - np.minimum.reduceat(x[:, :2], off[:-1])
    diam = np.sqrt(A.mean())
    assert span.max() < 3.0 * diam, span.max() / diam
    # field data
    np.testing.assert_array_equal(np.asarray(fd["C_relaxed"]).reshape(3, 3), back.relaxed.C)
    np.testing.assert_array_equal(np.asarray(fd["C_affine"]).reshape(3, 3), back.affine.C)
    np.testing.assert_array_equal(np.asarray(fd["box"]).reshape(2, 2), mesh.box)
    for k in ("G", "K", "Y", "nu"):
        assert float(np.ravel(fd[k])[0]) == getattr(back.relaxed, k)
        assert float(np.ravel(fd[f"{k}_affine"])[0]) == getattr(back.affine, k)
    assert float(np.ravel(fd["p0"])[0]) == 3.6 and float(np.ravel(fd["r"])[0]) == 1.0
    assert decode_text(fd["status"]) == "ok" and int(np.ravel(fd["status_code"])[0]) == 0


@pytest.mark.parametrize("ext", ["vtu", "vtkhdf", "pvd"])
def test_each_format_reads_back_equal(stored, ext):
    folder, path, res, back = stored
    out = folder / f"state.{ext}"
    files = pm.export_vtk(path, out)
    if ext == "vtu":
        grid = read_vtu(out)
    elif ext == "vtkhdf":
        grid = read_vtkhdf(out)
    else:  # one step per non-affine mode, each with u = that mode
        assert len(files) == 1 + len(MODE_KEYS)
        text = out.read_text()
        assert text.count("<DataSet") == len(MODE_KEYS) and 'file="state/state_0.vtu"' in text
        for k, name in enumerate(MODE_KEYS):
            pts, off, conn, pd, cd, fd = vtk_arrays(read_vtu(folder / "state" / f"state_{k}.vtu"))
            np.testing.assert_array_equal(pd["u"][:, :2], back.fields[name][pd["vertex_id"]])
            assert decode_text(fd["mode"]) == name
        grid = read_vtu(folder / "state" / "state_0.vtu")
    arrs = vtk_arrays(grid)
    _check_state(arrs, back)
    # the displacement from the input mesh: points minus it are the input vertices' images
    pts, pd = arrs[0], arrs[3]
    X0 = pts[:, :2] - pd["displacement"][:, :2]
    m0 = back.input_mesh
    s = np.linalg.solve(m0.box.T, (X0 - m0.vertices[pd["vertex_id"]]).T).T
    np.testing.assert_allclose(s, np.round(s), atol=1e-9)
    assert np.linalg.norm(pd["displacement"], axis=1).max() > 0.1


def test_result_object_and_file_export_the_same(stored):
    folder, path, res, back = stored
    a = grid_arrays(res)
    b = grid_arrays(back)
    for kind in ("point_data", "cell_data"):
        da, db = getattr(a, kind), getattr(b, kind)
        assert set(da) - {"displacement"} == set(db) - {"displacement"}
        for k in da:
            if k in db:
                np.testing.assert_array_equal(da[k], db[k])


def test_meshio_reads_the_vtu(stored):
    import meshio

    folder, path, res, back = stored
    export_vtk(back, folder / "m.vtu")
    m = meshio.read(folder / "m.vtu")
    assert decode_text(m.field_data["status"]) == "ok"
    np.testing.assert_array_equal(m.field_data["C_relaxed"], back.relaxed.C)
    n = sum(len(b.data) for b in m.cells)
    assert n == back.mesh.n_cells
    cid = np.concatenate(m.cell_data["cell_id"])
    np.testing.assert_array_equal(np.concatenate(m.cell_data["K"]), back.parameters["K"][cid])
    vid = m.point_data["vertex_id"]
    np.testing.assert_array_equal(m.point_data["u_xy"][:, :2], back.fields["xy"][vid])


def test_tiled_export(stored):
    folder, path, res, back = stored
    export_vtk(path, folder / "tiled.vtu", tile=(2, 3))
    arrs = vtk_arrays(read_vtu(folder / "tiled.vtu"))
    _check_state(arrs, back, tiles=6)
    cd = arrs[4]
    np.testing.assert_array_equal(np.bincount(cd["tile"]), np.full(6, back.mesh.n_cells))


def test_temporal_vtkhdf_of_the_modes(stored):
    folder, path, res, back = stored
    out = folder / "modes.vtkhdf"
    export_vtk(path, out, series="modes")
    from vtkmodules.vtkIOHDF import vtkHDFReader

    r = vtkHDFReader()
    r.SetFileName(str(out))
    r.UpdateInformation()
    assert r.GetNumberOfSteps() == len(MODE_KEYS)
    for k, name in enumerate(MODE_KEYS):
        pts, off, conn, pd, cd, fd = vtk_arrays(read_vtkhdf(out, step=k))
        assert len(off) - 1 == back.mesh.n_cells
        np.testing.assert_array_equal(pd["u"][:, :2], back.fields[name][pd["vertex_id"]])


def test_series_of_states(stored, tmp_path):
    """export_series: any list of results as .pvd / temporal .vtkhdf (meshes may differ)."""
    folder, path, res, back = stored
    small = pm.generate.hexagonal(2, 2)
    other = pm.compute_moduli(pm.Model.vertex_model(small, 3.0, 0.1), small)
    export_series([back, other], tmp_path / "s.pvd", times=[0.0, 0.5])
    assert 'timestep="0.5"' in (tmp_path / "s.pvd").read_text()
    export_series([back, other], tmp_path / "s.vtkhdf")
    for k, C in enumerate((back.mesh.n_cells, other.mesh.n_cells)):
        arrs = vtk_arrays(read_vtkhdf(tmp_path / "s.vtkhdf", step=k))
        assert len(arrs[1]) - 1 == C


def test_cell_stress_adds_up_to_the_tissue_stress(stored):
    folder, path, res, back = stored
    mesh, model = back.mesh, back.model
    sig, E = cell_stress(model, mesh)
    A = mesh.cell_areas()
    total = (A[:, None] * sig).sum(axis=0)
    scale = np.abs(A[:, None] * sig).sum()
    assert scale > 1.0  # the cells are stressed though the relaxed tissue is not
    np.testing.assert_allclose(total, mesh.area() * back.stress, atol=1e-12 * scale)
    assert E.sum() == pytest.approx(back.energy, rel=1e-12)
    # a stressed state (box sheared and compressed, no relaxation): Σ A_c σ_c = ∂E/∂e
    F = np.array([[0.97, 0.08], [0.0, 1.02]])
    m2 = mesh.with_geometry(mesh.vertices @ F.T, mesh.box @ F.T)
    ev = model.evaluate(m2, order=1, mixed=True)
    sig2, _ = cell_stress(model, m2)
    tot2 = (m2.cell_areas()[:, None] * sig2).sum(axis=0)
    assert np.abs(ev.dE_de).max() > 1.0
    np.testing.assert_allclose(tot2, ev.dE_de, rtol=1e-12, atol=1e-12 * np.abs(ev.dE_de).max())


def test_cell_stress_is_the_vertex_model_virial(stored):
    """σ_c = −Π_c I + (T_c/A_c) Σ l⊗l/L + Σ_edges Λ_e l⊗l/(2 A_c L): checked on the trace."""
    folder, path, res, back = stored
    mesh, model = back.mesh, back.model
    cf = cell_fields(model, mesh)
    lam = model.term("tension").Lambda
    L = mesh.edge_lengths()
    ec = mesh.topology.edges.cells
    C = mesh.n_cells
    lamL = np.bincount(ec[:, 0], lam * L, minlength=C) + np.bincount(ec[:, 1], lam * L,
                                                                       minlength=C)
    trace = cf["stress"][:, 0] + cf["stress"][:, 1]
    pred = (-2 * cf["pressure"] + cf["tension"] * cf["perimeter"] / cf["area"]
            + lamL / (2 * cf["area"]))
    np.testing.assert_allclose(trace, pred, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(cf["pressure"], -(cf["area"] - 1.0), rtol=1e-15)
    np.testing.assert_allclose(cf["tension"], cf["perimeter"] - 3.6, rtol=1e-15)
    # an edge's tension: its two cells' perimeter tensions plus its own Λ
    T = edge_tensions(model, mesh)
    np.testing.assert_allclose(T, cf["tension"][ec[:, 0]] + cf["tension"][ec[:, 1]] + lam)


def test_open_patch_stress_identity():
    """Open patch: boundary edges give their whole energy to their one cell."""
    m = pm.generate.voronoi(30, seed=4)
    patch = pm.PolygonMesh.from_polygons([m.corner_positions()[m.offsets[c]:m.offsets[c + 1]]
                                          for c in range(10)])
    rng = np.random.default_rng(2)
    model = pm.Model(patch, [pm.AreaElasticity(1, 1), pm.PerimeterElasticity(0.5, 3.0),
                             pm.LineTension(rng.uniform(0, 0.2, patch.topology.edges.n))])
    ev = model.evaluate(patch, order=1, mixed=True)
    sig, E = cell_stress(model, patch)
    tot = (patch.cell_areas()[:, None] * sig).sum(axis=0)
    np.testing.assert_allclose(tot, ev.dE_de, rtol=1e-12, atol=1e-13)
    assert E.sum() == pytest.approx(ev.energy, rel=1e-13)


@pytest.mark.skipif(shutil.which("pvpython") is None,
                    reason="ParaView's pvpython is not installed (Debian: apt-get install "
                           "paraview python3-paraview); the files were read back by VTK only")
def test_paraview_opens_glyphs_and_warps(stored):
    folder, path, res, back = stored
    files = [folder / "pv.vtu", folder / "pv.vtkhdf", folder / "pv.pvd"]
    for f in files:
        export_vtk(path, f)
    script = Path(__file__).parent / "data" / "pv_check.py"
    p = subprocess.run(["pvpython", str(script)] + [str(f) for f in files],
                       capture_output=True, text=True, timeout=180)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("PVCHECK")]
    print("\n".join(lines))  # shown with -s: what ParaView saw
    assert p.returncode == 0, p.stderr[-2000:]
    assert len(lines) == 3
    n_points = len(grid_arrays(back).points)
    for ln in lines:
        rec = json.loads(ln.split(" ", 1)[1])
        assert rec["cells"] == back.mesh.n_cells
        assert rec["points"] == n_points
        assert rec["u_xy_components"] == 3
        assert rec["glyph_points"] > 0
        assert rec["warped_points"] == n_points
        assert rec["warp_moved"] > 0
        assert rec["status"] == "ok"
        assert abs(rec["G"] - back.relaxed.G) <= 1e-15 * abs(back.relaxed.G)


# ---------------------------------------------------------------------- command line
def _cli(args, cwd):
    return subprocess.run(EXE + args, cwd=cwd, capture_output=True, text=True, timeout=300)


def test_cli_export_and_info(stored, capsys):
    folder, path, res, back = stored
    assert main(["export", str(path), "-o", str(folder / "cli.vtu"), "--tile", "2", "2",
                 "--fields", "u_xy", "area", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["files"] == [str(folder / "cli.vtu")]
    pts, off, conn, pd, cd, fd = vtk_arrays(read_vtu(folder / "cli.vtu"))
    assert set(pd) == {"u_xy", "vertex_id"} and set(cd) == {"area", "cell_id", "tile"}
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "results" and info["status"] == "ok"
    assert info["n_cells"] == back.mesh.n_cells and info["n_t1"] == back.n_t1
    assert sum(info["sides"].values()) == back.mesh.n_cells
    assert info["relaxed"]["G"] == back.relaxed.G and info["p0"] == 3.6
    assert info["input_mesh"] is True and info["Lambda"]["max"] <= 0.05
    pm.write_mesh(back.input_mesh, folder / "in.vtu")
    assert main(["info", str(folder / "in.vtu"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "mesh" and info["n_cells"] == 400 and info["periodic"]
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "status    ok" in text and "relaxed" in text and "sides" in text


def test_cli_bad_input_exit_2_one_line(stored, tmp_path, capsys, monkeypatch):
    folder, path, res, back = stored
    pm.write_mesh(back.input_mesh, tmp_path / "mesh.vtu")
    data = path.read_bytes()
    (tmp_path / "trunc.h5").write_bytes(data[: len(data) // 2])
    (tmp_path / "garbage.h5").write_bytes(b"not hdf5 at all")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    unwritable = "/proc/polymech-test.vtu" if os.geteuid() == 0 else str(ro / "x.vtu")
    cases = [
        (["export", "mesh.vtu", "-o", "x.vtu"], "not a results file"),
        (["export", "trunc.h5", "-o", "x.vtu"], "trunc.h5"),
        (["export", "garbage.h5", "-o", "x.vtu"], "not a readable HDF5"),
        (["export", str(path), "-o", "x.vtu", "--fields", "u_nope"], "unknown field 'u_nope'"),
        (["export", str(path), "-o", unwritable], unwritable),
        (["export", str(path), "-o", "x.txt"], "must end in"),
        (["export", str(path), "-o", "nofolder/x.vtu"], "does not exist"),
        (["render", str(path), "-o", "x.png", "--cells", "bogus"], "unknown cell field"),
        (["render", str(path), "-o", "x.png", "--arrows", "area"], "unknown displacement"),
        (["render", "mesh.vtu", "-o", "x.png"], "not a results file"),
        (["info", "nothere.h5"], "no such file"),
    ]
    monkeypatch.chdir(tmp_path)
    try:
        for i, (args, msg) in enumerate(cases):
            if i < 2:  # as a user meets it: a process, its exit status and stderr
                p = _cli(args, tmp_path)
                code, err = p.returncode, p.stderr
            else:
                code = main(args)
                err = capsys.readouterr().err
            assert code == 2, (args, err)
            lines = err.strip().splitlines()
            assert len(lines) == 1, (args, err)
            assert msg in lines[0] and "Traceback" not in err, (args, lines)
    finally:
        os.chmod(ro, 0o700)
    assert not (tmp_path / "x.vtu").exists() and not (tmp_path / "x.png").exists()


def test_api_refuses_unknown_field_and_open_tile():
    m = pm.generate.hexagonal(2, 2)
    res = pm.compute_moduli(pm.Model.vertex_model(m, 3.0, 0.1), m)
    with pytest.raises(PolymechError, match="unknown field 'nope'"):
        grid_arrays(res, fields=["nope"])
    with pytest.raises(PolymechError, match="tile counts"):
        grid_arrays(res, tile=(0, 1))

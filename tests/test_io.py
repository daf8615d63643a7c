import numpy as np
import pytest

import polymech as pm
from polymech.errors import MeshError, PolymechError


@pytest.mark.parametrize("make", [
    lambda: pm.generate.voronoi(40, seed=5),
    lambda: pm.generate.tilted(4, 4, 0.3),
    lambda: pm.generate.hexagonal(2, 1),  # vertices shared with their own images
])
def test_vtu_round_trip_keeps_box_images_and_parameters(tmp_path, make):
    m = make()
    rng = np.random.default_rng(0)
    m = m.with_cell_data(K=rng.uniform(1, 2, m.n_cells), P0=rng.uniform(3, 4, m.n_cells))
    path = tmp_path / "m.vtu"
    pm.write_mesh(m, path)
    back = pm.read_mesh(path)
    np.testing.assert_allclose(back.vertices, m.vertices, atol=1e-12)
    np.testing.assert_array_equal(back.offsets, m.offsets)
    np.testing.assert_array_equal(back.indices, m.indices)
    np.testing.assert_array_equal(back.images, m.images)
    np.testing.assert_allclose(back.box, m.box, atol=1e-12)
    np.testing.assert_allclose(back.cell_data["K"], m.cell_data["K"])
    np.testing.assert_allclose(back.cell_data["P0"], m.cell_data["P0"])


def test_read_with_explicit_box_unwraps_by_minimum_image(tmp_path):
    m = pm.generate.voronoi(60, seed=2)
    import meshio

    path = tmp_path / "m.ply"
    pts = np.column_stack([m.vertices, np.zeros(m.n_vertices)])
    cells = [("polygon" if b.k > 4 else "quad" if b.k == 4 else "triangle", b.verts)
             for b in m.topology.buckets]
    meshio.Mesh(pts, cells).write(path)
    back = pm.read_mesh(path, box=m.box)
    assert back.periodic
    np.testing.assert_allclose(np.sort(back.cell_areas()), np.sort(m.cell_areas()), rtol=1e-10)


def test_vtk_legacy_round_trip(tmp_path):
    m = pm.generate.voronoi(20, seed=9)
    pm.write_mesh(m, tmp_path / "m.vtk")
    back = pm.read_mesh(tmp_path / "m.vtk")
    np.testing.assert_allclose(back.cell_areas(), m.cell_areas(), rtol=1e-12)


def test_results_round_trip(tmp_path):
    m = pm.generate.tilted(4, 4, 0.2)
    model = pm.Model.vertex_model(m, 3.3, 0.5)
    res = pm.compute_moduli(model, m)
    pm.write_results(tmp_path / "r.h5", res, model, command="test")
    back = pm.read_results(tmp_path / "r.h5")
    np.testing.assert_allclose(back.mesh.vertices, res.mesh.vertices)
    np.testing.assert_allclose(back.moduli["relaxed"]["C"], res.relaxed.C)
    assert back.moduli["relaxed"]["G"] == pytest.approx(res.relaxed.G, rel=1e-15)
    np.testing.assert_allclose(back.fields["xy"], res.fields["xy"])
    assert back.state["status"] == res.status
    assert back.attrs["schema_version"] == 1
    np.testing.assert_allclose(back.parameters["P0"], 3.3)
    # and it is a mesh input
    m2 = pm.read_mesh(tmp_path / "r.h5")
    np.testing.assert_allclose(m2.cell_areas(), res.mesh.cell_areas())


@pytest.mark.parametrize("content, match", [
    (b"", "empty"),
    (b"garbage that is not a mesh", "not a readable"),
])
def test_bad_files(tmp_path, content, match):
    p = tmp_path / "bad.vtu"
    p.write_bytes(content)
    with pytest.raises(MeshError, match=match):
        pm.read_mesh(p)


def test_non_planar_points(tmp_path):
    import meshio

    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0]], dtype=float)
    meshio.Mesh(pts, [("quad", np.array([[0, 1, 2, 3]]))]).write(tmp_path / "q.ply")
    with pytest.raises(MeshError, match="planar"):
        pm.read_mesh(tmp_path / "q.ply")


def test_not_a_results_file(tmp_path):
    import h5py

    with h5py.File(tmp_path / "x.h5", "w") as f:
        f["a"] = 1
    with pytest.raises(PolymechError, match="not a polymech results file"):
        pm.read_results(tmp_path / "x.h5")

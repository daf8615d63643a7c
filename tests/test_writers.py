"""Mesh writers (issue 11): every ``-o`` extension writes a file that polymech reads back to the
same mesh — vertices, cells in order, periodic box and corner images, per-cell parameters — or
is refused before any work."""

import json

import numpy as np
import pytest

import polymech as pm
from polymech.cli import main
from polymech.errors import MeshError, PolymechError
from polymech.io import MESH_OUT_EXT, check_mesh_output, read_mesh, write_mesh


def _meshes():
    rng = np.random.default_rng(0)
    vor = pm.generate.voronoi(30, seed=6)
    vor = vor.with_cell_data(K=rng.uniform(0.5, 2, 30), A0=rng.uniform(0.8, 1.2, 30),
                             Gamma=rng.uniform(0.1, 1, 30), P0=rng.uniform(3, 4, 30))
    open_patch = pm.PolygonMesh.from_polygons(
        [np.array([[0, 0], [1, 0], [1, 1], [0, 1.]]),
         np.array([[1, 0], [2.5, 0], [2, 1], [1.5, 1.3], [1, 1.]]),
         np.array([[0, 1], [1, 1], [0.5, 1.8]])])
    return {"voronoi": vor,
            "hexagonal_2x2": pm.generate.hexagonal(2, 2),        # images matter: tiny box
            "tilted": pm.generate.tilted(4, 4, 0.37),           # a sheared box
            "open": open_patch}


@pytest.mark.parametrize("ext", MESH_OUT_EXT)
@pytest.mark.parametrize("name", ["voronoi", "hexagonal_2x2", "tilted", "open"])
def test_every_format_reads_back_to_the_same_mesh(tmp_path, ext, name):
    m = _meshes()[name]
    path = write_mesh(m, tmp_path / f"m{ext}")
    back = read_mesh(path)  # no --box: the file says it
    np.testing.assert_array_equal(back.vertices, m.vertices)
    np.testing.assert_array_equal(back.offsets, m.offsets)
    np.testing.assert_array_equal(back.indices, m.indices)
    assert back.periodic == m.periodic
    if m.periodic:
        np.testing.assert_array_equal(back.box, m.box)
        np.testing.assert_array_equal(back.images, m.images)
    for k in ("K", "A0", "Gamma", "P0"):
        if k in m.cell_data:
            np.testing.assert_array_equal(back.cell_data[k], m.cell_data[k])
    np.testing.assert_array_equal(back.cell_areas(), m.cell_areas())


@pytest.mark.parametrize("ext", [".ply", ".obj"])
def test_generated_files_read_back_with_their_box(tmp_path, capsys, ext):
    out = tmp_path / f"gen{ext}"
    assert main(["generate", "voronoi", "--cells", "16", "--seed", "2", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["periodic"] and info["n_cells"] == 16
    np.testing.assert_allclose(info["area"], 16.0, rtol=1e-9)
    assert main(["moduli", str(out), "--p0", "3.5", "--r", "1", "--json", "-q"]) in (0, 3)
    assert json.loads(capsys.readouterr().out)["n_cells"] == 16


@pytest.mark.parametrize("bad", ["gen.stl", "gen.off", "gen.xdmf", "gen.msh", "gen", "gen.h5",
                                 "gen.vtp", "gen.png"])
def test_other_extensions_are_refused_before_any_work(tmp_path, capsys, bad):
    out = tmp_path / bad
    code = main(["generate", "hexagonal", "--nx", "4", "--ny", "4", "-o", str(out)])
    cap = capsys.readouterr()
    assert code == 2 and not out.exists()
    assert len(cap.err.strip().splitlines()) == 1 and ".vtu" in cap.err, cap.err
    with pytest.raises(PolymechError):
        check_mesh_output(str(out))
    with pytest.raises(MeshError, match="cannot write"):
        write_mesh(pm.generate.hexagonal(2, 2), out)


def test_foreign_ply_and_obj_still_read(tmp_path):
    """Files polymech did not write (no 'polymech' comments) are read through meshio."""
    import meshio

    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0.]])
    cells = [("quad", np.array([[0, 1, 2, 3], [1, 4, 5, 2]]))]
    for ext in (".ply", ".obj"):
        meshio.Mesh(pts, cells).write(tmp_path / f"f{ext}")
        m = read_mesh(tmp_path / f"f{ext}")
        assert m.n_cells == 2 and not m.periodic
        np.testing.assert_allclose(m.cell_areas(), [1, 1])


def test_broken_polymech_comment_is_one_clear_error(tmp_path):
    m = pm.generate.hexagonal(2, 2)
    p = write_mesh(m, tmp_path / "m.obj")
    text = p.read_text() if hasattr(p, "read_text") else open(p).read()
    (tmp_path / "bad.obj").write_text(text.replace("# polymech box ", "# polymech box x"))
    with pytest.raises(MeshError, match="malformed"):
        read_mesh(tmp_path / "bad.obj")
    (tmp_path / "short.obj").write_text(text.replace("# polymech images ", "# polymech images 0 "))
    back = read_mesh(tmp_path / "short.obj")  # images of the wrong length: minimum image
    np.testing.assert_allclose(np.sort(back.cell_areas()), np.sort(m.cell_areas()))


def test_cell_data_shapes_are_checked(tmp_path):
    m = pm.generate.hexagonal(2, 2)
    with pytest.raises(MeshError, match="cell data"):
        write_mesh(m, tmp_path / "m.ply", cell_data={"x": np.zeros(3)})


def test_segmentation_mesh_round_trip(tmp_path):
    """An image's patch (cell data label, pixel_area; open) survives every format."""
    from polymech.io.labels import image_to_mesh
    from polymech.io.synthetic import synthetic_tissue

    mesh, _ = image_to_mesh(synthetic_tissue(30, (90, 90), seed=3))
    for ext in MESH_OUT_EXT:
        back = read_mesh(write_mesh(mesh, tmp_path / f"p{ext}"))
        np.testing.assert_array_equal(back.indices, mesh.indices)
        np.testing.assert_array_equal(back.vertices, mesh.vertices)

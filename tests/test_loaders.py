"""Custom tissue meshes: formats, the malformed corpus, fuzzing, tyssue, label images, patches."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import polymech as pm
from polymech.cli import main
from polymech.errors import MeshError, PolymechError
from polymech.io.labels import labels_to_mesh

BAD = Path(__file__).parent / "data" / "bad"
MANIFEST = json.loads((BAD / "manifest.json").read_text())


def test_corpus_is_large_enough():
    assert len(MANIFEST) >= 30


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_malformed_file_gives_exit_2_and_one_line(name, capsys):
    code = main(["check", str(BAD / name)])
    cap = capsys.readouterr()
    assert code == 2, cap
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert len(lines) == 1, cap.err
    import re

    assert re.search(MANIFEST[name], lines[0]), lines[0]
    assert cap.out == ""


def test_malformed_files_through_the_real_executable():
    for name in ("truncated.vtu", "negative_K.vtu", "not_results.h5"):
        p = subprocess.run([sys.executable, "-m", "polymech.cli", "moduli", str(BAD / name),
                            "--p0", "3", "--r", "1"], capture_output=True, text=True)
        assert p.returncode == 2
        assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def _mesh_with_params():
    m = pm.generate.voronoi(30, seed=6)
    rng = np.random.default_rng(1)
    return m.with_cell_data(K=rng.uniform(0.5, 2, m.n_cells), A0=rng.uniform(0.8, 1.2, m.n_cells),
                            Gamma=rng.uniform(0.1, 1, m.n_cells), P0=rng.uniform(3, 4, m.n_cells))


@pytest.mark.parametrize("ext, keeps_box, keeps_params", [
    (".vtu", True, True), (".vtk", True, True), (".ply", False, False), (".obj", False, False),
])
def test_round_trip_each_format(tmp_path, ext, keeps_box, keeps_params):
    m = _mesh_with_params()
    path = tmp_path / f"m{ext}"
    pm.write_mesh(m, path)
    back = pm.read_mesh(path, box=None if keeps_box else m.box)
    np.testing.assert_allclose(back.vertices, m.vertices, atol=1e-12)
    np.testing.assert_array_equal(back.offsets, m.offsets)
    np.testing.assert_array_equal(back.indices, m.indices)
    np.testing.assert_allclose(back.box, m.box, atol=1e-12)
    np.testing.assert_allclose(back.cell_areas(), m.cell_areas(), rtol=1e-12)
    if keeps_params:
        for k in ("K", "A0", "Gamma", "P0"):
            np.testing.assert_allclose(back.cell_data[k], m.cell_data[k])
        # per-cell parameters are used when --p0/--r are not given
        model = pm.Model.vertex_model(back)
        np.testing.assert_allclose(model.term("perimeter").P0, m.cell_data["P0"])


def test_periodic_box_from_the_command_line(tmp_path, capsys):
    m = pm.generate.voronoi(30, seed=3)
    pm.write_mesh(m, tmp_path / "m.ply")
    b = m.box
    assert main(["check", str(tmp_path / "m.ply"), "--box", str(b[0, 0]), str(b[0, 1]),
                 str(b[1, 0]), str(b[1, 1]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["periodic"] and out["n_cells"] == 30


@st.composite
def polygon_soup(draw):
    nv = draw(st.integers(1, 12))
    coords = draw(st.lists(st.tuples(
        st.one_of(st.floats(-5, 5), st.just(float("nan"))), st.floats(-5, 5)),
        min_size=nv, max_size=nv))
    nc = draw(st.integers(0, 5))
    cells = [draw(st.lists(st.integers(-1, nv + 1), min_size=1, max_size=7)) for _ in range(nc)]
    box = draw(st.one_of(st.none(), st.tuples(st.floats(-3, 6), st.floats(-3, 3),
                                              st.floats(-3, 3), st.floats(-3, 6))))
    return coords, cells, box


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(polygon_soup())
def test_fuzz_loader_never_crashes(tmp_path, soup):
    """Random polygon soups through the array constructor and through a VTU file: either a
    valid mesh or a PolymechError, never another exception."""
    coords, cells, box = soup
    sys.path.insert(0, str(Path(__file__).parent / "data"))
    from make_bad import vtu

    offsets = np.concatenate([[0], np.cumsum([len(c) for c in cells])]).astype(int)
    indices = np.array([v for c in cells for v in c], dtype=int)
    try:
        pm.PolygonMesh(np.array(coords, float), offsets, indices,
                       box=None if box is None else np.reshape(box, (2, 2))).validate()
    except PolymechError:
        pass
    path = tmp_path / "soup.vtu"
    cells_ok = [c for c in cells if all(0 <= v < len(coords) for v in c)]
    path.write_text(vtu(coords, cells_ok,
                        field_data=None if box is None else {"box": np.reshape(box, (2, 2))}))
    try:
        pm.read_mesh(path)
    except PolymechError:
        pass
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 3])
    with pytest.raises(PolymechError):
        pm.read_mesh(path)


def test_tyssue_fixed_format_import(tmp_path):
    import h5py

    from polymech.io.tyssue import read_tyssue

    m = pm.generate.voronoi(30, seed=2)
    Y = m.corner_positions()
    nx = m.topology.next_corner
    d = Y[nx] - Y

    def put(f, name, cols):
        g = f.create_group(name)
        g.attrs["nblocks"] = 2
        fl = [k for k, v in cols.items() if v.dtype.kind == "f"]
        it = [k for k, v in cols.items() if v.dtype.kind != "f"]
        n = len(next(iter(cols.values())))
        g["axis0"] = np.array([c.encode() for c in fl + it])
        g["axis1"] = np.arange(100, 100 + n)  # tyssue indices need not start at 0
        g["block0_items"] = np.array([c.encode() for c in fl])
        g["block0_values"] = np.column_stack([cols[c] for c in fl])
        g["block1_items"] = np.array([c.encode() for c in it])
        g["block1_values"] = np.column_stack([cols[c] for c in it])

    # shuffle the half-edges: tyssue does not store them face by face
    perm = np.random.default_rng(0).permutation(len(Y))
    with h5py.File(tmp_path / "t.h5", "w") as f:
        put(f, "vert", {"x": m.vertices[:, 0].copy(), "y": m.vertices[:, 1].copy(),
                        "is_active": np.ones(m.n_vertices, dtype=np.int64)})
        put(f, "edge", {"dx": d[perm, 0].copy(), "dy": d[perm, 1].copy(),
                        "srce": 100 + m.indices[perm], "trgt": 100 + m.indices[nx][perm],
                        "face": m.topology.cell_of_corner[perm]})
        put(f, "face", {"x": np.zeros(m.n_cells), "id": np.arange(m.n_cells)})
    back = read_tyssue(tmp_path / "t.h5", box=m.box)
    np.testing.assert_allclose(np.sort(back.cell_areas()), np.sort(m.cell_areas()), rtol=1e-12)
    assert back.periodic
    res = pm.compute_moduli(pm.Model.vertex_model(back, 3.5, 1.0), back)
    assert res.status in ("ok", "not_converged")
    with pytest.raises(MeshError, match="tyssue|table"):
        with h5py.File(tmp_path / "x.h5", "w") as f:
            f["vert"] = 1
        read_tyssue(tmp_path / "x.h5")


def _voronoi_labels(n=40, H=160, W=200, seed=0):
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    seeds = rng.uniform([0, 0], [H, W], size=(n, 2))
    ii, jj = np.mgrid[0:H, 0:W]
    _, lab = cKDTree(seeds).query(np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5]))
    return (lab + 1).reshape(H, W)


def test_label_image_to_mesh_to_moduli(tmp_path):
    L = _voronoi_labels()
    L[:8, :] = 0  # some background
    np.save(tmp_path / "labels.npy", L)
    from polymech.io.labels import read_label_image

    mesh, info = labels_to_mesh(read_label_image(tmp_path / "labels.npy"))
    mesh.validate()
    assert not mesh.periodic and mesh.n_cells >= 35
    assert set(mesh.cell_data["label"].astype(int)) <= set(np.unique(L)) - {0}
    # pixel areas are reproduced up to the straight-edge approximation at the border
    scale = np.sqrt(mesh.cell_areas().mean())
    m = mesh.with_geometry(mesh.vertices / scale)
    res = pm.compute_moduli(pm.Model.vertex_model(m, 3.6, 1.0), m)
    assert res.status == "ok", res.message
    assert res.relaxed.G > 0 and res.relaxed.K > 0
    assert res.relaxed.G <= res.affine.G + 1e-12


def test_label_image_errors():
    with pytest.raises(MeshError, match="2D"):
        labels_to_mesh(np.zeros((2, 3, 4, 5), dtype=int))
    with pytest.raises(MeshError, match="integer"):
        labels_to_mesh(np.random.default_rng(0).random((10, 10)))
    with pytest.raises(MeshError, match="junction"):
        labels_to_mesh(np.ones((10, 10), dtype=int))


def _hex_patch(n):
    per = pm.generate.hexagonal(n, n)
    Y = per.corner_positions()
    polys = [Y[per.offsets[c]:per.offsets[c + 1]] for c in range(per.n_cells)]
    return pm.PolygonMesh.from_polygons(polys).validate()


def test_clamped_hexagonal_patch_converges_to_periodic_moduli():
    p0, r = 3.0, 0.5
    ref = pm.meanfield.mean_field(p0, r)
    sizes, errs = [], []
    for n in (4, 6, 8, 12):
        patch = _hex_patch(n)
        res = pm.compute_moduli(pm.Model.vertex_model(patch, p0, r), patch)
        assert res.status == "ok", res.message
        sizes.append(n)
        errs.append(abs(res.relaxed.G - float(ref.G)) / float(ref.G))
    rate = -np.polyfit(np.log(sizes), np.log(errs), 1)[0]
    assert errs[-1] < errs[0]
    assert rate > 0.8, (rate, errs)  # boundary layer: error ~ perimeter / area ~ 1/n

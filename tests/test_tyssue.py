"""tyssue datasets as shipped (issue 11): every sample of tyssue 1.1 (``stores/*.hf5``) loads or
fails with one line naming the real problem; the periodic 8×8 sheet loads with its box and
gives the mean field; hand-made datasets cover the cases the samples do not.

tyssue is GPL: its files are not in this repository. The samples are fetched with
``pip download tyssue==1.1.0 --no-deps`` into a cache (or taken from the folder named by
``POLYMECH_TYSSUE_STORES``); the tests that need them skip when that fails."""

import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

import polymech as pm
from polymech.cli import main
from polymech.errors import MeshError
from polymech.io.tyssue import read_tyssue

#: what each shipped sample gives: cells (it loads) or the start of the refusal
EXPECTED = {
    "15_cells_patch.hf5": 15,
    "sheet6x5.hf5": 32,
    "planar_periodic8x8.hf5": 64,
    "before_apoptosis.hf5": "a 3D tyssue dataset",
    "rod_sheet.hf5": "a 3D tyssue dataset",
    "small_ellipsoid.hf5": "a 3D tyssue dataset",
    "small_hexagonal.hf5": "a 3D tyssue dataset",
    "small_hexagonal_snaped.hf5": "a 3D tyssue dataset",
    "with_4sided_cell.hf5": "a 3D tyssue dataset",
    "with_pinch.hf5": "a 3D tyssue dataset",
}


def _extract_stores(archive, dest):
    dest.mkdir(parents=True, exist_ok=True)
    if archive.suffix == ".whl":
        with zipfile.ZipFile(archive) as z:
            for n in z.namelist():
                if "/stores/" in n and n.endswith(".hf5"):
                    (dest / Path(n).name).write_bytes(z.read(n))
    else:
        with tarfile.open(archive) as t:
            for m in t.getmembers():
                if "/stores/" in m.name and m.name.endswith(".hf5") and m.isfile():
                    (dest / Path(m.name).name).write_bytes(t.extractfile(m).read())
    return dest


@pytest.fixture(scope="session")
def stores(tmp_path_factory, request):
    env = os.environ.get("POLYMECH_TYSSUE_STORES")
    if env and list(Path(env).glob("*.hf5")):
        return Path(env)
    cache = None
    if getattr(request.config, "cache", None) is not None:
        cache = Path(request.config.cache.mkdir("tyssue-1.1.0"))
        if len(list(cache.glob("stores/*.hf5"))) >= len(EXPECTED):
            return cache / "stores"
    root = cache or tmp_path_factory.mktemp("tyssue")
    try:
        p = subprocess.run([sys.executable, "-m", "pip", "download", "tyssue==1.1.0",
                            "--no-deps", "-d", str(root), "-q"],
                           capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot fetch tyssue 1.1.0 with pip download ({exc})")
    archives = sorted(root.glob("tyssue-1.1.0*.whl")) + sorted(root.glob("tyssue-1.1.0*.tar.gz"))
    if p.returncode != 0 or not archives:
        msg = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["no archive"]
        pytest.skip(f"cannot fetch tyssue 1.1.0 with pip download: {msg[0]}")
    out = _extract_stores(archives[0], root / "stores")
    if not list(out.glob("*.hf5")):
        pytest.skip(f"{archives[0].name} holds no stores/*.hf5")
    return out


def test_every_shipped_sample_loads_or_fails_with_one_line(stores, capsys):
    found = sorted(p.name for p in stores.glob("*.hf5"))
    assert set(EXPECTED) <= set(found), found
    for name in found:
        code = main(["check", str(stores / name)])
        cap = capsys.readouterr()
        want = EXPECTED.get(name)
        if isinstance(want, int):
            assert code == 0, (name, cap.err)
            assert f"valid, {want} cells" in cap.out, cap.out
        else:
            lines = cap.err.strip().splitlines()
            assert code == 2 and len(lines) == 1, (name, cap.err)
            assert "Traceback" not in cap.err
            if want is not None:
                assert want in lines[0] and "2D" in lines[0], lines[0]


def test_renamed_samples_read_the_same(stores, tmp_path):
    for name in ("planar_periodic8x8.hf5", "with_4sided_cell.hf5"):
        dst = tmp_path / (Path(name).stem + ".h5")
        dst.write_bytes((stores / name).read_bytes())
        try:
            a = pm.read_mesh(stores / name)
        except MeshError as exc:
            with pytest.raises(MeshError, match="3D"):
                pm.read_mesh(dst)
            assert "3D" in str(exc)
            continue
        b = pm.read_mesh(dst)
        np.testing.assert_array_equal(a.indices, b.indices)
        np.testing.assert_array_equal(a.box, b.box)


def test_periodic_sample_has_its_box_and_gives_the_mean_field(stores):
    mesh = pm.read_mesh(stores / "planar_periodic8x8.hf5")
    assert mesh.periodic and mesh.n_cells == 64
    # tyssue's own test of this sample uses boundaries x, y in [-0.1, 8.1]
    np.testing.assert_allclose(mesh.box, np.diag([8.2, 8.2]) - np.diag([0.1, 0.1]), rtol=1e-9)
    np.testing.assert_allclose(mesh.cell_areas().sum(), 8.1 ** 2, rtol=1e-9)
    assert (mesh.topology.sides == 6).all()
    p0, r = 3.5, 1.0
    res = pm.compute_moduli(pm.Model.vertex_model(mesh, p0, r), mesh)
    assert res.status == "ok", res.message
    mf = pm.meanfield.mean_field(p0, r)
    for k in ("G", "K", "Y", "nu"):
        np.testing.assert_allclose(getattr(res.relaxed, k), float(getattr(mf, k)), rtol=1e-7)


def test_open_samples_give_moduli(stores):
    for name in ("15_cells_patch.hf5", "sheet6x5.hf5"):
        mesh = pm.read_mesh(stores / name)
        assert not mesh.periodic
        unit = mesh.scaled(1 / np.sqrt(mesh.cell_areas().mean()))
        res = pm.compute_moduli(pm.Model.vertex_model(unit, 3.5, 1.0), unit)
        assert res.status == "ok", (name, res.message)
        assert 0 < res.relaxed.G < res.affine.G


# --------------------------------------------------------------------- hand-made datasets
def _frame(g, cols, index):
    """Write columns as a pandas 'fixed' frame: one float block, one int block."""
    g.attrs["nblocks"] = 2
    g["axis1"] = np.asarray(index)
    names = list(cols)
    g["axis0"] = np.array([n.encode() for n in names])
    fl = [n for n in names if np.asarray(cols[n]).dtype.kind == "f"]
    it = [n for n in names if n not in fl]
    for i, group in enumerate((fl, it)):
        g[f"block{i}_items"] = np.array([n.encode() for n in group])
        g[f"block{i}_values"] = (np.column_stack([cols[n] for n in group]) if group
                                 else np.zeros((len(index), 0)))


def _write_tyssue(path, mesh, dxdy=True, z=None, flags=False, extra=None):
    import h5py

    Y = mesh.corner_positions()
    nxt = mesh.topology.next_corner
    cell = mesh.topology.cell_of_corner
    vert = {"x": mesh.vertices[:, 0].copy(), "y": mesh.vertices[:, 1].copy()}
    if z is not None:
        vert["z"] = np.asarray(z, dtype=float)
    edge = {"srce": mesh.indices + 10, "trgt": mesh.indices[nxt] + 10, "face": cell}
    if dxdy:
        d = Y[nxt] - Y
        edge["dx"], edge["dy"] = d[:, 0].copy(), d[:, 1].copy()
    if flags:
        edge["at_x_boundary"] = (mesh.images[nxt] != mesh.images)[:, 0].astype(np.int64)
    with h5py.File(path, "w") as f:
        _frame(f.create_group("vert"), vert, np.arange(mesh.n_vertices) + 10)
        _frame(f.create_group("edge"), edge, np.arange(len(mesh.indices)))
        _frame(f.create_group("face"), {"area": mesh.cell_areas().copy()},
               np.arange(mesh.n_cells))
        if extra:
            extra(f)
    return path


def test_periodic_box_read_from_the_edges(tmp_path):
    m = pm.generate.voronoi(30, seed=2)
    m = m.with_geometry(m.vertices, m.box)  # an axis-aligned box: tyssue's kind
    p = _write_tyssue(tmp_path / "per.hf5", m)
    back = read_tyssue(p)
    np.testing.assert_allclose(back.box, m.box, rtol=1e-12)
    np.testing.assert_allclose(np.sort(back.cell_areas()), np.sort(m.cell_areas()), rtol=1e-12)
    # an explicit box wins
    back2 = read_tyssue(p, box=m.box)
    np.testing.assert_array_equal(back2.images, back.images)


def test_periodic_without_a_readable_box_asks_for_one(tmp_path, capsys):
    m = pm.generate.voronoi(30, seed=2)
    p = _write_tyssue(tmp_path / "nodx.hf5", m, dxdy=False, flags=True)
    code = main(["check", str(p)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--box" in err[0] and "periodic" in err[0], err
    b = m.box
    assert main(["check", str(p), "--box", *map(str, b.ravel()), "--json"]) == 0
    capsys.readouterr()


def test_3d_sheet_is_refused_not_flattened(tmp_path):
    m = pm.generate.hexagonal(4, 4)
    Y = m.corner_positions()
    polys = [Y[m.offsets[c]:m.offsets[c + 1]] for c in range(m.n_cells)]
    patch = pm.PolygonMesh.from_polygons(polys)
    z = 0.3 * np.sin(patch.vertices[:, 0])
    p = _write_tyssue(tmp_path / "curved.hf5", patch, dxdy=False, z=z)
    with pytest.raises(MeshError, match="3D tyssue dataset"):
        read_tyssue(p)
    flat = _write_tyssue(tmp_path / "flat.hf5", patch, dxdy=False, z=np.full(len(z), 2.0))
    assert read_tyssue(flat).n_cells == patch.n_cells  # constant z is a plane

    def cell_table(f):
        _frame(f.create_group("cell"), {"vol": np.ones(2)}, np.arange(2))

    p3 = _write_tyssue(tmp_path / "mono.hf5", patch, dxdy=False, extra=cell_table)
    with pytest.raises(MeshError, match="3D tyssue monolayer"):
        read_tyssue(p3)


def test_object_columns_and_broken_tables_give_one_line(tmp_path):
    import h5py

    patch = pm.PolygonMesh.from_polygons([np.array([[0, 0], [1, 0], [1, 1], [0, 1.]]),
                                          np.array([[1, 0], [2, 0], [2, 1], [1, 1.]])])

    def pickled(f):  # an object block as pandas writes it (a pickle): skipped, never loaded
        g = f["vert"]
        n = int(g.attrs["nblocks"])
        g.attrs["nblocks"] = n + 1
        g[f"block{n}_items"] = np.array([b"segment"])
        blob = np.empty(1, dtype=object)
        blob[0] = np.frombuffer(b"\x80\x04junk", dtype=np.uint8)
        g.create_dataset(f"block{n}_values", data=blob, dtype=h5py.vlen_dtype(np.uint8))

    p = _write_tyssue(tmp_path / "obj.hf5", patch, dxdy=False, extra=pickled)
    assert read_tyssue(p).n_cells == 2
    with h5py.File(p, "a") as f:
        del f["edge/block1_values"]
        f["edge/block1_values"] = np.zeros((3, 1), dtype=np.int64)
    with pytest.raises(MeshError, match="malformed"):
        read_tyssue(p)
    with h5py.File(tmp_path / "x.hf5", "w") as f:
        f["vert"] = 1
    with pytest.raises(MeshError, match="tyssue|table"):
        pm.read_mesh(tmp_path / "x.hf5")

"""Segmentation images → meshes → moduli (issue 11): every image style of one synthetic tissue
gives the same topology and moduli, units are explicit, patches give moduli (boundary T1s,
three-fold junctions), the bulk estimate of a patch, and random images never give a traceback."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import polymech as pm
from polymech.cli import main
from polymech.errors import MeshError, ParameterError, PolymechError
from polymech.io.labels import image_to_mesh, labels_to_mesh, read_label_image
from polymech.io.synthetic import render, synthetic_tissue
from polymech.mesh import changes
from polymech.response.bulk import cell_rows, interior_moduli

N_CELLS, SHAPE = 250, (512, 512)


@pytest.fixture(scope="module")
def tissue():
    """The synthetic tissue: 250 cells in 512² px, boundaries wiggling by ~2 px."""
    return synthetic_tissue(N_CELLS, SHAPE, seed=1, wiggle=2.0)


def _label_of_cells(mesh, L):
    """The tissue label under each cell's centroid (mesh in pixels, y up)."""
    c = mesh.cell_centroids()
    H, W = L.shape
    col = np.clip(c[:, 0].astype(int), 0, W - 1)
    row = np.clip((H - c[:, 1]).astype(int), 0, H - 1)
    return L[row, col]


def _pairs(mesh, lab):
    e = mesh.topology.edges
    inner = e.cells[:, 1] >= 0
    return set(map(tuple, np.sort(lab[e.cells[inner]], axis=1)))


def _write(img, path):
    ext = path.suffix
    if ext == ".npy":
        np.save(path, img)
    elif ext == ".tif":
        import tifffile

        tifffile.imwrite(path, img)
    else:
        import imageio.v3 as iio

        iio.imwrite(path, img)
    return path


# every style of the same tissue, each in another file type / dtype
STYLES = [
    ("labels", 1, ".png", np.uint16),       # touching labels, 16-bit PNG
    ("lines", 1, ".tif", np.int32),         # watershed-with-lines, 1 px, 32-bit TIFF
    ("lines", 3, ".npy", np.int64),         # 3 px background lines
    ("membrane", 1, ".png", np.uint8),      # skeleton (Tissue Analyzer style), 8-bit PNG
    ("membrane", 2, ".tif", np.uint8),      # EpySeg-like 2 px membrane
]


@pytest.fixture(scope="module")
def style_results(tissue, tmp_path_factory):
    out = {}
    d = tmp_path_factory.mktemp("styles")
    for style, w, ext, dt in STYLES:
        img = render(tissue, style, width=w).astype(dt)
        if style == "membrane":
            img = img * np.array(255, dtype=dt)
        path = _write(img, d / f"{style}{w}{ext}")
        mesh, info = image_to_mesh(read_label_image(path))
        lab = _label_of_cells(mesh, tissue)
        unit = mesh.scaled(1 / np.sqrt(mesh.cell_areas().mean()))
        res = pm.compute_moduli(pm.Model.vertex_model(unit, 3.6, 1.0), unit)
        out[(style, w)] = (mesh, info, lab, res)
    return out


def test_every_style_gives_every_cell(style_results):
    for key, (mesh, info, lab, _) in style_results.items():
        assert mesh.n_cells == N_CELLS, (key, info["notes"])
        assert len(set(lab.tolist())) == N_CELLS, key  # one mesh cell per tissue cell
        assert not mesh.periodic
        assert (mesh.cell_areas() > 0).all()
        # every vertex three-fold inside, two cells (or one at an image corner) on the rim
        deg = mesh.topology.vertex_degree
        on = np.zeros(mesh.n_vertices, bool)
        on[mesh.topology.boundary_vertices] = True
        assert (deg[~on] == 3).all(), key
        assert set(np.unique(deg[on])) <= {1, 2}, key


def test_every_style_gives_the_same_topology(style_results):
    ref = _pairs(*[style_results[("labels", 1)][i] for i in (0, 2)])
    for key, (mesh, _, lab, _) in style_results.items():
        p = _pairs(mesh, lab)
        agree = len(p & ref) / len(p | ref)
        assert agree >= 0.98, (key, agree)


def test_every_style_gives_ok_moduli_that_agree(style_results):
    G = {k: r[3].relaxed.G for k, r in style_results.items()}
    K = {k: r[3].relaxed.K for k, r in style_results.items()}
    for key, (_, _, _, res) in style_results.items():
        assert res.status == "ok", (key, res.message)
        assert res.n_negative_modes == 0
    g, k = np.array(list(G.values())), np.array(list(K.values()))
    assert 0.03 < g.min() and g.max() < 0.12, G
    assert np.ptp(g) / g.mean() < 0.05, G   # shear modulus within 5 % between styles
    assert np.ptp(k) / k.mean() < 0.02, K   # bulk modulus within 2 %


def test_tissue_surrounded_by_background(tissue):
    img = render(tissue, "island")
    inside = set(np.unique(img).tolist()) - {0}
    mesh, info = labels_to_mesh(img)
    assert mesh.n_cells == len(inside)
    assert set(mesh.cell_data["label"].astype(int).tolist()) == inside
    assert info["dropped"] == []
    # the outside of the island is open boundary: cells on it are at row 0
    rows = cell_rows(mesh)
    assert (rows == 0).sum() < 0.5 * mesh.n_cells and rows.max() >= 3


def test_label_dtypes_and_formats(tmp_path):
    L = synthetic_tissue(40, (96, 128), seed=4)
    ref, _ = image_to_mesh(L)
    for dt, ext in [(np.uint8, ".png"), (np.uint16, ".png"), (np.int16, ".tif"),
                    (np.uint32, ".tif"), (np.int8, ".npy"), (np.float32, ".npy"),
                    (np.uint64, ".npy")]:
        img = (L - (50 if dt == np.int8 else 0)).astype(dt)  # int8: negative labels
        m, _ = image_to_mesh(read_label_image(_write(img, tmp_path / f"l_{dt.__name__}{ext}")),
                             background=0)
        assert m.n_cells == ref.n_cells, dt
        np.testing.assert_array_equal(m.offsets, ref.offsets)
        np.testing.assert_allclose(m.vertices, ref.vertices)
    rgb = np.stack([L.astype(np.uint8)] * 3, axis=-1)
    m, _ = image_to_mesh(rgb)  # equal channels: one label per pixel
    assert m.n_cells == ref.n_cells
    with pytest.raises(MeshError, match="colour"):
        image_to_mesh(np.stack([L, L + 1, L], axis=-1).astype(np.uint8))


def test_membrane_value_guess_and_override(tissue):
    mem = render(tissue[:200, :200], "membrane", width=1)
    a, ia = image_to_mesh(mem)
    b, ib = image_to_mesh(1 - mem)  # the other polarity
    assert ia["membrane_value"] == 1 and ib["membrane_value"] == 0
    assert a.n_cells == b.n_cells
    c, ic = image_to_mesh(mem * 7, membrane_value=7)
    assert c.n_cells == a.n_cells and ic["membrane_value"] == 7
    with pytest.raises(MeshError, match="does not occur"):
        image_to_mesh(mem, membrane_value=3)
    with pytest.raises(MeshError, match="membrane value applies to membrane images"):
        image_to_mesh(tissue, membrane_value=1)


def test_drop_border_and_notes(tissue):
    L = tissue[:256, :256].copy()
    full, _ = image_to_mesh(L)
    inner, info = image_to_mesh(L, drop_border=True)
    edge = np.unique(np.concatenate([L[0], L[-1], L[:, 0], L[:, -1]]))
    assert inner.n_cells == len(set(np.unique(L).tolist()) - set(edge.tolist()))
    assert inner.n_cells < full.n_cells
    assert not set(inner.cell_data["label"].astype(int)) & set(edge.tolist())
    assert any("image border dropped" in n for n in info["notes"])
    # an island inside a cell and a stray fragment of another label are merged, and said so
    L2 = L.copy()
    c = L2[128, 128]
    ii, jj = np.nonzero(L2 == c)
    L2[ii.mean().astype(int), jj.mean().astype(int)] = 9999           # 1-px island
    far = L2[10, 200]
    L2[100:102, 100:102] = far if far != L2[100, 100] else L2[10, 10]  # stray 4-px fragment
    m, info = image_to_mesh(L2)
    assert m.n_cells == full.n_cells
    assert any("enclosed by a single cell" in n for n in info["notes"]), info["notes"]
    assert any("merged into a neighbour" in n for n in info["notes"]), info["notes"]


def test_edge_points_follow_the_membrane(tissue):
    L = tissue[:256, :256]
    a, _ = image_to_mesh(L)
    b, _ = image_to_mesh(L, edge_points=3)
    assert b.n_cells == a.n_cells and b.n_vertices > a.n_vertices + 2 * a.n_cells
    pa, pb = a.cell_data["pixel_area"], b.cell_data["pixel_area"]
    err_a = np.abs(a.cell_areas() / pa - 1).mean()
    err_b = np.abs(b.cell_areas() / pb - 1).mean()
    assert err_b < err_a  # curved boundaries are followed more closely
    la, lb = _label_of_cells(a, L), _label_of_cells(b, L)
    assert _pairs(a, la) == _pairs(b, lb)  # same topology


def test_watershed_touching_labels_are_consistently_oriented():
    """A clean touching-label watershed image (issue: 'edge run in the same direction')."""
    ski = pytest.importorskip("skimage.segmentation")
    from scipy import ndimage

    rng = np.random.default_rng(2)
    blobs = np.zeros((200, 200))
    pts = rng.uniform(0, 200, (80, 2)).astype(int)
    blobs[pts[:, 0], pts[:, 1]] = 1
    dist = ndimage.distance_transform_edt(blobs == 0)
    markers = np.zeros((200, 200), int)
    markers[pts[:, 0], pts[:, 1]] = np.arange(1, 81)
    lab = ski.watershed(dist, markers)
    mesh, info = image_to_mesh(lab)
    mesh.validate()
    assert mesh.n_cells >= 75
    lines = ski.watershed(dist, markers, watershed_line=True)  # 1-px lines of label 0
    m2, _ = image_to_mesh(lines)
    m2.validate()
    assert abs(m2.n_cells - mesh.n_cells) <= 2


def test_label_image_errors():
    with pytest.raises(MeshError, match="2D"):
        image_to_mesh(np.zeros((2, 3, 4, 5), dtype=int))
    with pytest.raises(MeshError, match="integer"):
        image_to_mesh(np.random.default_rng(0).random((10, 10)))
    with pytest.raises(MeshError, match="single cell"):
        image_to_mesh(np.ones((10, 10), dtype=int))
    with pytest.raises(MeshError, match="no cells"):
        labels_to_mesh(np.zeros((10, 10), dtype=int))
    with pytest.raises(MeshError, match="NaN"):
        image_to_mesh(np.full((10, 10), np.nan))
    with pytest.raises(MeshError, match="style"):
        image_to_mesh(np.ones((10, 10), dtype=int), style="photo")


# ---------------------------------------------------------------------------- units, CLI
@pytest.fixture(scope="module")
def png(tissue, tmp_path_factory):
    img = (render(tissue[:256, :256], "membrane", width=2) * 255).astype(np.uint8)
    return _write(img, tmp_path_factory.mktemp("png") / "tissue.png")


def test_units_are_explicit(png, capsys):
    assert main(["moduli", str(png), "--p0", "3.6", "--r", "1", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "ok"
    assert "A0 = the mean cell area" in out["message"] and " px" in out["message"]
    # unit mean cell area in model units: the area is the number of cells
    mesh, info = image_to_mesh(read_label_image(png))
    ell = np.sqrt(mesh.cell_areas().mean())
    assert f"sqrt(A0) = {ell:.6g} px" in out["message"]
    assert main(["moduli", str(png), "--p0", "3.6", "--r", "1", "--json", "-q",
                 "--pixel-size", "0.5"]) == 0
    out2 = json.loads(capsys.readouterr().out)
    assert f"sqrt(A0) = {0.5 * ell:.6g} um" in out2["message"]
    np.testing.assert_allclose(out2["relaxed"]["G"], out["relaxed"]["G"], rtol=1e-8)
    # A0 given: lengths in units of its square root (a larger A0: a smaller tissue)
    assert main(["check", str(png), "--a0", str(4 * ell ** 2), "--json"]) == 0
    chk = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(chk["area"], mesh.cell_areas().sum() / (4 * ell ** 2),
                               rtol=1e-9)
    assert any("given by --a0" in n for n in chk["notes"])


def test_image_options_are_checked(png, tmp_path, capsys):
    m = pm.generate.hexagonal(2, 2)
    pm.write_mesh(m, tmp_path / "h.vtu")
    for argv in (["check", str(tmp_path / "h.vtu"), "--pixel-size", "2"],
                 ["check", str(png), "--box", "1", "0", "0", "1"],
                 ["check", str(png), "--pixel-size", "0"],
                 ["check", str(png), "--edge-points", "-1"],
                 ["check", str(png), "--line-width", "0"],
                 ["check", str(png), "--membrane-value", "7"]):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse rejects the value
            code = exc.code
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, (argv, err)
    assert main(["moduli", str(png), "--p0", "3.6", "--r", "1", "-q", "--bulk-rows", "1"]) == 0
    text = capsys.readouterr().out
    assert "bulk" in text and "rows in" in text


# ---------------------------------------------------------------------------- patches
def test_voronoi_label_patch_gives_ok_moduli():
    """The issue's case: a touching-label Voronoi image (250 cells, 512²) ended 'singular'
    (a vanishing edge at the free boundary, no T1 possible there; merged four-fold
    junctions)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(1)
    seeds = rng.uniform([0, 0], SHAPE, size=(250, 2))
    ii, jj = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    _, lab = cKDTree(seeds).query(np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5]))
    mesh, _ = labels_to_mesh((lab + 1).reshape(SHAPE))
    unit = mesh.scaled(1 / np.sqrt(mesh.cell_areas().mean()))
    res = pm.compute_moduli(pm.Model.vertex_model(unit, 3.5, 1.0), unit)
    assert res.status == "ok", res.message
    assert any(-1 in t["cells"] for t in res.relax.t1_events)  # boundary swaps happened


def _strip():
    """Three cells in a row above a long cell, all on the boundary::

        +---+---+---+
        | 0 | 1 | 2 |
        +---+-+-+---+
        |     3     |
        +-----------+
    """
    sq = [np.array([[0, 1], [1, 1], [1, 2], [0, 2.]]), np.array([[1, 1], [2, 1], [2, 2], [1, 2.]]),
          np.array([[2, 1], [3, 1], [3, 2], [2, 2.]]),
          np.array([[0, 0], [3, 0], [3, 1], [2, 1], [1, 1], [0, 1.]])]
    return pm.PolygonMesh.from_polygons(sq).validate()


def test_boundary_t1_swaps():
    m = _strip()
    e = m.topology.edges
    # the edge between cells 0 and 1 ends on the top boundary (two cells) and inside at a
    # three-fold vertex (cells 0, 1, 3)
    k = int(np.flatnonzero((np.sort(e.cells, axis=1) == [0, 1]).all(axis=1))[0])
    assert k in changes.t1_candidates(m, 10.0)
    assert changes.interior_frames(m.topology, [k]) is None  # (swapped on corner lists)
    new, recs = changes.t1(m, [k], 0.3)
    new.validate()
    assert recs[0]["cells"][3] == -1  # the outside in S's place
    s = new.topology.sides
    assert list(s) == [3, 3, 4, 7] and new.n_cells == 4  # 0 and 1 lose a side, 3 gains one
    pairs = set(map(tuple, np.sort(new.topology.edges.cells, axis=1).tolist()))
    assert (0, 1) not in pairs and (-1, 3) in pairs  # 0 and 1 parted, 3 reached the top
    # and back: the new boundary edge of cell 3 is a boundary swap too
    e2 = new.topology.edges
    k2 = [i for i in changes.t1_candidates(new, 10.0)
          if tuple(e2.cells[i]) == (3, -1) and np.hypot(*np.diff(
              new.vertices[e2.verts[i]], axis=0)[0]) < 0.5]
    assert k2
    back, recs2 = changes.t1(new, k2[:1], 0.3)
    back.validate()
    assert recs2[0]["cells"][1] == -1  # the outside in Q's place
    assert sorted(back.topology.sides) == sorted(m.topology.sides)


def test_interior_swaps_of_an_open_patch_as_one_array_batch():
    """On an open patch (boundary edges with one cell) the interior swaps go as one array
    batch: the same mesh as one at a time, and the edge table carried over (count 1 at the
    boundary) equals the one built from scratch."""
    from scipy.spatial import cKDTree

    from polymech.mesh.topology import Topology

    rng = np.random.default_rng(2)
    seeds = rng.uniform([0, 0], SHAPE, size=(250, 2))
    ii, jj = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    _, lab = cKDTree(seeds).query(np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5]))
    m, _ = labels_to_mesh((lab + 1).reshape(SHAPE))
    L = m.edge_lengths()
    cand = changes.t1_candidates(m, np.quantile(L, 0.3))
    inner = [c for c in cand if changes.interior_frames(m.topology, [c]) is not None]
    assert len(inner) > 10 and len(inner) < len(cand)  # (some are boundary swaps)
    lens = 0.1 * L.mean()
    one, r1 = changes._t1_loop(m, np.array(inner), np.full(len(inner), lens))
    new, r2 = changes.t1(m, inner, lens)
    assert r1 == r2
    for k in ("offsets", "indices", "images", "vertices"):
        assert np.array_equal(getattr(one, k), getattr(new, k)), k
    t = new.topology
    assert "edges" in t.__dict__ and (t.edges.count == 1).any()
    f = Topology(t.offsets, t.indices, t.images, t.n_vertices)
    for k in ("pos", "verts", "cells", "count", "side"):
        assert np.array_equal(getattr(t.edges, k), getattr(f.edges, k)), k
    for x, y in zip(t.vertex_corners, f.vertex_corners):
        assert np.array_equal(x, y)


def test_bulk_estimate_removes_the_boundary_layer():
    per = pm.generate.hexagonal(12, 12)
    Y = per.corner_positions()
    patch = pm.PolygonMesh.from_polygons(
        [Y[per.offsets[c]:per.offsets[c + 1]] for c in range(per.n_cells)]).validate()
    p0, r = 3.0, 0.5
    ref = float(pm.meanfield.mean_field(p0, r).G)
    res = pm.compute_moduli(pm.Model.vertex_model(patch, p0, r), patch)
    assert res.status == "ok"
    assert res.relaxed.G / ref - 1 > 0.06  # the clamped rim: +7.9 % at n = 12
    all_cells = interior_moduli(res, 0)
    np.testing.assert_allclose(all_cells.moduli.C, res.relaxed.C, rtol=1e-9, atol=1e-12)
    for rows in (1, 2):
        bulk = interior_moduli(res, rows)
        assert abs(bulk.moduli.G / ref - 1) < 0.005, (rows, bulk.moduli.G, ref)
        assert len(bulk.cells) == (12 - 2 * rows) ** 2
    with pytest.raises(ParameterError, match="too small"):
        interior_moduli(res, 7)
    per_res = pm.compute_moduli(pm.Model.vertex_model(per, p0, r), per)
    with pytest.raises(ParameterError, match="open patches"):
        interior_moduli(per_res, 1)


def test_bulk_estimate_with_line_tension_keeps_the_patch_sum():
    mesh, _ = image_to_mesh(synthetic_tissue(40, (120, 120), seed=5))
    unit = mesh.scaled(1 / np.sqrt(mesh.cell_areas().mean()))
    model = pm.Model.vertex_model(unit, 3.4, 1.0, tension=0.05)
    res = pm.compute_moduli(model, unit)
    assert res.status == "ok", res.message
    np.testing.assert_allclose(interior_moduli(res, 0).moduli.C, res.relaxed.C, rtol=1e-9,
                               atol=1e-12)


# ---------------------------------------------------------------------------- fuzz
@st.composite
def label_images(draw):
    """Random segmentations: Voronoi tissues with random lines, membranes, islands and noise,
    or plain random labels."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    H, W = draw(st.integers(6, 48)), draw(st.integers(6, 48))
    kind = draw(st.sampled_from(["voronoi", "lines", "membrane", "island", "noise", "blocks"]))
    if kind == "noise":
        return rng.integers(0, draw(st.integers(1, 6)), size=(H, W))
    if kind == "blocks":
        img = np.zeros((H, W), int)
        for _ in range(draw(st.integers(1, 6))):
            r, c = rng.integers(0, H), rng.integers(0, W)
            img[r:r + rng.integers(1, H), c:c + rng.integers(1, W)] = rng.integers(0, 5)
        return img
    n = draw(st.integers(2, 20))
    img = synthetic_tissue(n, (H, W), seed=seed, wiggle=draw(st.floats(0, 4)))
    if kind in ("lines", "membrane", "island"):
        img = render(img, kind, width=draw(st.integers(1, 3)))
    noise = draw(st.floats(0, 0.08))
    flip = rng.random(img.shape) < noise
    return np.where(flip, rng.integers(0, n + 1, size=img.shape), img)


def _one_result_or_one_error(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    cap = capsys.readouterr()
    assert code in (0, 2, 3), (argv, code, cap.err)
    if code == 2:
        assert len(cap.err.strip().splitlines()) == 1, cap.err
        assert "Traceback" not in cap.err
    else:
        json.loads(cap.out)
    return code


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(img=label_images())
def test_fuzz_random_images_through_check(tmp_path, capsys, img):
    path = tmp_path / "img.npy"
    np.save(path, img)
    _one_result_or_one_error(["check", str(path), "--json"], capsys)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(img=label_images())
def test_fuzz_random_images_through_moduli(tmp_path, capsys, img):
    path = tmp_path / "img.npy"
    np.save(path, img)
    _one_result_or_one_error(["moduli", str(path), "--p0", "3.6", "--r", "1", "--json", "-q"],
                             capsys)


def test_errors_are_polymech_errors():
    for bad in (np.zeros((3, 3)), np.zeros(5), np.array([[1, 2], [3, 4]])):
        with pytest.raises(PolymechError):
            image_to_mesh(bad)


def test_library_readers_of_images(png):
    """read_image_mesh: the dimensionless units of the CLI, for scenes and scripts;
    read_mesh: pixels, any style."""
    from polymech.io.labels import read_image_mesh

    mesh, info = read_image_mesh(png, pixel_size=0.25)
    np.testing.assert_allclose(mesh.cell_areas().mean(), 1.0, rtol=1e-12)
    assert "A0 = the mean cell area" in info["note"] and "um" in info["note"]
    px = pm.read_mesh(png)
    assert px.n_cells == mesh.n_cells and info["style"] == "membrane"
    np.testing.assert_allclose(px.cell_areas().mean() * 0.25 ** 2, info["A0"], rtol=1e-12)
    with pytest.raises(MeshError, match="A0"):
        read_image_mesh(png, a0=-1.0)


def test_ring_cell_and_merged_junctions():
    """A cell enclosing two others (a ring) swallows them; --merge-junctions makes four-fold
    vertices from junctions a pixel apart."""
    img = np.ones((60, 60), int) * 4
    img[:, 30:] = 5
    img[10:50, 10:50] = 1                 # the ring ...
    img[20:40, 20:30], img[20:40, 30:40] = 2, 3   # ... around two cells
    mesh, info = image_to_mesh(img)
    assert sorted(mesh.cell_data["label"].astype(int).tolist()) == [1, 4, 5]
    assert any("ring-shaped" in n for n in info["notes"]), info["notes"]
    assert info["dropped"] == [2, 3]
    L = synthetic_tissue(100, (300, 300), seed=3)
    a, ia = image_to_mesh(L)
    b, ib = image_to_mesh(L, merge_tol=1.5)
    assert ia["n_merged_junctions"] == 0 and ib["n_merged_junctions"] > 0
    assert b.n_cells == a.n_cells and b.n_vertices == a.n_vertices - ib["n_merged_junctions"]
    assert (b.topology.vertex_degree == 4).sum() >= ib["n_merged_junctions"] // 2


def test_a_background_region_inside_the_tissue_is_kept_as_a_hole_and_said_so(tissue):
    """An interior cell's pixels set to background: a hole of the patch (free boundary), kept
    where it is at least --min-area, and the notes say so with its size; above --min-area
    it is filled as a pinhole between cells would be."""
    L = tissue.copy()
    lab = L[256, 256]
    n_px = int((L == lab).sum())
    L[L == lab] = 0  # the background label
    mesh, info = image_to_mesh(L)
    import re

    kept = [n for n in info["notes"] if "kept as holes" in n]
    assert len(kept) == 1 and kept[0].startswith("1 background region(s) inside the tissue")
    lo, hi, above = (int(x) for x in re.search(r"\((\d+)-(\d+) px;.*above (\d+) px",
                                               kept[0]).groups())
    assert lo == hi == above and abs(lo - n_px) <= 8  # (the cleaning moves a few pixels)
    e = mesh.topology.edges
    assert mesh.n_cells == N_CELLS - 1
    filled, info2 = image_to_mesh(L, min_area=hi + 1)
    assert not any("kept as holes" in n for n in info2["notes"])
    assert any("hole(s) of background inside the tissue filled" in n for n in info2["notes"])
    # the hole is a second boundary loop of the patch: more boundary edges than without it
    full, _ = image_to_mesh(tissue)
    fe = full.topology.edges
    assert (e.cells[:, 1] < 0).sum() > (fe.cells[:, 1] < 0).sum()

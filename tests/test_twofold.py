"""Two-fold vertices (two edges: a segmentation's chain point between two cells, a corner of one
cell on an open boundary) are no junctions: the vertex model's tensions slide them onto a
neighbour, where no T1 can take the vanishing edge. The relaxation dissolves them there."""

import numpy as np
import pytest

import polymech as pm
from polymech.errors import MeshError
from polymech.mesh import PolygonMesh
from polymech.mesh.changes import dissolve_twofold, twofold_candidates


def insert_twofold(mesh, edge, t):
    """``mesh`` with a vertex on edge ``edge`` at fraction ``t`` from its first end (in the
    frame of that corner in each of the edge's cells), numbered last."""
    topo = mesh.topology
    e = topo.edges
    a = int(e.verts[edge, 0])
    P, Q = (int(x) for x in e.cells[edge])
    pa, pb = (int(x) for x in e.pos[edge])
    Y = mesh.corner_positions()
    xv = mesh.vertices[a] + t * (Y[pb] - Y[pa])  # in the frame of a's vertex (image 0)
    v = mesh.n_vertices
    ind, img = mesh.indices.tolist(), mesh.images.tolist()
    at = [(pa + 1, img[pa])]  # P runs a -> b: after a
    if Q >= 0:  # Q runs b -> a: before a
        qa = next(k for k in range(mesh.offsets[Q], mesh.offsets[Q + 1]) if ind[k] == a)
        at.append((qa, img[qa]))
    for k, im in sorted(at, reverse=True):
        ind.insert(k, v)
        img.insert(k, list(im))
    sides = np.diff(mesh.offsets)
    np.add.at(sides, [c for c in (P, Q) if c >= 0], 1)  # (twice where P = Q: tiny boxes)
    return PolygonMesh(np.vstack([mesh.vertices, xv]), np.concatenate([[0], np.cumsum(sides)]),
                       np.array(ind), np.array(img) if mesh.periodic else None, mesh.box)


def _edge_degree(mesh):
    return mesh.topology.edge_degree


def _patch():
    import pathlib

    here = pathlib.Path(__file__).resolve().parents[1] / "meshes"
    return pm.io.read_mesh(here / "patch_from_labels.vtu")


@pytest.mark.parametrize("where", ["periodic, across the box", "open, interior", "open, boundary"])
def test_dissolving_a_point_put_on_an_edge_gives_the_mesh_back(where):
    if where.startswith("periodic"):
        mesh = pm.generate.voronoi(60, seed=3)
        e = mesh.topology.edges
        im = mesh.images
        # an edge whose two corners in its first cell lie in different periodic images
        edge = int(np.flatnonzero((im[e.pos[:, 0]] != im[e.pos[:, 1]]).any(axis=1))[0])
    else:
        mesh = _patch()
        e = mesh.topology.edges
        edge = int(np.flatnonzero((e.cells[:, 1] >= 0) == (where == "open, interior"))[0])
    two = insert_twofold(mesh, edge, 0.3)
    v = mesh.n_vertices
    assert _edge_degree(two)[v] == 2
    np.testing.assert_allclose(two.cell_areas(), mesh.cell_areas(), rtol=1e-12)
    back, recs = dissolve_twofold(two, [v])
    np.testing.assert_array_equal(back.offsets, mesh.offsets)
    np.testing.assert_array_equal(back.indices, mesh.indices)
    np.testing.assert_array_equal(back.images, mesh.images)
    np.testing.assert_allclose(back.corner_positions(), mesh.corner_positions(), atol=1e-12)
    P, Q = (int(x) for x in mesh.topology.edges.cells[edge])
    assert recs[0]["vertex"] == v and recs[0]["cells"] == (P, Q)
    L = mesh.edge_lengths()[edge]
    assert recs[0]["length"] == pytest.approx(0.3 * L, rel=1e-9)


def test_candidates_are_two_fold_vertices_at_short_edges_one_per_neighbourhood():
    mesh = pm.generate.voronoi(60, seed=3)
    edge = int(np.argmax(mesh.edge_lengths()))
    thr = 0.02 * float(np.mean(mesh.edge_lengths()))
    mid = insert_twofold(mesh, edge, 0.5)
    assert len(twofold_candidates(mid, thr)) == 0  # its edges are long
    v1 = mesh.n_vertices
    # a second point right next to the first end: its short edge is a candidate, and the first
    # point (its neighbour) is not dissolved in the same batch even when its edge is short too
    a = int(mesh.topology.edges.verts[edge, 0])
    e1 = mid.topology.edges
    edge_a = int(np.flatnonzero(((e1.verts == a) | (e1.verts == v1)).all(axis=1))[0])
    two = insert_twofold(mid, edge_a, 0.01 if e1.verts[edge_a, 0] == a else 0.99)
    v2 = mid.n_vertices
    np.testing.assert_array_equal(twofold_candidates(two, thr), [v2])
    np.testing.assert_array_equal(twofold_candidates(two, np.inf), [v2])
    # three-fold vertices at short edges are T1's, not these
    assert len(twofold_candidates(mesh, np.inf)) == 0


def test_a_cell_is_never_left_with_fewer_than_three_corners():
    """An open triangle: every corner is two-fold, none can go. An open square: one corner
    can, and then no second one (the count of corners left is updated within a batch; the
    opposite corner is no neighbour of the first). dissolve_twofold itself refuses a vertex
    of three edges and a removal that leaves a cell two corners."""
    tri = PolygonMesh(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([0, 3]),
                      np.arange(3))
    assert twofold_candidates(tri, np.inf).tolist() == []
    sq = PolygonMesh(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
                     np.array([0, 4]), np.arange(4))
    assert len(twofold_candidates(sq, np.inf)) == 1
    with pytest.raises(MeshError, match="fewer|corners"):
        dissolve_twofold(sq, [0, 2])
    mesh = pm.generate.voronoi(30, seed=2)
    with pytest.raises(MeshError, match="has 3 edges"):
        dissolve_twofold(mesh, [0])


def _spike_patch():
    """Open patch: cell P (vertices 0-8) with a spike 5-6-7 reaching down to y = -0.002, cell Q
    on the left (0 and 8 are three-fold). Vertex 1 is 0.01 below 0: the side 0-2 replacing it
    would cross the spike. Vertex 4 is 0.015 from corner 3 (both two-fold): harmless."""
    verts = np.array([[0, 0], [0, -0.01], [4, 0], [4, 2], [3.985, 2], [2.1, 2], [2, -0.002],
                      [1.9, 2], [0, 2.0], [-2, 2], [-2, 0]], dtype=float)
    return PolygonMesh(verts, np.array([0, 9, 13]), np.r_[np.arange(9), [0, 8, 9, 10]])


def test_a_dissolving_that_would_cross_another_side_is_not_made():
    """The vertex whose replacing side would cross its cell's spike is no candidate, the
    harmless one in the same cell still is, at every threshold from its edge's length up
    (each vertex is decided on its own: candidates grow with the threshold)."""
    from polymech.mesh.validate import self_intersections

    mesh = _spike_patch()
    assert self_intersections(mesh, mesh.corner_positions()) == []
    crossed, _ = dissolve_twofold(mesh, [1])  # made anyway: side 0-2 crosses the spike
    assert self_intersections(crossed, crossed.corner_positions()) != []
    for thr in (0.011, 0.016, 0.02, 0.1, np.inf):
        cand = twofold_candidates(mesh, thr).tolist()
        assert 1 not in cand
        assert bool({3, 4} & set(cand)) == (thr > 0.015)  # either end of edge 3-4
        new, _ = dissolve_twofold(mesh, cand)
        assert self_intersections(new, new.corner_positions()) == []
        assert (new.cell_areas() > 0).all()


def test_pending_and_apply_agree_on_two_fold_vertices():
    """Newton stops for an urgent change at a quarter of the T1 threshold and the driver then
    applies every change below the threshold: a change found at the smaller threshold is made
    (before: the bad vertex in the same cell hid the good one, 'T1/T2 transitions are due but
    none could be applied')."""
    from polymech.relaxation import RelaxOptions, topology
    from polymech.relaxation.state import State

    verts = np.array([[0, 0], [0, -0.01], [4, 0], [4, 2], [2.1, 2], [2, -0.002], [1.9, 2],
                      [0.005, 2], [0, 2.0], [-2, 2], [-2, 0]], dtype=float)
    mesh = PolygonMesh(verts, np.array([0, 9, 13]), np.r_[np.arange(9), [0, 8, 9, 10]])
    opts = RelaxOptions()
    st = State(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh, opts.box)
    assert topology.pending(st, opts, urgent=True)
    tlog = topology.TopologyLog()
    new = topology.apply(st, opts, tlog, {})
    assert new is not None and [r["vertex"] for r in tlog.twofold] == [7]
    rr = pm.relax(st.model, mesh, first_order="none")
    assert rr.status == "ok", rr.message


def test_a_dart_is_not_inverted_and_a_neighbour_is_not_cut():
    """Two more ways a straight side can break the tiling, both refused: the tip of a dart
    (the cell would turn clockwise) and a boundary corner whose replacing side would cut
    through a neighbouring cell reaching into the corner's triangle."""
    dart = PolygonMesh(np.array([[0.0, 0.0], [0.05, -0.3], [2.0, 0.0], [1.0, -0.12],
                                 [1.0, 1.0]]),
                       np.array([0, 4, 8]), np.array([0, 1, 2, 3, 0, 3, 2, 4]))
    assert (dart.cell_areas() > 0).all()
    flipped, _ = dissolve_twofold(dart, [1])
    assert flipped.cell_areas()[0] < 0  # what dissolving the tip would do
    assert 1 not in twofold_candidates(dart, np.inf).tolist()
    V = {"u": (0, 0), "v": (0.1, 0.5), "w": (4, 0), "p1": (4, 4), "p2": (0, 4),
         "t": (0.6, 0.2), "r1": (0.6, -1), "r2": (-2, -1), "r3": (-2, 4)}
    names = list(V)
    idx = {k: i for i, k in enumerate(names)}
    cells = ["u", "v", "w", "p1", "p2"], ["t", "u", "p2", "r3", "r2", "r1"]
    mesh = PolygonMesh(np.array([V[k] for k in names], dtype=float), np.array([0, 5, 11]),
                       np.array([idx[k] for k in cells[0] + cells[1]]))
    assert (mesh.cell_areas() > 0).all()
    assert idx["v"] not in twofold_candidates(mesh, np.inf).tolist()


def test_a_point_sliding_onto_its_neighbour_is_dissolved_not_a_singular_state():
    """A two-fold vertex at 0.4 % of an edge from its end: before, the relaxation slid it onto
    the end (`singular`: an edge of length 0 no T1 could take); now it is dissolved, the state
    is a true minimum of the tiling without it."""
    mesh = pm.generate.voronoi(60, seed=3)
    two = insert_twofold(mesh, int(np.argmax(mesh.edge_lengths())), 0.004)
    rr = pm.relax(pm.Model.vertex_model(two, 3.5, 1.0), two)
    assert rr.status == "ok", rr.message
    assert rr.counters["twofold_dissolved"] == 1
    assert "1 two-fold vertex(es) dissolved" in rr.message
    assert rr.mesh.n_vertices == 2 * rr.mesh.n_cells
    assert (_edge_degree(rr.mesh) == 3).all()
    assert rr.max_force < 1e-10 and rr.n_negative_modes == 0
    # no dissolving with the topology frozen: the old diagnosis, with T1 off
    frozen = pm.relax(pm.Model.vertex_model(two, 3.5, 1.0), two, t1=False)
    assert "twofold_dissolved" not in frozen.counters


def _watershed_labels(n, width, seed):
    """Touching labels the way a watershed of a noisy distance map makes them."""
    from scipy import ndimage as ndi

    filters = pytest.importorskip("skimage.filters")
    segmentation = pytest.importorskip("skimage.segmentation")
    rng = np.random.default_rng(seed)
    markers = np.zeros((width, width), dtype=np.int32)
    ij = rng.integers(0, width, size=(n, 2))
    markers[ij[:, 0], ij[:, 1]] = np.arange(1, n + 1)
    dist = ndi.distance_transform_edt(markers == 0)
    dist = filters.gaussian(dist + 2.0 * rng.normal(size=dist.shape), 1.5)
    return segmentation.watershed(dist, markers)


@pytest.mark.parametrize("seed", [1, 3])
def test_a_watershed_segmentation_relaxes_where_its_chain_points_slide(seed):
    """600 touching labels from a watershed (the default reading: no --edge-points): the mesh
    has interior two-fold vertices (cells bounded by one or two chains, polygons that needed
    points); these two seeds ended `singular` in 15-16 s (an edge ~1e-10 at one)."""
    from polymech.io.labels import image_to_mesh

    mesh, _ = image_to_mesh(_watershed_labels(600, 800, seed))
    topo = mesh.topology
    inner = np.ones(mesh.n_vertices, dtype=bool)
    inner[topo.boundary_vertices] = False
    assert ((_edge_degree(mesh) == 2) & inner).sum() >= 1
    mesh = mesh.scaled(1.0 / np.sqrt(np.mean(mesh.cell_areas())))
    rr = pm.relax(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh)
    assert rr.status == "ok", rr.message
    assert rr.counters["twofold_dissolved"] >= 1
    thr = 0.02 * float(np.mean(rr.mesh.edge_lengths()))
    assert len(twofold_candidates(rr.mesh, thr)) == 0
    res = pm.schur_moduli(rr.model, rr.mesh, reuse=rr.linear)
    assert res.ok and 0.03 < res.relaxed.G < 0.1



def test_per_edge_tension_stays_with_its_edge_and_the_merged_edge_takes_the_mean():
    """Per-edge Λ on a chain of two edges between the same two cells: a rebind to the same
    mesh keeps every value (before: both halves got the first one's), dissolving the chain
    point gives the merged edge the mean of its halves and every other edge its own value."""
    mesh = pm.generate.voronoi(30, seed=1)
    two = insert_twofold(mesh, int(np.argmax(mesh.edge_lengths())), 0.5)
    lam = np.linspace(0.1, 0.2, two.topology.edges.n)
    model = pm.Model.vertex_model(two, 3.7, 1.0, tension=lam)
    v = mesh.n_vertices
    halves = np.flatnonzero((two.topology.edges.verts == v).any(axis=1))
    assert lam[halves[0]] != lam[halves[1]]
    np.testing.assert_array_equal(model.rebind(two).term("tension").Lambda, lam)
    back, _ = dissolve_twofold(two, [v])
    kept = np.ones(two.n_vertices, dtype=bool)
    kept[v] = False
    vmap = np.where(kept, np.cumsum(kept) - 1, -1)
    new = np.asarray(model.rebind(back, vertex_map=vmap).term("tension").Lambda)
    old_key = {tuple(sorted(vmap[r])): lam[i] for i, r in enumerate(two.topology.edges.verts)}
    for i, r in enumerate(back.topology.edges.verts):
        key = tuple(sorted(r))
        if key in old_key:
            assert new[i] == old_key[key]
        else:  # the merged edge
            assert new[i] == pytest.approx(lam[halves].mean(), rel=1e-15)
    # and through a relaxation that dissolves it
    near = insert_twofold(mesh, int(np.argmax(mesh.edge_lengths())), 0.004)
    lam = np.linspace(0.05, 0.1, near.topology.edges.n)
    rr = pm.relax(pm.Model.vertex_model(near, 3.5, 1.0, tension=lam), near)
    assert rr.status == "ok" and rr.counters["twofold_dissolved"] == 1
    assert rr.model.term("tension").Lambda.shape == (rr.mesh.topology.edges.n,)


def test_a_boundary_edge_keeps_its_tension_through_a_boundary_t1_and_a_dissolve():
    """On an open patch: a boundary T1 moves an end of a cell's boundary edge (its vertex pair
    changes), and dissolving a boundary corner merges two boundary edges; where a cell has one
    boundary edge before and after, it keeps its tension, and the merged edge takes the mean
    of its halves (found by review: both fell to the mean of all edges)."""
    from polymech.energy import LineTension
    from polymech.mesh import changes

    mesh = _patch()
    topo = mesh.topology
    lam = np.random.default_rng(0).uniform(0.5, 1.5, topo.edges.n)
    pairs = lambda t: [tuple(x) for x in np.sort(t.edges.cells, axis=1).tolist()]  # noqa: E731
    checked = 0
    for k in changes.t1_candidates(mesh, np.inf)[:12]:
        if -1 not in changes.swap_cells(topo, k):
            continue
        new, recs = changes.t1(mesh, np.array([k]), 0.05 * mesh.edge_lengths().mean())
        if not recs:
            continue
        got = LineTension(lam).remap(topo, new.topology).Lambda
        op, npr = pairs(topo), pairs(new.topology)
        for i, p in enumerate(npr):
            if -1 in p and op.count(p) == 1 and npr.count(p) == 1:
                assert got[i] == lam[op.index(p)]
                checked += 1
    assert checked >= 10
    edge = int(np.flatnonzero(topo.edges.cells[:, 1] < 0)[0])
    two = insert_twofold(mesh, edge, 0.5)
    v = mesh.n_vertices
    lam = np.linspace(0.1, 0.2, two.topology.edges.n)
    halves = np.flatnonzero((two.topology.edges.verts == v).any(axis=1))
    back, _ = dissolve_twofold(two, [v])
    kept = np.ones(two.n_vertices, dtype=bool)
    kept[v] = False
    vmap = np.where(kept, np.cumsum(kept) - 1, -1)
    got = LineTension(lam).remap(two.topology, back.topology, vertex_map=vmap).Lambda
    merged = [i for i, r in enumerate(back.topology.edges.verts)
              if set(r) == {vmap[x] for x in two.topology.edges.verts[halves].ravel()} - {-1}]
    assert got[merged[0]] == pytest.approx(lam[halves].mean(), rel=1e-15)


def test_a_boundary_corner_is_kept_where_another_cell_reaches_into_its_triangle():
    """A reflex boundary corner v of cell c next to its ends u and w: dissolving it hands the
    triangle u-v-w to c, and a cell X (touching neither u nor w) reaches into it; refused."""
    V = np.array([[0, 0], [1.9, 0.3], [2, 0], [2, 1], [0, 1], [3, 0], [3, 1],
                  [0.6, -1], [1.4, -1], [1.4, -0.05], [1.0, 0.08], [0.6, -0.05]], dtype=float)
    polys = [[0, 1, 2, 3, 4], [2, 5, 6, 3], [7, 8, 9, 10, 11]]
    mesh = PolygonMesh(V, np.concatenate([[0], np.cumsum([len(p) for p in polys])]),
                       np.concatenate(polys))
    assert (mesh.cell_areas() > 0).all()
    assert _edge_degree(mesh)[1] == 2
    assert 1 not in twofold_candidates(mesh, np.inf).tolist()
    # without X the same corner may go
    alone = PolygonMesh(V[:7], np.array([0, 5, 9]), np.concatenate(polys[:2]))
    assert 1 in twofold_candidates(alone, 0.35).tolist()


def test_the_displacement_field_survives_a_dissolve(tmp_path):
    """The relaxation names the start-mesh id of every final vertex (``vertex_ids``, stored in
    the results file), so the exported displacement from the input mesh is there after a
    dissolve (before: dropped, the vertex counts differ) and points back to the input
    vertices' images."""
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from _export_helpers import read_vtu, vtk_arrays

    mesh = pm.generate.voronoi(60, seed=3)
    two = insert_twofold(mesh, int(np.argmax(mesh.edge_lengths())), 0.004)
    res = pm.compute_moduli(pm.Model.vertex_model(two, 3.5, 1.0), two)
    assert res.ok and res.relax.counters["twofold_dissolved"] == 1
    ids = res.relax.vertex_ids
    assert len(ids) == res.mesh.n_vertices == two.n_vertices - 1
    np.testing.assert_array_equal(ids, np.arange(two.n_vertices - 1))  # the inserted one went
    path = tmp_path / "r.h5"
    pm.write_results(path, res, input_mesh=two)
    back = pm.read_results(path)
    np.testing.assert_array_equal(back.relax.vertex_ids, ids)
    (rec,) = back.relax.twofold_events  # the record, through the file
    assert rec["vertex"] == two.n_vertices - 1 and rec["length"] < 0.01
    assert rec == res.relax.twofold_events[0]  # (tuples back as tuples)
    pm.export_vtk(path, tmp_path / "r.vtu")
    pts, _, _, pd, _, _ = vtk_arrays(read_vtu(tmp_path / "r.vtu"))
    X0 = pts[:, :2] - pd["displacement"][:, :2]
    s = np.linalg.solve(two.box.T, (X0 - two.vertices[ids[pd["vertex_id"]]]).T).T
    np.testing.assert_allclose(s, np.round(s), atol=1e-9)

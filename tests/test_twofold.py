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
    sides[[c for c in (P, Q) if c >= 0]] += 1
    return PolygonMesh(np.vstack([mesh.vertices, xv]), np.concatenate([[0], np.cumsum(sides)]),
                       np.array(ind), np.array(img) if mesh.periodic else None, mesh.box)


def _edge_degree(mesh):
    return np.bincount(mesh.topology.edges.verts.ravel(), minlength=mesh.n_vertices)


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
    mesh = pm.generate.voronoi(200, seed=2)
    tri = int(np.flatnonzero(mesh.topology.sides == 3)[0])
    corners = mesh.indices[mesh.offsets[tri]:mesh.offsets[tri + 1]]
    side = int(mesh.topology.edges.side[mesh.offsets[tri]])
    two = insert_twofold(mesh, side, 0.5)
    with pytest.raises(MeshError, match="fewer|corners"):
        dissolve_twofold(two, [mesh.n_vertices, int(corners[2])])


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


def test_a_dissolving_that_would_cross_another_side_is_not_made():
    """A jagged cell: the straight side replacing the kink at vertex 1 would cross another of
    its sides, so that vertex is kept out of a batch (the cell stays a simple polygon)."""
    from polymech.mesh.changes import _simple_after_dissolving
    from polymech.mesh.validate import self_intersections

    verts = np.array([[0.0, 0.0], [0.05, -1.0], [2.0, 0.2], [1.0, 0.05], [1.0, 1.0], [0.0, 1.0]])
    mesh = PolygonMesh(verts, np.array([0, 6]), np.arange(6))
    assert mesh.cell_areas()[0] > 0 and self_intersections(mesh, mesh.corner_positions()) == []
    crossed, _ = dissolve_twofold(mesh, [1])  # made anyway: side (0, 0)-(2, 0.2) crosses x = 1
    assert self_intersections(crossed, crossed.corner_positions()) != []
    assert _simple_after_dissolving(mesh, [1]).tolist() == []
    assert _simple_after_dissolving(mesh, [4]).tolist() == [4]
    for v in twofold_candidates(mesh, np.inf).tolist():
        new, _ = dissolve_twofold(mesh, [v])
        assert self_intersections(new, new.corner_positions()) == []

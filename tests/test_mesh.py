import numpy as np
import pytest

import polymech as pm
from polymech.errors import MeshError


@pytest.mark.parametrize("make", [
    lambda: pm.generate.hexagonal(4, 4),
    lambda: pm.generate.hexagonal(2, 1),
    lambda: pm.generate.tilted(6, 4, 0.37),
    lambda: pm.generate.phi_lattice(4, 2, 2.3, 0.8, 1.1),
    lambda: pm.generate.voronoi(50, seed=7),
])
def test_generated_meshes_tile_the_box(make):
    m = make().validate()
    assert m.periodic
    np.testing.assert_allclose(m.cell_areas().sum(), m.area(), rtol=1e-12)
    e = m.topology.edges
    assert (e.count == 2).all()
    assert (e.cells >= 0).all()
    # Euler characteristic of a torus: V - E + C = 0
    assert m.n_vertices - e.n + m.n_cells == 0


def test_hexagonal_is_regular_unit_area():
    m = pm.generate.hexagonal(6, 4)
    np.testing.assert_allclose(m.cell_areas(), 1.0, rtol=1e-14)
    np.testing.assert_allclose(m.cell_perimeters(), pm.meanfield.P_STAR, rtol=1e-14)
    np.testing.assert_allclose(m.edge_lengths(), pm.generate.HEX_SIDE, rtol=1e-13)
    assert m.n_vertices == 2 * m.n_cells == 48


def test_phi_lattice_geometry():
    phi, h, w = 2.2, 0.9, 1.2
    m = pm.generate.phi_lattice(4, 4, phi, h, w)
    np.testing.assert_allclose(m.cell_areas(), h * w, rtol=1e-13)
    l1 = w + 0.5 * h / np.tan(phi)
    l2 = 0.5 * h / np.sin(phi)
    np.testing.assert_allclose(m.cell_perimeters(), 2 * l1 + 4 * l2, rtol=1e-13)


def test_voronoi_reproducible_and_unit_mean_area():
    a = pm.generate.voronoi(40, seed=2)
    b = pm.generate.voronoi(40, seed=2)
    c = pm.generate.voronoi(40, seed=3)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert not np.array_equal(a.vertices, c.vertices[: len(a.vertices)]) or \
        a.n_vertices != c.n_vertices
    np.testing.assert_allclose(a.cell_areas().mean(), 1.0, rtol=1e-12)


def test_mesh_is_immutable_and_shares_topology():
    m = pm.generate.hexagonal(4, 2)
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 1.0
    with pytest.raises(Exception):
        m.box = None
    m2 = m.with_geometry(m.vertices * 1.1, m.box * 1.1)
    assert m2.topology is m.topology
    assert m.topology.edges is m2.topology.edges  # cached once


def test_buckets_cover_all_cells():
    m = pm.generate.voronoi(60, seed=1)
    cells = np.concatenate([b.cells for b in m.topology.buckets])
    assert sorted(cells) == list(range(m.n_cells))
    for b in m.topology.buckets:
        assert b.pos.shape == (len(b.cells), b.k)
        np.testing.assert_array_equal(b.verts, m.indices[b.pos])


def test_from_polygons_merges_and_orients():
    # two unit squares sharing an edge, one given clockwise
    sq1 = [[0, 0], [1, 0], [1, 1], [0, 1]]
    sq2 = [[1, 0], [1, 1], [2, 1], [2, 0]]  # clockwise
    m = pm.PolygonMesh.from_polygons([sq1, sq2]).validate()
    assert m.n_vertices == 6
    np.testing.assert_allclose(m.cell_areas(), [1, 1])
    assert len(m.topology.boundary_vertices) == 6


def _square_patch():
    v = [[0, 0], [1, 0], [1, 1], [0, 1]]
    return np.array(v, dtype=float)


@pytest.mark.parametrize("kind, build, match", [
    ("few corners", lambda: pm.PolygonMesh([[0, 0], [1, 0]], [0, 2], [0, 1]), "fewer than 3"),
    ("clockwise", lambda: pm.PolygonMesh(_square_patch(), [0, 4], [0, 3, 2, 1]), "negative"),
    ("repeated", lambda: pm.PolygonMesh(_square_patch(), [0, 5], [0, 1, 2, 2, 3]), "repeats"),
    ("nan", lambda: pm.PolygonMesh([[0, 0], [1, 0], [np.nan, 1]], [0, 3], [0, 1, 2]), "NaN"),
    ("dangling", lambda: pm.PolygonMesh(np.vstack([_square_patch(), [5, 5]]), [0, 4],
                                        [0, 1, 2, 3]), "dangling"),
    ("bad index", lambda: pm.PolygonMesh(_square_patch(), [0, 4], [0, 1, 2, 7]), "does not exist"),
    ("bowtie", lambda: pm.PolygonMesh([[0, 0], [1, 1], [1, 0], [0, 1]], [0, 4], [0, 1, 2, 3]),
     "self-intersecting|area"),
    ("box det", lambda: pm.PolygonMesh(_square_patch(), [0, 4], [0, 1, 2, 3],
                                       box=[[0, 1], [1, 0]]), "determinant"),
    ("cell data", lambda: pm.PolygonMesh(_square_patch(), [0, 4], [0, 1, 2, 3],
                                         cell_data={"K": [1.0, 2.0]}), "length"),
    ("not tiling", lambda: pm.PolygonMesh(_square_patch(), [0, 4], [0, 1, 2, 3],
                                          box=[[2, 0], [0, 2]]), "tile"),
])
def test_validate_names_the_problem(kind, build, match):
    with pytest.raises(MeshError, match=match):
        build().validate()


def test_validate_three_cells_on_an_edge():
    v = np.array([[0, 0], [1, 0], [0.5, 1], [0.5, -1], [0.5, 2]], dtype=float)
    # edge (0,1) used by three triangles
    m = pm.PolygonMesh(v, [0, 3, 6, 9], [0, 1, 2, 1, 0, 3, 0, 1, 4])
    with pytest.raises(MeshError, match="more than two|same direction"):
        m.validate()


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_voronoi_of_a_handful_of_cells_tiles_its_box(n):
    """A few seeds need copies beyond the first ring (the margin exceeds the box): every
    seed gives a valid periodic tiling of area n."""
    for seed in range(20):
        m = pm.generate.voronoi(n, seed=seed)
        m.validate()
        assert m.n_cells == n and abs(m.cell_areas().sum() - n) < 1e-9


def test_voronoi_cells_follow_a_morton_curve():
    """Cells are numbered along the Z-order curve of their seeds: consecutive cells are close
    (mean centroid distance of consecutive ids about one spacing, against ~0.5 L at random)."""
    from polymech.generate.voronoi import z_order

    m = pm.generate.voronoi(400, seed=2)
    c = np.mod(m.cell_centroids() @ np.linalg.inv(m.box), 1.0) @ m.box
    d = np.linalg.norm(np.diff(c, axis=0), axis=1)
    assert np.median(d) < 2.0  # unit mean area: spacing ~1, box side 20
    with pytest.raises(pm.errors.ParameterError):
        z_order(np.zeros((1, 2)), bits=33)


def _segments_cross(p, p2, q, q2):
    """Reference: proper crossing of segments p–p2 and q–q2 (endpoints strictly on
    opposite sides of each other's line), one pair at a time."""
    def o(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return o(p, p2, q) * o(p, p2, q2) < 0 and o(q, q2, p) * o(q, q2, p2) < 0


def test_side_crossings_agree_with_a_pairwise_segment_test():
    """The vectorized crossing test (gathers, products of orientations) against a per-pair
    reference on perturbed Voronoi cells, folded ones among them."""
    import polymech as pm
    from polymech.mesh.validate import side_crossings, self_intersections

    mesh = pm.generate.voronoi(150, seed=4)
    rng = np.random.default_rng(0)
    L = float(mesh.edge_lengths().mean())
    y = mesh.corner_positions() + 0.35 * L * rng.standard_normal((mesh.offsets[-1], 2))
    n_cross = 0
    for b, cross, i, j in side_crossings(mesh, y):
        k = b.k
        for r, c in enumerate(b.cells):
            Y = y[mesh.offsets[c]:mesh.offsets[c + 1]]
            for s, (a, d) in enumerate(zip(i, j)):
                ref = _segments_cross(Y[a], Y[(a + 1) % k], Y[d], Y[(d + 1) % k])
                assert bool(cross[r, s]) == ref, (c, a, d)
                n_cross += ref
    assert n_cross > 10  # the perturbation folds cells: the comparison has crossings
    assert self_intersections(mesh, y)
    assert not self_intersections(mesh, mesh.corner_positions())

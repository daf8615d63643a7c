"""Higher-order vertices (four or more cells at one vertex: a mesh from another tool, a rosette,
a square lattice) are split where a split lowers the energy; otherwise a relaxation finds the
minimum of a tissue with those junctions frozen (no T1 takes an edge at them)."""

import numpy as np
import pytest

import polymech as pm
from polymech.energy import AreaElasticity, LineTension
from polymech.mesh import PolygonMesh
from polymech.mesh.splits import (higher_order_vertices, split_options, split_vertices,
                                  vertex_ring)
from polymech.relaxation import RelaxOptions
from polymech.relaxation.state import State
from polymech.relaxation.topology import TopologyLog, resolve_vertices


def contract(mesh, edges):
    """``mesh`` with each interior edge of ``edges`` shrunk to its midpoint (a vertex of the
    two cells of the edge, less one corner each, and the others around its ends); vertices
    renumbered by :meth:`PolygonMesh.from_corners`."""
    topo = mesh.topology
    e = topo.edges
    Y = mesh.corner_positions().copy()
    shift = {}
    for k in edges:
        a, b = (int(x) for x in e.verts[k])
        pa, pb = (int(x) for x in e.pos[k])
        d = Y[pb] - Y[pa]  # the edge, a -> b, unwrapped
        shift[a], shift[b] = 0.5 * d, -0.5 * d
    for p, v in enumerate(mesh.indices.tolist()):
        if v in shift:
            Y[p] = Y[p] + shift[v]
    polys = []
    for c in range(mesh.n_cells):
        P = Y[mesh.offsets[c]:mesh.offsets[c + 1]]
        keep = np.linalg.norm(P - np.roll(P, 1, axis=0), axis=1) > 1e-12
        polys.append(P[keep])
    return PolygonMesh.from_polygons(polys, box=mesh.box)


def _separated_edges(mesh, n, seed=1):
    """``n`` interior edges with trivalent ends between cells of five sides or more, no two
    with ends in a common cell."""
    topo = mesh.topology
    e = topo.edges
    sides = np.diff(mesh.offsets)
    off, vcells = topo.vertex_cells
    used = np.zeros(mesh.n_cells, dtype=bool)
    out = []
    for k in np.random.default_rng(seed).permutation(e.n).tolist():
        a, b = (int(x) for x in e.verts[k])
        ring = np.union1d(vcells[off[a]:off[a + 1]], vcells[off[b]:off[b + 1]])
        if (topo.edge_degree[[a, b]] != 3).any() or (sides[e.cells[k]] < 5).any():
            continue
        if used[ring].any():
            continue
        # the neighbours' rings too, so that the contracted vertices share no cell
        used[ring] = True
        out.append(k)
        if len(out) == n:
            break
    return out


def square_lattice(n, jitter=0.0, seed=0):
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float)
             for i in range(n) for j in range(n)]
    mesh = PolygonMesh.from_polygons(polys, box=np.array([[n, 0.0], [0.0, n]]))
    if jitter:
        rng = np.random.default_rng(seed)
        mesh = mesh.with_geometry(mesh.vertices + jitter * rng.standard_normal((mesh.n_vertices, 2)))
    return mesh


def _degrees(mesh):
    return np.bincount(mesh.topology.edge_degree, minlength=7)


def test_ring_and_options():
    mesh = square_lattice(3)
    v = 4  # any vertex of the lattice: four cells, four edges
    pos, dirs = vertex_ring(mesh, v)
    assert len(pos) == 4
    ang = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0])) % 360
    steps = np.diff(np.concatenate([ang, ang[:1] + 360]))
    np.testing.assert_allclose(steps, 90.0, atol=1e-9)  # counter-clockwise, one edge each
    assert split_options(4) == [(0, 2), (1, 3)]
    assert len(split_options(5)) == 5 and len(split_options(6)) == 9
    assert set(higher_order_vertices(mesh).tolist()) == set(range(mesh.n_vertices))
    assert len(higher_order_vertices(pm.generate.voronoi(50, seed=1))) == 0


@pytest.mark.parametrize("option", [0, 1])
def test_split_of_a_square_lattice_vertex(option):
    mesh = square_lattice(4)
    v = int(np.flatnonzero(np.all(np.abs(mesh.vertices) < 1e-12, axis=1))[0])  # at the box corner
    pos, _ = vertex_ring(mesh, v)
    i, j = split_options(4)[option]
    ring = mesh.topology.cell_of_corner[pos]
    new, recs = split_vertices(mesh, [(v, i, j)], 0.1)
    new.validate()
    r = recs[0]
    assert r["valid"] and r["pair"] == (int(ring[i]), int(ring[j]))
    assert new.n_vertices == mesh.n_vertices + 1 and r["new_vertex"] == mesh.n_vertices
    sides = np.diff(new.offsets)
    assert sides[ring[i]] == 5 and sides[ring[j]] == 5 and (sides == 4).sum() == 14
    assert abs(new.cell_areas().sum() - 16.0) < 1e-12  # the box is tiled still
    e = new.topology.edges
    k = np.flatnonzero(np.sort(e.verts, axis=1).tolist() == np.sort([v, r["new_vertex"]]))
    k = [q for q in range(e.n) if set(e.verts[q].tolist()) == {v, r["new_vertex"]}]
    assert len(k) == 1
    assert set(e.cells[k[0]].tolist()) == set(r["pair"])
    assert abs(new.edge_lengths()[k[0]] - 0.1) < 1e-12
    assert _degrees(new)[3] == 2 and _degrees(new)[4] == mesh.n_vertices - 1


def test_a_contracted_edge_splits_back():
    """Contract an edge of a relaxed tissue to a four-fold vertex: the split that lowers the
    energy most puts the edge back between the same two cells."""
    mesh = pm.generate.voronoi(100, seed=4)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    rr = pm.relax(model, mesh)
    base = rr.mesh
    k = _separated_edges(base, 1)[0]
    pair = set(base.topology.edges.cells[k].tolist())
    m4 = contract(base, [k])
    assert _degrees(m4)[4] == 1
    st = State(pm.Model.vertex_model(m4, 3.5, 1.0), m4, True)
    tlog = TopologyLog()
    new = resolve_vertices(st, RelaxOptions(), tlog, {})
    assert new is not None and len(tlog.splits) == 1 and not tlog.kept
    assert set(tlog.splits[0]["pair"]) == pair
    assert tlog.splits[0]["energy_change"] < 0
    # the decision's energy change is the model's total energy change
    e0 = st.model.energy(m4)
    assert abs(new.model.energy(new.mesh) - e0 - tlog.splits[0]["energy_change"]) < 1e-10 * e0
    assert _degrees(new.mesh)[4] == 0


def test_relaxing_a_tissue_with_fourfold_vertices_splits_them():
    mesh = pm.generate.voronoi(400, seed=7)
    rr = pm.relax(pm.Model.vertex_model(mesh, 3.5, 1.0), mesh)
    m4 = contract(rr.mesh, _separated_edges(rr.mesh, 20))
    assert _degrees(m4)[4] == 20
    model = pm.Model.vertex_model(m4, 3.5, 1.0)
    frozen = pm.relax(model, m4, split_vertices=False)  # the junctions frozen
    assert frozen.status == pm.Status.OK and _degrees(frozen.mesh)[4] == 20
    out = pm.relax(model, m4)
    assert out.status == pm.Status.OK, out.message
    assert out.n_negative_modes == 0 and out.max_force <= 1e-10
    assert _degrees(out.mesh)[4] == 0 and _degrees(out.mesh)[3] == out.mesh.n_vertices
    assert out.counters["vertices_split"] == 20 and "vertices_kept" not in out.counters
    assert "20 vertex split(s)" in out.message
    assert out.energy < frozen.energy - 1e-3
    # each new vertex names the input vertex it came from
    assert len(out.vertex_ids) == out.mesh.n_vertices
    assert np.bincount(out.vertex_ids, minlength=m4.n_vertices).max() == 2
    assert set(np.flatnonzero(np.bincount(out.vertex_ids) == 2)) \
        == set(np.flatnonzero(_degrees_per_vertex(m4) == 4))


def _degrees_per_vertex(mesh):
    return mesh.topology.edge_degree


def test_a_square_lattice_relaxes_to_three_fold_vertices():
    mesh = square_lattice(10, jitter=0.02)
    out = pm.relax(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh)
    assert out.status == pm.Status.OK, out.message
    assert out.counters["vertices_split"] == 100
    assert _degrees(out.mesh)[3] == out.mesh.n_vertices == 200
    assert out.n_negative_modes == 0
    res = pm.schur_moduli(out.model, out.mesh, reuse=out.linear)
    assert res.status == pm.Status.OK and res.relaxed.G > 0


def test_five_fold_vertex_splits_twice():
    mesh = pm.generate.voronoi(100, seed=2)
    rr = pm.relax(pm.Model.vertex_model(mesh, 3.5, 1.0), mesh)
    base = rr.mesh
    # two edges at one vertex a: a, b, c merge into one vertex of five edges
    topo = base.topology
    e = topo.edges
    sides = np.diff(base.offsets)
    for a in range(base.n_vertices):
        ks = np.flatnonzero((e.verts == a).any(axis=1))
        cells = np.unique(e.cells[ks])
        if (sides[cells] >= 6).all():
            break
    m5 = contract(base, ks[:1])
    m5b = None
    # the merged vertex has four edges; contract one more of its edges
    v4 = int(np.flatnonzero(m5.topology.edge_degree == 4)[0])
    e5 = m5.topology.edges
    k2 = int(np.flatnonzero((e5.verts == v4).any(axis=1))[0])
    m5b = contract(m5, [k2])
    assert _degrees(m5b)[5] == 1
    out = pm.relax(pm.Model.vertex_model(m5b, 3.5, 1.0), m5b)
    assert out.status == pm.Status.OK, out.message
    assert out.counters["vertices_split"] == 2
    assert _degrees(out.mesh)[3] == out.mesh.n_vertices


def _stable_fourfold():
    """A relaxed tissue with one contracted edge, whose four edges at the vertex have a small
    line tension and every other edge a large one: a split's new edge takes the mean tension
    (a T1's rule) and costs more than the vertex's edges gain."""
    mesh = pm.generate.voronoi(100, seed=4)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    base = pm.relax(model, mesh).mesh
    m4 = contract(base, _separated_edges(base, 1))
    v = int(np.flatnonzero(m4.topology.edge_degree == 4)[0])
    e = m4.topology.edges
    lam = np.full(e.n, 0.2)
    lam[(e.verts == v).any(axis=1)] = 0.001
    terms = [AreaElasticity(1.0, 1.0), LineTension(lam)]
    return pm.Model(m4, terms), m4, v


def test_a_stable_fourfold_vertex_is_kept():
    model, m4, v = _stable_fourfold()
    balanced = pm.relax(model, m4, split_vertices=False)  # the vertex at force balance
    assert balanced.status == pm.Status.OK
    tlog = TopologyLog()
    st = State(balanced.model, balanced.mesh, True)
    assert resolve_vertices(st, RelaxOptions(), tlog, {}) is None
    assert list(tlog.kept) == [v] and not tlog.splits
    out = pm.relax(model, m4)
    assert out.status == pm.Status.OK, out.message
    assert out.counters["vertices_kept"] == 1 and "vertices_split" not in out.counters
    assert "1 vertex(es) of four or more cells kept" in out.message
    assert _degrees(out.mesh)[4] == 1


def test_no_split_with_the_topology_frozen():
    mesh = square_lattice(4, jitter=0.02)
    out = pm.relax(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh, t1=False)
    assert "vertices_split" not in out.counters
    assert _degrees(out.mesh)[4] == 16

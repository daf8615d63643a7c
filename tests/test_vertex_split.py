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

from _lattices import square_lattice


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
    rec = tlog.splits[0]
    assert set(rec["pair"]) == pair and rec["slope"] < 0
    assert _degrees(new.mesh)[4] == 0
    # the slope is the steepest first-order change of the total energy over the splits and
    # the directions of the new edge (36 directions, each split, ℓ = 1e-7 x the mean edge)
    v = rec["vertex"]
    ell = 1e-7 * float(np.mean(m4.edge_lengths()))
    e0 = st.model.energy(m4)
    slopes = []
    for i, j in split_options(4):
        for a in np.linspace(0, 2 * np.pi, 36, endpoint=False):
            m, _ = split_vertices(m4, [(v, i, j)], ell, np.array([[np.cos(a), np.sin(a)]]))
            slopes.append((st.model.rebind(m, vertex_map=np.arange(m4.n_vertices)).energy(m)
                           - e0) / ell)
    assert min(slopes) >= rec["slope"] - 1e-4 * abs(rec["slope"])
    assert min(slopes) <= rec["slope"] + 0.02 * abs(rec["slope"])  # (10° steps: cos 5° off)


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


def test_vertices_at_zero_tension_are_kept():
    """p0 = 4.1 > 4: the squares reach their preferred perimeter (energy 0, every tension
    zero), and no split changes the energy at first order: all four-fold vertices kept."""
    mesh = square_lattice(4, jitter=0.02)
    out = pm.relax(pm.Model.vertex_model(mesh, 4.1, 1.0), mesh)
    assert out.status == pm.Status.OK, out.message
    assert out.energy < 1e-15
    assert out.counters["vertices_kept"] == 16 and "vertices_split" not in out.counters
    assert "16 vertex(es) of four or more cells kept" in out.message
    assert len(out.kept_vertices) == 16 and all(len(r) == 4 for r in out.kept_vertices)
    tlog = TopologyLog()
    assert resolve_vertices(State(out.model, out.mesh, True), RelaxOptions(), tlog, {}) is None
    assert len(tlog.kept) == 16


@pytest.mark.parametrize("p0", [3.8, 3.9, 3.95])
def test_near_the_transition_small_tensions_still_split(p0):
    """Near p0 = 4 the tensions are small: a split at a T1's new edge length costs energy
    before the neighbours relax (the O(ℓ²) part), but the first-order slope is negative and
    the vertex is unstable. Decided by the slope, every vertex splits and the tissue relaxes
    far below the frozen-junction minimum (review: with the finite-length rule all 100 were
    kept at p0 = 3.9, E 0.098)."""
    mesh = square_lattice(10, jitter=0.02)
    model = pm.Model.vertex_model(mesh, p0, 1.0)
    out = pm.relax(model, mesh)
    frozen = pm.relax(model, mesh, split_vertices=False)
    assert out.status == pm.Status.OK, out.message
    assert out.counters["vertices_split"] == 100 and "vertices_kept" not in out.counters
    assert out.energy < 0.5 * frozen.energy


def test_a_split_by_per_edge_tensions_goes_along_the_force():
    """Unequal line tensions at a four-fold vertex: the steepest split pulls the new edge
    along the force of v1's sector, not along the plain sum of its edge directions (review:
    a lattice with one column of vertical edges at Λ = 0 kept its vertices, ΔE +5.4e-3 along
    the edge sum, −3.6e-3 along x). The new edge takes the mean Λ of the vertex's edges."""
    n = 4
    mesh = square_lattice(n)
    e = mesh.topology.edges
    d = mesh.corner_positions()[e.pos[:, 1]] - mesh.corner_positions()[e.pos[:, 0]]
    x0 = mesh.vertices[e.verts[:, 0], 0]
    lam = np.ones(e.n)
    lam[(np.abs(d[:, 0]) < 1e-9) & (np.abs(x0 - 2.0) < 1e-9)] = 0.0  # vertical edges at x = 2
    model = pm.Model(mesh, [AreaElasticity(1.0, 1.0), LineTension(lam)])
    ev = model.evaluate(mesh, order=1)
    assert np.abs(ev.gradient).max() < 1e-12  # balanced as it is
    tlog = TopologyLog()
    new = resolve_vertices(State(model, mesh, True), RelaxOptions(), tlog, {})
    assert new is not None
    at2 = {r["vertex"] for r in tlog.splits if abs(mesh.vertices[r["vertex"], 0] - 2.0) < 1e-9}
    assert len(at2) == n  # the column of vertices with a tensionless edge pair splits
    ne = new.mesh.topology.edges
    got = new.model.term("tension").Lambda
    for r in tlog.splits:
        k = [q for q in range(ne.n) if set(ne.verts[q].tolist()) == {r["vertex"], r["new_vertex"]}]
        ring = (e.verts == r["vertex"]).any(axis=1)
        assert got[k[0]] == pytest.approx(lam[ring].mean())


def test_no_split_with_the_topology_frozen():
    mesh = square_lattice(4, jitter=0.02)
    out = pm.relax(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh, t1=False)
    assert "vertices_split" not in out.counters
    assert _degrees(out.mesh)[4] == 16


def test_a_split_whose_steepest_direction_folds_a_cell_takes_an_allowed_one():
    """Per-cell A0 spread over [0.5, 1.5]: at some vertices the steepest direction −G/|G|
    lies where a split folds a cell at any length. The split goes along the best direction it
    allows instead, and a vertex next to such a one is not blocked with it (second review:
    2 of 16 kept although unstable, slope −0.062)."""
    rng = np.random.default_rng(1)
    sq = square_lattice(4, jitter=0.03, seed=2)
    model = pm.Model(sq, [AreaElasticity(1.0, rng.uniform(0.5, 1.5, sq.n_cells)),
                          pm.energy.PerimeterElasticity(1.0, 3.7)])
    out = pm.relax(model, sq)
    assert out.status == pm.Status.OK, out.message
    assert out.counters["vertices_split"] == 16
    assert "vertices_kept" not in out.counters and "vertices_unsplittable" not in out.counters
    assert _degrees(out.mesh)[3] == out.mesh.n_vertices


def test_a_stiff_block_at_zero_tension_is_not_split():
    """p0 = 4.1 on 20 × 20 squares with a 2 × 2 block of cells 10⁴ × stiffer: the state reaches zero energy, no
    split can lower it. The probes' O(ℓ) remainder, large at the stiff cells, is extrapolated
    away and the threshold is the vertex's cells' own scale (second review: a split there,
    then 32 T1s back and forth and `not_converged`)."""
    n = 20
    K = np.ones(n * n)
    K[[9 * n + 9, 9 * n + 10, 10 * n + 9, 10 * n + 10]] = 1e4
    sq = square_lattice(n, jitter=0.05, seed=0)
    model = pm.Model(sq, [AreaElasticity(K, 1.0), pm.energy.PerimeterElasticity(K.copy(), 4.1)])
    out = pm.relax(model, sq)
    assert out.status == pm.Status.OK, out.message
    assert "vertices_split" not in out.counters and out.counters["vertices_kept"] == n * n
    assert out.n_t1 == 0 and out.energy < 1e-15


def test_an_unstable_vertex_whose_splits_all_fold_is_said(monkeypatch):
    """Where every split tried folds a cell (here forced: the candidates point into the cells
    of the other new vertex), the vertex stays, is counted as unsplittable and named — not
    reported as stable."""
    from polymech.relaxation import topology as topo_mod

    real = topo_mod._candidates

    def folding(T, G, dirs, i, j):
        out = real(T, G, dirs, i, j)
        # into v2's first cell: the bisector of edges j and j + 1, v1 moving there
        d = len(dirs)
        into = dirs[j] + dirs[(j + 1) % d]
        into = into / np.linalg.norm(into)
        return [(s, into) for s, _ in out]

    monkeypatch.setattr(topo_mod, "_candidates", folding)
    mesh = square_lattice(4, jitter=0.02)
    out = pm.relax(pm.Model.vertex_model(mesh, 3.6, 1.0), mesh)
    assert out.counters["vertices_unsplittable"] == 16 and "vertices_split" not in out.counters
    assert "16 vertex(es) of four or more cells left unsplit" in out.message
    assert "every split tried folds a cell" in out.message
    assert _degrees(out.mesh)[4] == 16


def _patch_with_boundary_fourfold(n=3):
    """The 60-cell label patch (unit mean area) with ``n`` interior edges that end on the
    boundary shrunk: boundary vertices where three cells meet the outside."""
    from pathlib import Path

    m = pm.io.read_mesh(Path(__file__).resolve().parents[1] / "meshes" / "patch_from_labels.vtu")
    m = m.scaled(1.0 / np.sqrt(np.mean(m.cell_areas())))
    topo = m.topology
    e = topo.edges
    bnd = np.zeros(m.n_vertices, dtype=bool)
    bnd[topo.boundary_vertices] = True
    deg = topo.edge_degree
    ks = [k for k in range(e.n) if e.cells[k, 1] >= 0 and bnd[e.verts[k]].sum() == 1
          and (deg[e.verts[k]] == 3).all()]
    return contract(m, ks[0:21:10][:n])


def test_boundary_vertex_splits_into_the_tissue_or_along_the_boundary():
    m4 = _patch_with_boundary_fourfold()
    hv = higher_order_vertices(m4)
    assert len(hv) == 3 and (m4.topology.edge_degree[hv] == 4).all()
    v = int(hv[0])
    pos, dirs = vertex_ring(m4, v)
    assert len(pos) == 3 and len(dirs) == 4  # three cells and the outside
    for (i, j), outside in zip(split_options(4), (False, True)):
        new, (rec,) = split_vertices(m4, [(v, i, j)], 0.03)
        new.validate()
        assert rec["valid"] and (-1 in rec["pair"]) == outside
        e = new.topology.edges
        k = [q for q in range(e.n) if set(e.verts[q].tolist()) == {v, rec["new_vertex"]}]
        assert len(k) == 1 and (e.cells[k[0], 1] < 0) == outside  # a boundary edge or not
        assert (new.topology.edge_degree <= 3).sum() == new.n_vertices - 2


def test_a_patch_relaxes_its_boundary_fourfold_vertices_apart():
    m4 = _patch_with_boundary_fourfold()
    model = pm.Model.vertex_model(m4, 3.6, 1.0)
    out = pm.relax(model, m4)
    frozen = pm.relax(model, m4, split_vertices=False)
    assert out.status == pm.Status.OK and frozen.status == pm.Status.OK, out.message
    assert out.counters["vertices_split"] == 3
    assert (out.mesh.topology.edge_degree <= 3).all()
    assert out.energy < frozen.energy - 0.05

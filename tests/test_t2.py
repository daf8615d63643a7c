"""T2 transitions (issue 10): a shrinking cell is removed, counted, its id recorded; a polygon
squeezed flat with finite edges is first reduced to a triangle by T1s; the tiling stays valid
(cell areas sum to the box area, every check passes); with T2 off the state is `collapsed` and
names the cell."""

import numpy as np
import pytest

import polymech as pm
from polymech.mesh.validate import validate
from polymech.relaxation.options import RelaxOptions
from polymech.relaxation.state import State
from polymech.relaxation import topology


def _box_area(mesh):
    return abs(float(np.linalg.det(mesh.box)))


def _valid(mesh):
    validate(mesh)
    a = mesh.cell_areas()
    assert (a > 0).all()
    assert a.sum() == pytest.approx(_box_area(mesh), rel=1e-12)


def _flatten(mesh, c, factor):
    """Cell ``c`` squashed onto its long axis (its width × ``factor``), neighbours following."""
    lo, hi = mesh.offsets[c], mesh.offsets[c + 1]
    Y = mesh.corner_positions()[lo:hi]
    cen = Y.mean(axis=0)
    w, V = np.linalg.eigh(np.cov((Y - cen).T))
    long, short = V[:, 1], V[:, 0]
    d = Y - cen
    Yn = cen + np.outer(d @ long, long) + factor * np.outer(d @ short, short)
    verts = mesh.vertices.copy()
    verts[mesh.indices[lo:hi]] += Yn - Y
    return mesh.with_geometry(verts)


def _small_polygon(mesh, k):
    sides, a = mesh.topology.sides, mesh.cell_areas()
    cand = np.flatnonzero(sides == k)
    return int(cand[np.argmin(a[cand])])


@pytest.mark.parametrize("k", [4, 5])
def test_squeezed_polygon_is_reduced_to_a_triangle_and_removed(k):
    mesh0 = pm.generate.voronoi(300, seed=4)
    c = _small_polygon(mesh0, k)
    mesh = _flatten(mesh0, c, 1e-4)
    assert mesh.cell_areas()[c] < 1e-3 * mesh.cell_areas().mean()  # a sliver, edges finite
    _valid(mesh)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    opts = RelaxOptions()
    tlog = topology.TopologyLog()
    state = State(model, mesh, True)
    assert topology.pending(state, opts, urgent=True)
    new = topology.apply(state, opts, tlog, {})
    squeeze = [r for r in tlog.t1 if r.get("squeeze") == c]
    assert len(squeeze) == k - 3
    assert [r["cell"] for r in tlog.t2] == [c]
    assert new.mesh.n_cells == mesh.n_cells - 1 and c not in new.cell_ids
    assert new.mesh.n_vertices == mesh.n_vertices - 2
    _valid(new.mesh)
    for r in squeeze:
        assert np.isfinite(r["energy_change"])
    # the squeezing swaps alone: their energy changes (from the four cells of each swap) sum
    # to the whole tissue's
    tlog = topology.TopologyLog()
    sq_mesh, sq_model, changed = topology._squeeze(mesh, model, opts, tlog,
                                                   np.arange(mesh.n_cells))
    assert changed and len(tlog.t1) == k - 3
    assert sq_mesh.topology.sides[c] == 3
    dE = sq_model.energy(sq_mesh) - model.energy(mesh)
    assert abs(sum(r["energy_change"] for r in tlog.t1) - dE) <= 1e-12 * abs(model.energy(mesh))


def test_a_squeezed_polygon_whose_area_grows_is_still_reduced_to_a_triangle():
    """The polygons to squeeze are decided once per topology step: this heptagon's first
    swap lets its area grow to 4e-3 of the mean, past the T2 area (1e-3), and it is still
    taken down to a triangle (4 swaps), as a 10⁴-cell relaxation needs (re-deciding after
    each swap left an 8-gon at 7 sides there and changed the whole path)."""
    mesh0 = pm.generate.voronoi(300, seed=3)
    c = _small_polygon(mesh0, 7)
    mesh = _flatten(mesh0, c, 1e-3)
    opts = RelaxOptions()
    assert mesh.cell_areas()[c] < opts.t2_area * mesh.cell_areas().mean()
    tlog = topology.TopologyLog()
    new, _, changed = topology._squeeze(mesh, pm.Model.vertex_model(mesh, 3.5, 1.0), opts,
                                        tlog, np.arange(mesh.n_cells))
    assert changed and [r["squeeze"] for r in tlog.t1] == [c] * 4
    assert new.topology.sides[c] == 3
    validate(new)


def test_relaxation_with_t2_keeps_books_and_parameters():
    """A cell that wants to vanish (A0 → 0, P0 = 0) shrinks, loses sides by T1s, is removed by
    T2; the survivors keep their own parameters; the result is a force-balanced tiling."""
    mesh = pm.generate.voronoi(120, seed=2)
    c = _small_polygon(mesh, 5)
    n = mesh.n_cells
    K = np.linspace(0.8, 1.2, n)
    A0 = np.ones(n)
    P0 = np.full(n, 3.5)
    A0[c], P0[c] = 1e-6, 0.0
    model = pm.Model.vertex_model(mesh, K=K, A0=A0, Gamma=1.0, P0=P0)
    rr = pm.relax(model, mesh)
    assert rr.status == "ok", rr.message
    assert rr.n_t2 == len(rr.t2_cells) == len(rr.t2_events) >= 1
    assert c in rr.t2_cells.tolist()
    assert rr.mesh.n_cells == n - rr.n_t2
    kept = rr.cell_ids
    assert len(kept) == rr.mesh.n_cells and not set(kept) & set(rr.t2_cells.tolist())
    np.testing.assert_array_equal(rr.model.cell_parameters()["K"], K[kept])
    assert rr.max_force <= 1e-10
    _valid(rr.mesh)
    # the vertices: two of each removed triangle's three are gone, the first stays, the others
    # keep their order (a T2 renumbers them): the start ids of the final vertices say which
    ids = rr.vertex_ids
    assert len(ids) == rr.mesh.n_vertices == mesh.n_vertices - 2 * rr.n_t2
    if rr.n_t2 == 1:  # (the records name the vertices of the mesh at the time)
        a, b, cc = rr.t2_events[0]["vertices"]
        np.testing.assert_array_equal(ids, np.setdiff1d(np.arange(mesh.n_vertices), [b, cc]))


def test_without_t2_a_vanishing_cell_is_collapsed_and_named():
    mesh = pm.generate.voronoi(120, seed=2)
    c = _small_polygon(mesh, 5)
    A0 = np.ones(mesh.n_cells)
    P0 = np.full(mesh.n_cells, 3.5)
    G = np.ones(mesh.n_cells)
    A0[c], P0[c], G[c] = 0.0, 0.0, 100.0  # a strongly contracting cell: it must vanish
    model = pm.Model.vertex_model(mesh, K=1.0, A0=A0, Gamma=G, P0=P0)
    rr = pm.relax(model, mesh, RelaxOptions(t2=False))
    assert rr.status == "collapsed"
    assert str(c) in rr.message and c in rr.collapsed_cells.tolist()
    assert rr.n_t2 == 0


def test_per_edge_tension_stays_with_its_edge_through_a_t2():
    """A T2 keeps every surviving edge's own Λ: the edges out of the removed triangle (their end
    now the merged vertex) and the two halves of a chain between the same two cells elsewhere
    (a segmentation's chain point; before, the T2 rebind gave both the first half's Λ)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_twofold import insert_twofold

    mesh = pm.generate.voronoi(80, seed=2)
    tri = int(np.flatnonzero(mesh.topology.sides == 3)[0])  # (this tissue has a triangle)
    # a chain point on an edge far from the triangle
    e = mesh.topology.edges
    far = np.flatnonzero(~np.isin(e.cells, [tri]).any(axis=1) & (e.cells[:, 1] >= 0))
    mesh = insert_twofold(mesh, int(far[0]), 0.4)
    lo, hi = mesh.offsets[tri], mesh.offsets[tri + 1]
    Y = mesh.corner_positions()[lo:hi]
    cen = Y.mean(axis=0)
    verts = mesh.vertices.copy()
    verts[mesh.indices[lo:hi]] += (cen + 0.01 * (Y - cen)) - Y  # the triangle shrunk 100 x
    mesh = mesh.with_geometry(verts)
    e = mesh.topology.edges
    lam = np.random.default_rng(0).uniform(0.05, 0.15, e.n)
    model = pm.Model(mesh, [pm.energy.AreaElasticity(1.0, 1.0), pm.energy.LineTension(lam)])
    opts = RelaxOptions(t1=False)
    state = State(model, mesh, True)
    log = topology.TopologyLog()
    new = topology.apply(state, opts, log, {})
    assert new is not None and log.n_t2 == 1
    a, b, c = log.t2[0]["vertices"]
    merged = {b: a, c: a}
    keep = np.ones(mesh.n_vertices, dtype=bool)
    keep[[b, c]] = False
    vid = np.cumsum(keep) - 1
    old = {}
    for k in range(e.n):
        if tri in e.cells[k]:
            continue
        u, w = (merged.get(int(x), int(x)) for x in e.verts[k])
        old[(min(vid[u], vid[w]), max(vid[u], vid[w]))] = lam[k]
    ne = new.mesh.topology.edges
    got = new.model.term("tension").Lambda
    assert ne.n == len(old)
    for k in range(ne.n):
        u, w = sorted(int(x) for x in ne.verts[k])
        assert got[k] == old[(u, w)]

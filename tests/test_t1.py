"""Disordered tissue: T1 transitions during relaxation, true local minima, stability diagnostics."""

import numpy as np
import pytest

import polymech as pm
from polymech.mesh.changes import t1, t1_candidates
from polymech.mesh.topology import Topology


def _check_tiling(m):
    m.validate()
    np.testing.assert_allclose(m.cell_areas().sum(), m.area(), rtol=1e-12)
    e = m.topology.edges
    assert (e.count == 2).all() and (e.cells >= 0).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_t1_swaps_preserve_the_tiling(seed):
    m = pm.generate.voronoi(40, seed=seed)
    rng = np.random.default_rng(seed)
    sides0 = np.diff(m.offsets).sum()
    for _ in range(30):
        # swap short edges (those a relaxation would swap), the new one as short as the old
        L = m.edge_lengths()
        cand = t1_candidates(m, 0.5 * L.mean())
        if len(cand) == 0:
            break
        pick = rng.choice(cand[:6], size=min(3, len(cand)), replace=False)
        m2, recs = t1(m, pick, 0.2 * L.mean())
        assert recs
        _check_tiling(m2)
        # each swap: two cells lose a side, two gain one
        assert np.diff(m2.offsets).sum() == sides0
        for rec in recs:
            P, Q, R, S = rec["cells"]
            d = np.diff(m2.offsets) - np.diff(m.offsets)
            assert (d[P], d[Q], d[R], d[S]) == (-1, -1, 1, 1)
        m = m2


@pytest.mark.parametrize("n, seed", [(60, 3), (1000, 4)])
def test_the_array_batch_of_swaps_equals_the_swaps_one_at_a_time(n, seed):
    """A batch of interior swaps done with array operations gives the mesh, to the bit, and
    the records of the corner-list swaps one after another (periodic images included), both
    at a Voronoi start and after some relaxation; batches large enough that the greedy rule
    skips swaps sharing a cell or a vertex."""
    from polymech.mesh import changes

    m0 = pm.generate.voronoi(n, seed=seed)
    moved = pm.relax(pm.Model.vertex_model(m0, 3.5, 1.0), m0, fire_max_iter=15,
                     max_iter=0).mesh
    rng = np.random.default_rng(seed)
    for m in (m0, moved):
        L = m.edge_lengths()
        for q in (0.05, 0.3):
            cand = t1_candidates(m, np.quantile(L, q))
            lens = rng.uniform(0.05, 0.2, len(cand)) * L.mean()
            frames = changes.interior_frames(m.topology, cand)
            assert frames is not None
            assert m.topology.trivalent_edges is not None  # (built: carried over below)
            a, ra = changes._t1_loop(m, cand, lens)
            b, rb = changes._t1_batch(m, frames, lens)
            assert ra == rb and len(ra) < len(cand)  # (the greedy rule skipped some)
            for k in ("offsets", "indices", "images", "vertices"):
                assert np.array_equal(getattr(a, k), getattr(b, k)), k
            # a consistent periodic tiling (swaps taken at once may let sides cross, so no
            # validate(): the corner-list swaps give the same mesh)
            np.testing.assert_allclose(b.cell_areas().sum(), b.area(), rtol=1e-12)
            e = b.topology.edges
            assert (e.count == 2).all() and (e.cells >= 0).all()
            # the edge table and the vertex → corner map carried over from the old topology
            # equal those built from scratch
            t = b.topology
            assert {"edges", "vertex_corners", "trivalent_edges"} <= set(t.__dict__)
            f = Topology(t.offsets, t.indices, t.images, t.n_vertices)
            for k in ("pos", "verts", "cells", "count", "side"):
                assert np.array_equal(getattr(t.edges, k), getattr(f.edges, k)), k
            for x, y in zip(t.vertex_corners, f.vertex_corners):
                assert np.array_equal(x, y)
            assert np.array_equal(t.trivalent_edges, f.trivalent_edges)


def test_a_swap_against_a_clockwise_cell_is_refused():
    """A cell listed clockwise next to the edge: no array batch (the frames check that Q runs
    the edge b → a), and the swap-by-swap path raises, naming the edge (found by review: the
    batch path returned a corrupted mesh)."""
    from polymech.errors import MeshError
    from polymech.mesh import changes

    m0 = pm.generate.voronoi(30, seed=1)
    off, ind, img = m0.offsets, m0.indices.copy(), m0.images.copy()
    c = 5
    ind[off[c]:off[c + 1]] = ind[off[c]:off[c + 1]][::-1]
    img[off[c]:off[c + 1]] = img[off[c]:off[c + 1]][::-1]
    m = pm.PolygonMesh(m0.vertices, off, ind, img, m0.box)
    e = m.topology.edges
    k = [i for i in range(e.n) if e.cells[i, 1] == c]  # c is Q: it should run b → a
    assert k
    assert changes.interior_frames(m.topology, k[:1]) is None
    with pytest.raises(MeshError, match="orientation"):
        t1(m, k[:1], 0.05)


def test_t1_new_edge_is_perpendicular_and_short():
    m = pm.generate.hexagonal(4, 4)
    e = m.topology.edges
    i = int(t1_candidates(m, np.inf)[0])
    a, b = e.verts[i]
    Y = m.corner_positions()
    old = Y[e.pos[i, 1]] - Y[e.pos[i, 0]]
    m2, recs = t1(m, [i], 0.1)
    # the new edge joins the same two vertex ids; find it
    e2 = m2.topology.edges
    j = [k for k in range(e2.n) if set(e2.verts[k]) == {a, b}][0]
    Y2 = m2.corner_positions()
    new = Y2[e2.pos[j, 1]] - Y2[e2.pos[j, 0]]
    np.testing.assert_allclose(np.linalg.norm(new), 0.1, rtol=1e-12)
    assert abs(new @ old) < 1e-12
    mid_old = Y[e.pos[i, 0]] + old / 2
    mid_new = Y2[e2.pos[j, 0]] + new / 2
    d = np.linalg.solve(m.box.T, mid_new - mid_old)
    np.testing.assert_allclose(d - np.rint(d), 0, atol=1e-12)  # same midpoint (mod box)


def test_energy_jump_at_a_swap_is_bounded_by_the_threshold():
    """A swap changes the perimeter of the four cells by at most 2(l_old + l_new) each, and no
    area: |dE| <= sum over them of Gamma |P - P0| * 2(l_old + l_new) + O(l^2)."""
    m = pm.generate.voronoi(60, seed=5)
    model = pm.Model.vertex_model(m, 3.5, 0.5)
    r = pm.relax(model, m)
    assert r.n_t1 > 0
    for ev in r.t1_events:
        bound = 4 * 0.5 * 1.0 * 2 * (ev["old_length"] + ev["new_length"]) * 4
        assert abs(ev["energy_change"]) <= bound


@pytest.mark.parametrize("p0", [3.0, 3.4, 3.7])
@pytest.mark.parametrize("r", [0.1, 1.0])
def test_voronoi_100_relaxes_to_a_true_minimum(p0, r):
    m = pm.generate.voronoi(100, seed=1)
    res = pm.compute_moduli(pm.Model.vertex_model(m, p0, r), m, spectrum=True)
    assert res.status == "ok", res.message
    assert res.max_force <= 1e-10 and np.abs(res.stress).max() <= 1e-10
    assert res.n_negative_modes == 0
    assert res.n_t1 > 0
    assert res.smallest_nonzero_eigenvalue > 0
    _check_tiling(res.mesh)


@pytest.mark.parametrize("p0", [3.0, 3.4, 3.7])
@pytest.mark.parametrize("r", [0.1, 1.0])
def test_voronoi_1000_relaxes_to_a_true_minimum(p0, r):
    m = pm.generate.voronoi(1000, seed=1)
    res = pm.compute_moduli(pm.Model.vertex_model(m, p0, r), m)
    assert res.status == "ok", res.message
    assert res.max_force <= 1e-10 and np.abs(res.stress).max() <= 1e-10
    assert res.n_negative_modes == 0


@pytest.mark.parametrize("p0, r, seed", [(3.0, 1.0, 1), (3.7, 0.1, 2), (3.9, 1.0, 3)])
def test_moduli_equal_dense_pseudo_inverse(p0, r, seed):
    m = pm.generate.voronoi(60, seed=seed)
    model = pm.Model.vertex_model(m, p0, r)
    res = pm.compute_moduli(model, m)
    if res.status != "ok":
        pytest.fail(res.message)
    model = res.model
    ev = model.evaluate(res.mesh)
    H = ev.hessian.toarray()
    w, V = np.linalg.eigh(H)
    keep = np.abs(w) > 1e-8 * np.abs(w).max()
    Hp = (V[:, keep] / w[keep]) @ V[:, keep].T
    A = res.mesh.area()
    C = (ev.d2E_de2 - ev.xi.T @ Hp @ ev.xi) / A
    np.testing.assert_allclose(res.relaxed.C, C, atol=1e-8 * np.abs(C).max())
    np.testing.assert_allclose(res.n_zero_modes, (~keep).sum())


def test_frozen_topology_flags_the_vanishing_edge():
    """With T1 off at p0 = 3.0 edges slide onto the perimeter's kink at zero length: the run
    ends singular (an edge below 1e-4 of the mean) or collapsed, or, where the iteration
    budget stopped it on the way, not converged with the sliding edge named."""
    m = pm.generate.voronoi(40, seed=4)
    r = pm.relax(pm.Model.vertex_model(m, 3.0, 1.0), m, t1=False, max_iter=300)
    assert r.status in ("singular", "collapsed", "not_converged"), r.message
    if r.status == "singular":
        assert "vanishes" in r.message and "T1" in r.message
    if r.status == "not_converged":
        assert "no convergence in 300 Newton iterations" in r.message  # the reason is kept
        assert "is vanishing" in r.message and "t1=False" in r.message
        a, b = (int(x) for x in r.message.split("edge (")[1].split(")")[0].split(","))
        k = np.flatnonzero((r.mesh.topology.edges.verts == [a, b]).all(axis=1))
        L = r.mesh.edge_lengths()
        assert len(k) == 1 and L[k[0]] < 0.02 * L.mean()
        f = np.hypot(*r.model.evaluate(r.mesh).gradient.T)
        assert int(np.argmax(f)) in (a, b)  # the largest force at its end


def test_a_short_run_keeps_its_reason():
    """Stopped by the budget far from balance with T1 on: the message says so first."""
    m = pm.generate.voronoi(40, seed=0)
    r = pm.relax(pm.Model.vertex_model(m, 3.0, 1.0), m, max_iter=3, first_order="none")
    assert r.status == "not_converged"
    assert r.message.startswith("no convergence in 3 Newton iterations")


def test_line_tension_is_remapped_through_swaps():
    m = pm.generate.voronoi(40, seed=2)
    lam = np.linspace(0.0, 0.2, m.topology.edges.n)
    model = pm.Model(m, [pm.AreaElasticity(1.0, 1.0), pm.PerimeterElasticity(0.5, 3.3),
                         pm.LineTension(lam)])
    cand = t1_candidates(m, np.inf)[:3]
    m2, recs = t1(m, cand, 0.05)
    model2 = model.rebind(m2)
    lt = model2.term("tension").Lambda
    assert lt.shape == (m2.topology.edges.n,)
    # an edge that was not swapped keeps its tension
    old = {tuple(sorted(c)): lam[k] for k, c in enumerate(m.topology.edges.cells)}
    kept = [k for k, c in enumerate(m2.topology.edges.cells) if tuple(sorted(c)) in old]
    assert len(kept) >= m2.topology.edges.n - 3
    for k in kept[:20]:
        assert lt[k] == old[tuple(sorted(m2.topology.edges.cells[k]))]


def test_the_deferred_batch_takes_the_edges_just_above_the_threshold():
    """At convergence the batch also swaps edges below DEFER_WIDEN × the threshold (each one
    left would come back as a batch of its own after the re-equilibration); elsewhere only
    edges below the threshold."""
    from polymech.relaxation import RelaxOptions
    from polymech.relaxation.driver import DEFER_WIDEN
    from polymech.relaxation.state import State
    from polymech.relaxation.topology import TopologyLog, apply

    from polymech.relaxation.driver import _widen
    from polymech.tolerances import T1_NEW_LENGTH

    assert 1.0 < DEFER_WIDEN < T1_NEW_LENGTH  # below the new edge's length: no swap back
    assert _widen(RelaxOptions()) == DEFER_WIDEN
    assert _widen(RelaxOptions(t1_new_length=1.2)) == pytest.approx(1.08)
    assert _widen(RelaxOptions(t1_new_length=1.05)) == 1.0
    m = pm.generate.voronoi(100, seed=3)
    cand = t1_candidates(m, np.inf)
    L = m.edge_lengths()
    mean = float(np.mean(L))
    # a threshold just below the shortest swappable edge, within the widened band
    frac = 0.99 * L[cand[0]] / mean
    opts = RelaxOptions(t1_threshold=frac)
    state = State(pm.Model.vertex_model(m, 3.5, 1.0), m, True)
    band = [e for e in cand if L[e] < DEFER_WIDEN * frac * mean]
    assert apply(state, opts, TopologyLog(), {}) is None  # nothing below the threshold
    tlog = TopologyLog()
    new = apply(state, opts, tlog, {}, widen=DEFER_WIDEN)
    assert new is not None and tlog.n_t1 >= 1
    verts = m.topology.edges.verts
    band_pairs = {frozenset(map(int, verts[e])) for e in band}
    swapped = {frozenset(map(int, r["edge"])) for r in tlog.t1}
    assert swapped <= band_pairs and frozenset(map(int, verts[cand[0]])) in swapped
    _check_tiling(new.mesh)


def test_newton_marks_the_batch_it_defers_to_convergence():
    """A converged state with an edge just below the threshold: Newton ends 'topology' and
    marks it as the batch at convergence (the one the driver widens); an urgent one is not."""
    from polymech.linalg import Factorizer
    from polymech.relaxation import RelaxOptions
    from polymech.relaxation.context import Context
    from polymech.relaxation.newton import newton
    from polymech.relaxation.state import State

    m = pm.generate.voronoi(100, seed=3)
    res = pm.relax(pm.Model.vertex_model(m, 3.5, 1.0), m)
    assert res.status == "ok"
    L = res.mesh.edge_lengths()
    e = t1_candidates(res.mesh, np.inf)[0]
    opts = RelaxOptions(t1_threshold=1.01 * L[e] / float(L.mean()))
    ctx = Context(opts, Factorizer(), res.mesh, res.model)
    out = newton(State(res.model, res.mesh, True), ctx)
    assert out.kind == "topology" and ctx.at_convergence
    opts = RelaxOptions(t1_threshold=min(0.49, 5.0 * L[e] / float(L.mean())))
    ctx = Context(opts, Factorizer(), res.mesh, res.model)
    out = newton(State(res.model, res.mesh, True), ctx)
    assert out.kind == "topology" and not ctx.at_convergence  # urgent: below a quarter


def test_t1_energy_change_is_exact_on_a_patch_with_tension():
    """The recorded energy change of a swap (from its four cells' energies) equals the whole
    tissue's, also on an open patch whose boundary edges carry a line tension (a boundary
    edge's energy belongs to its one cell, not half of it)."""
    from polymech.relaxation import topology

    sq = [np.array([[0, 1], [1, 1], [1, 2], [0, 2.]]), np.array([[1, 1], [2, 1], [2, 2], [1, 2.]]),
          np.array([[2, 1], [3, 1], [3, 2], [2, 2.]]),
          np.array([[0, 0], [3, 0], [3, 1], [2, 1], [1, 1], [0, 1.]])]
    m = pm.PolygonMesh.from_polygons(sq).validate()
    for tension in (None, 0.3):
        model = pm.Model.vertex_model(m, 3.5, 1.0, tension=tension)
        e = m.topology.edges
        k = int(np.flatnonzero((np.sort(e.cells, axis=1) == [0, 1]).all(axis=1))[0])
        new, recs = t1(m, [k], 0.3)
        assert len(recs) == 1
        tlog = topology.TopologyLog()
        rebound = topology._record_t1(recs, m, new, model, np.arange(m.n_cells), tlog)
        dE = rebound.energy(new) - model.energy(m)
        assert recs[0]["energy_change"] == pytest.approx(dE, rel=1e-12, abs=1e-14)


def test_a_boundary_t1_gives_its_new_boundary_edge_the_boundary_tension():
    """Per-edge tension 0.5 on the patch's boundary, 0.05 inside: a boundary T1 makes a cell
    a boundary cell through a new edge with the outside, which takes the mean of the old
    boundary edges at its ends (before: of the interior edge that went, 0.05)."""
    from pathlib import Path

    m = pm.io.read_mesh(Path(__file__).resolve().parents[1] / "meshes" / "patch_from_labels.vtu")
    m = m.scaled(1.0 / np.sqrt(np.mean(m.cell_areas())))
    e = m.topology.edges
    lam = np.where(e.cells[:, 1] < 0, 0.5, 0.05)
    out = pm.relax(pm.Model.vertex_model(m, 3.6, 1.0, tension=lam), m)
    assert out.status == pm.Status.OK, out.message
    assert any(-1 in r["cells"] for r in out.t1_events)  # boundary T1s happened
    ee = out.mesh.topology.edges
    L = out.model.term("tension").Lambda
    boundary = ee.cells[:, 1] < 0
    np.testing.assert_allclose(L[boundary], 0.5, rtol=1e-12)  # (means of equal values)
    np.testing.assert_allclose(L[~boundary], 0.05, rtol=1e-12)

import numpy as np

import polymech as pm
from polymech import meanfield as mf


def test_newton_converges_quadratically_to_force_and_stress_1e_10():
    mesh = pm.generate.tilted(6, 6, 0.35)
    model = pm.Model.vertex_model(mesh, 3.3, 0.2)
    r = pm.relax(model, mesh)
    assert r.status == "ok"
    assert r.max_force <= 1e-10 and np.abs(r.stress).max() <= 1e-10
    assert r.n_iter < 25
    forces = [h[2] + h[3] for h in r.history]
    # the last steps gain orders of magnitude each (quadratic convergence)
    assert forces[-2] < 1e-6 * forces[-4] or forces[-2] < 1e-13


def test_fixed_box_keeps_box_and_reports_stress():
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 3.0, 0.1)
    r = pm.relax(model, mesh, box=False)
    assert r.status == "ok"
    np.testing.assert_array_equal(r.mesh.box, mesh.box)
    m = mf.mean_field(3.0, 0.1)
    assert r.stress[0] > 0  # tensile: the unit-area cells want to shrink to a < 1
    assert float(m.a) < 1


def test_collapse_is_detected_and_bounded():
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 0.0, 1.0)  # r > 2/p*^2 at p0 = 0: collapse
    r = pm.relax(model, mesh)
    assert r.status == "collapsed"
    assert len(r.collapsed_cells) == mesh.n_cells
    assert "collapsed" in r.message and r.n_iter < 50


def test_saddle_escape_from_exact_symmetric_saddle():
    """Fixed box, p0 > p*: the regular lattice of the right size is an exact stationary point
    with negative modes; Newton alone would stay, the escape leaves it."""
    mesh = pm.generate.hexagonal(4, 4)
    model = pm.Model.vertex_model(mesh, 4.2, 0.2)
    r = pm.relax(model, mesh, box=False)
    assert r.status == "ok"
    assert r.escapes and r.escapes[0]["eigenvalue"] < 0
    assert r.energy < 1e-20
    assert r.n_negative_modes == 0
    off = pm.relax(model, mesh, box=False, escape_saddles=False)
    assert off.energy > 0.1  # stuck on the saddle


def test_far_start_uses_the_fallback_or_converges():
    mesh = pm.generate.hexagonal(4, 4)
    rng = np.random.default_rng(3)
    far = mesh.with_geometry(mesh.vertices + 0.12 * rng.standard_normal(mesh.vertices.shape))
    model = pm.Model.vertex_model(far, 3.0, 0.5)
    r = pm.relax(model, far)
    assert r.status == "ok", r.message
    np.testing.assert_allclose(r.mesh.cell_areas(), float(mf.mean_field(3.0, 0.5).a), rtol=1e-9)


def test_fire_phase_alone_reaches_the_minimum_basin():
    """FIRE on its own (no hand-over, box held) brings a perturbed start to force balance:
    the regular lattice of the box, every cell of area A_box / C."""
    from polymech.linalg import Factorizer
    from polymech.relaxation import RelaxOptions
    from polymech.relaxation.context import Context
    from polymech.relaxation.fire import fire
    from polymech.relaxation.state import State

    mesh = pm.generate.hexagonal(4, 2)
    rng = np.random.default_rng(1)
    far = mesh.with_geometry(mesh.vertices + 0.05 * rng.standard_normal(mesh.vertices.shape))
    model = pm.Model.vertex_model(far, 3.0, 0.5)
    opts = RelaxOptions(force_tol=1e-7, stress_tol=1e-7, t1=False, t2=False)
    ctx = Context(opts, Factorizer(), far, model)
    out = fire(State(model, far, False), ctx, 20000, handover=False)
    ev = model.evaluate(out.state.mesh, order=1)
    assert out.kind == "handover" and np.abs(ev.gradient).max() < 1e-7
    np.testing.assert_allclose(out.state.mesh.cell_areas(), far.area() / far.n_cells, rtol=1e-6)
    np.testing.assert_allclose(out.state.mesh.box, far.box)


def test_newton_damping_vanishes_where_the_quadratic_model_is_exact():
    """From 1e-2 mean edge lengths off a relaxed Voronoi minimum Newton's last decades are
    quadratic: the max force goes from 1e-3 to below 1e-11 in at most 4 iterations (with the
    damping divided by 3 at most per step it took 7: linear convergence)."""
    mesh = pm.generate.voronoi(200, seed=2)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    r = pm.relax(model, mesh)
    assert r.status == "ok", r.message
    m = r.mesh
    L = float(np.mean(m.edge_lengths()))
    rng = np.random.default_rng(3)
    near = m.with_geometry(m.vertices + 1e-2 * L * rng.standard_normal(m.vertices.shape))
    r2 = pm.relax(r.model, near, first_order="none", t1=False, t2=False)
    assert r2.status == "ok" and r2.n_fire == 0, r2.message
    assert "local_retreats" not in r2.counters  # no local shortening with T1s off
    f = [h[2] for h in r2.history if h[0] == "newton"]
    i = next(k for k, x in enumerate(f) if x < 1e-3)
    j = next(k for k, x in enumerate(f) if x < 1e-11)
    assert j - i <= 4, f


def test_slow_newton_far_from_the_basin_hands_back_to_fire():
    """From a Voronoi start (forces ~5) damped Newton creeps; after NEWTON_SLOW iterations
    without halving the max force the phase ends ``slow`` (the driver then runs FIRE);
    without that exit it goes on (and here stalls or runs out of budget)."""
    from polymech.linalg import Factorizer
    from polymech.relaxation import RelaxOptions
    from polymech.relaxation.context import Context
    from polymech.relaxation.newton import newton
    from polymech.relaxation.state import State
    from polymech.tolerances import NEWTON_SLOW

    mesh = pm.generate.voronoi(300, seed=1)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    opts = RelaxOptions(t1=False, t2=False, max_iter=60)
    ctx = Context(opts, Factorizer(), mesh, model)
    out = newton(State(model, mesh, True), ctx)
    assert out.kind == "slow" and ctx.n_newton == NEWTON_SLOW
    ctx = Context(opts, Factorizer(), mesh, model)
    out = newton(State(model, mesh, True), ctx, slow_exit=False)
    assert out.kind in ("stalled", "budget") and ctx.n_newton > NEWTON_SLOW
    # in a relaxation: FIRE cut short (2 steps), the slow Newton phase hands back to FIRE
    r = pm.relax(model, mesh, first_order="fire", fire_max_iter=2)
    assert r.status == "ok", r.message
    assert r.n_fire > 2
    reasons = {"big_batch", "far_batch", "kicked_batch", "slow", "stalled"}
    assert {k[len("fallbacks_"):] for k in r.counters if k.startswith("fallbacks_")} <= reasons
    # each way back to FIRE is counted by its reason (which ones a path meets depends on the
    # path: cut after 2 FIRE steps Newton is slow, after 40 it meets a T1 batch far from the
    # basin — the topology has not settled: FIRE again, not a restart; it was after 20 before
    # Newton shortened its steps locally at the cells they fold, which moved these paths)
    assert r.counters.get("fallbacks_slow", 0) >= 1
    r = pm.relax(model, mesh, first_order="fire", fire_max_iter=40)
    assert r.status == "ok", r.message
    assert r.counters.get("fallbacks_far_batch", 0) >= 1


def test_a_deferred_batch_that_kicks_the_forces_up_is_settled_by_fire(monkeypatch):
    """The T1 batch Newton defers to near convergence can raise the max force above FIRE's
    hand-over force; FIRE then settles it before Newton goes on (``fallbacks_kicked_batch``),
    and the relaxation still ends at a true minimum. With a hand-over force no batch reaches,
    no such fallback happens."""
    from polymech.relaxation import driver

    mesh = pm.generate.voronoi(300, seed=6)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    r = pm.relax(model, mesh)
    assert r.status == "ok" and r.max_force <= 1e-10 and r.n_negative_modes == 0
    assert r.counters.get("fallbacks_kicked_batch", 0) >= 1
    monkeypatch.setattr(driver, "FIRE_HANDOVER", 1e6)
    r = pm.relax(model, mesh)
    assert r.status == "ok" and "fallbacks_kicked_batch" not in r.counters


def test_no_fire_move_turns_an_edge(monkeypatch):
    """Every vertex move of the FIRE phase keeps each edge's direction (e_old · e_new > 0):
    its steps are capped at a quarter of each vertex's shortest edge, and it takes no half
    step back after uphill power. With FIRE 2.0's half step back taken from the velocity
    (uncapped), this start turned an edge and left a cell self-intersecting."""
    from polymech.relaxation import state as st

    worst = [np.inf]
    orig = st.State.moved

    def moved(self, mesh):
        if mesh.topology is self.mesh.topology and mesh.box is self.mesh.box:
            d0, d1 = self.mesh.edge_vectors(), mesh.edge_vectors()
            worst[0] = min(worst[0], float(np.einsum("ij,ij->i", d0, d1).min()))
        return orig(self, mesh)

    monkeypatch.setattr(st.State, "moved", moved)
    mesh = pm.generate.voronoi(300, seed=3)
    r = pm.relax(pm.Model.vertex_model(mesh, 3.9, 1.0), mesh, max_iter=0)  # FIRE alone
    assert r.n_fire > 100
    assert worst[0] > 0


def test_fire_masses_are_per_vertex_diagonal_curvatures_with_a_floor():
    """FIRE's masses: the mean |diag H| of each vertex's two DOFs, at least MASS_FLOOR × their
    mean, one column per coordinate (the Jacobi preconditioner of the phase)."""
    import polymech as pm
    from polymech.relaxation import fire as F
    from polymech.relaxation.state import State

    mesh = pm.generate.voronoi(200, seed=2)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)

    class _Ctx:
        counters = {}

    m = F.vertex_masses(State(model, mesh, False), _Ctx())
    H = model.assembler.evaluate(mesh.corner_positions(), order=2, mixed=False).hessian
    d = np.abs(H.diagonal()).reshape(-1, 2).mean(axis=1)
    assert m.shape == (mesh.n_vertices, 2) and np.array_equal(m[:, 0], m[:, 1])
    np.testing.assert_allclose(m[:, 0], np.maximum(d, F.MASS_FLOOR * d.mean()), rtol=1e-12)
    floored = m[:, 0] > d * (1 + 1e-9)
    assert floored.any() and not floored.all()  # the floor binds somewhere, not everywhere
    assert m[:, 0].max() / m[:, 0].min() > 3  # a Voronoi start: curvatures spread widely


def test_fire_start_with_a_t2_due_renumbers_its_masses():
    """A collapsing triangle at the start is removed by T2 before the first FIRE step; the
    per-vertex masses follow the renumbered vertices."""
    mesh = pm.generate.voronoi(200, seed=3)
    tri = [c for c in np.flatnonzero(mesh.topology.sides == 3)
           if len(pm.mesh.changes.t2_candidates(mesh, np.inf)) and c in
           pm.mesh.changes.t2_candidates(mesh, np.inf)]
    assert tri, "the test needs a removable triangle"
    c = int(tri[0])
    lo = mesh.offsets[c]
    vs = mesh.indices[lo:lo + 3]
    Y = mesh.corner_positions()[lo:lo + 3]
    m = Y.mean(axis=0)
    V = mesh.vertices.copy()
    V[vs] += (m + 1e-2 * (Y - m)) - Y  # the triangle shrunk 100 × about its centroid
    mesh = mesh.with_geometry(V)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    res = pm.relax(model, mesh, fire_max_iter=20, max_iter=0)
    assert res.n_t2 >= 1 and c in res.t2_cells
    assert res.mesh.n_vertices < mesh.n_vertices


def test_chord_steps_reuse_the_factorization_and_reach_the_same_minimum(monkeypatch):
    """Chord steps (the last exact Newton step's factorization solving the next gradients)
    replace factorizations, not the minimum: the same T1s, energy and tolerances as Newton
    alone; "auto" turns them on from CHORD_MIN_VERTICES vertices; a chord step that does not
    contract the residual by CHORD_RATE is refused and Newton takes over."""
    import pytest

    from polymech.errors import ParameterError
    from polymech.relaxation import RelaxOptions, newton as nt

    mesh = pm.generate.voronoi(300, seed=3)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    off = pm.relax(model, mesh, chord="off")
    on = pm.relax(model, mesh, chord="on")
    assert off.status == on.status == "ok"
    assert on.counters.get("chord_steps", 0) >= 3 and "chord_steps" not in off.counters
    assert on.counters["factorizations"] < off.counters["factorizations"]
    assert on.max_force <= 1e-10 and np.abs(on.stress).max() <= 1e-10
    assert on.n_t1 == off.n_t1
    assert on.energy == pytest.approx(off.energy, rel=1e-12)
    assert on.n_negative_modes == 0
    # "auto": off for these 600 vertices, on once the threshold is below them
    assert "chord_steps" not in pm.relax(model, mesh).counters
    monkeypatch.setattr(nt, "CHORD_MIN_VERTICES", 100)
    assert pm.relax(model, mesh).counters.get("chord_steps", 0) >= 3
    # no chord step contracts 10^30 times: every one is refused, Newton converges alone
    monkeypatch.setattr(nt, "CHORD_RATE", 1e-30)
    r = pm.relax(model, mesh, chord="on")
    assert r.status == "ok" and r.max_force <= 1e-10
    assert "chord_steps" not in r.counters and r.counters["chord_refused"] >= 1
    assert r.energy == pytest.approx(off.energy, rel=1e-12)
    with pytest.raises(ParameterError, match="chord"):
        RelaxOptions(chord="yes")


def test_local_retreat_shortens_the_step_only_at_the_cells_it_spoils(monkeypatch):
    """A damped step that inverts or folds a few cells is shortened at their vertices only
    (the rest of the tissue keeps its step): the result spoils no cell and lowers the energy;
    a step that spoils more than LOCAL_CELLS of the cells is left to the damping (None)."""
    from polymech.relaxation import newton as nt
    from polymech.relaxation.state import State, Step

    monkeypatch.setattr(nt, "LOCAL_CELLS", 0.05)
    mesh = pm.generate.voronoi(100, seed=2)
    model = pm.Model.vertex_model(mesh, 3.5, 1.0)
    st = State(model, mesh, True)
    Y = st.corners()
    ev = st.assembler.evaluate(Y, order=2)
    g = ev.gradient
    du = -0.02 * g / np.abs(g).max()  # a short descent step: spoils nothing
    assert not len(nt._bad_cells(st, Y + st.dcorners(Step(du, np.zeros(3)))))
    v = 105  # one vertex sent 1.5 mean edges down its own force: it folds two cells
    du[v] = -1.5 * mesh.edge_lengths().mean() * g[v] / np.linalg.norm(g[v])
    step = Step(du - du.mean(axis=0), np.zeros(3))
    Yn = Y + st.dcorners(step)
    bad = nt._bad_cells(st, Yn)
    assert len(bad) == 2 and all(v in mesh.cell(int(b)) for b in bad)
    retreated = np.zeros(mesh.n_vertices, dtype=bool)
    trial = nt._local_retreat(st, ev, step, Y, Yn, retreated)
    assert trial is not None
    assert not len(nt._bad_cells(st, Y + st.dcorners(trial)))
    assert nt._refused(st, Y + st.dcorners(trial)) == (False, [])
    assert st.assembler.energy_change(Y, st.dcorners(trial)) < 0
    touched = np.unique(np.concatenate([mesh.cell(int(b)) for b in bad]))
    away = np.setdiff1d(np.arange(mesh.n_vertices), touched)
    shift = trial.du[away] - step.du[away]  # the same step up to one rigid translation
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-15)
    assert np.linalg.norm(trial.du[v]) <= 0.5 * np.linalg.norm(step.du[v])
    # once per place: the vertices are marked, and the same step is not shortened again
    assert retreated[v] and retreated[touched].all() and retreated.sum() == len(touched)
    assert nt._local_retreat(st, ev, step, Y, Yn, retreated) is None
    # a step that spoils many cells is not shortened locally
    big = Step(-3.0 * g / np.abs(g).max(), np.zeros(3))
    assert len(nt._bad_cells(st, Y + st.dcorners(big))) > 5
    assert nt._local_retreat(st, ev, big, Y, Y + st.dcorners(big),
                             np.zeros(mesh.n_vertices, dtype=bool)) is None
    # in a relaxation from a Voronoi start (this one shortens 3 steps), to a true minimum
    monkeypatch.undo()  # LOCAL_CELLS as shipped
    start = pm.generate.voronoi(300, seed=1)
    r = pm.relax(pm.Model.vertex_model(start, 3.5, 1.0), start)
    assert r.status == "ok" and r.counters.get("local_retreats", 0) >= 1
    assert r.max_force <= 1e-10 and r.n_negative_modes == 0


def _dense_modes(r, below):
    """(negative, within ±below, eigenvector matrix, eigenvalues / h̄) of the final state's
    vertex Hessian, densely."""
    ev = r.model.assembler.evaluate(r.mesh.corner_positions(), order=2, mixed=False)
    H = ev.hessian.toarray()
    w, V = np.linalg.eigh(H)
    w = w / np.abs(np.diag(H)).mean()
    return int((w < -below).sum()), int(((w >= -below) & (w < below)).sum()), V, w, ev


def test_mode_counts_are_the_inertia_of_the_shifted_hessian():
    """``driver.mode_counts`` (two factorizations, H ± b·h̄·I) counts the eigenvalues below
    −b·h̄ and within ±b·h̄ less the two translations, as a dense eigendecomposition does, on
    a relaxed tissue near the rigidity transition (soft modes) and on a saddle left by a
    short budget (negative modes)."""
    from polymech import linalg
    from polymech.relaxation.driver import mode_counts

    m = pm.generate.voronoi(200, seed=1)
    fz = linalg.Factorizer("dense")
    r = pm.relax(pm.Model.vertex_model(m, 3.9, 1.0), m)
    assert r.status == "ok", r.message
    softs = []
    for below in (1e-4, 1e-3, 1e-2):
        neg, band, _, w, ev = _dense_modes(r, below)
        assert np.abs(np.abs(w) - below).min() > 1e-3 * below  # no eigenvalue at the bar
        assert mode_counts(ev.hessian_upper, fz, below=below) == (neg, band - 2)
        assert neg == 0
        softs.append(band - 2)
    assert softs[0] < softs[1] < softs[2]  # soft modes, more at a higher bar
    r = pm.relax(pm.Model.vertex_model(pm.generate.voronoi(200, seed=2), 3.9, 1.0),
                 pm.generate.voronoi(200, seed=2), max_iter=30)
    neg, band, _, w, ev = _dense_modes(r, 1e-6)
    assert neg > 0  # a saddle: its negative modes are not soft ones
    assert mode_counts(ev.hessian_upper, fz) == (neg, band - 2)


def test_mode_counts_of_an_open_patch_place_the_rotation_by_its_rayleigh_quotient():
    """Away from force balance an open patch's rotation is no zero mode of H; the count
    takes it off the band its Rayleigh quotient falls in: the soft count equals the dense
    count of the Hessian with the three rigid directions projected out."""
    from scipy.spatial import cKDTree

    from polymech import linalg
    from polymech.io.labels import labels_to_mesh
    from polymech.relaxation.driver import mode_counts

    rng = np.random.default_rng(3)
    shape = (256, 256)
    seeds = rng.uniform([0, 0], shape, size=(150, 2))
    ii, jj = np.mgrid[0:shape[0], 0:shape[1]]
    _, lab = cKDTree(seeds).query(np.column_stack([ii.ravel() + 0.5, jj.ravel() + 0.5]))
    m, _ = labels_to_mesh((lab + 1).reshape(shape))
    m = m.scaled(1 / np.sqrt(m.cell_areas().mean()))
    r = pm.relax(pm.Model.vertex_model(m, 3.9, 1.0), m, max_iter=5)
    assert not r.mesh.periodic
    ev = r.model.assembler.evaluate(r.mesh.corner_positions(), order=2, mixed=False)
    H = ev.hessian.toarray()
    h = np.abs(np.diag(H)).mean()
    x = r.mesh.vertices - r.mesh.vertices.mean(axis=0)
    T = np.zeros((len(H), 3))
    T[0::2, 0] = T[1::2, 1] = 1.0
    T[0::2, 2], T[1::2, 2] = -x[:, 1], x[:, 0]
    Q = np.linalg.qr(T)[0]
    P = np.eye(len(H)) - Q @ Q.T
    wp = np.linalg.eigvalsh(P @ H @ P) / h  # three exact zeros for the rigid directions
    rot = T[:, 2]
    q = rot @ H @ rot / (rot @ rot) / h
    assert 1e-6 < q < 1e-5  # this state's rotation is no zero mode
    w = np.linalg.eigvalsh(H) / h
    for b in (1e-5, q / 3):  # the rotation inside the band, then above it
        assert np.abs(np.abs(w) - b).min() > 1e-3 * b and np.abs(np.abs(wp) - b).min() > 1e-3 * b
        neg = int((wp < -b).sum())
        soft = int(((wp >= -b) & (wp < b)).sum()) - 3
        assert mode_counts(ev.hessian_upper, linalg.Factorizer("dense"), r.mesh.vertices,
                           below=b) == (neg, soft)


def test_a_budget_exit_says_how_the_state_creeps_and_counts_its_modes(monkeypatch):
    """Out of Newton iterations with no edge sliding onto its kink: the message gives the
    energy fall over the last Newton evaluations and the soft modes of the final state
    (``counters['soft_modes']``, the dense count), and keeps the reason first."""
    from polymech.relaxation import driver

    monkeypatch.setattr(driver, "SOFT_MODE", 1e-3)  # soft modes at this size and budget
    m = pm.generate.voronoi(200, seed=1)
    r = pm.relax(pm.Model.vertex_model(m, 3.9, 1.0), m, max_iter=60)
    assert r.status == "not_converged"
    assert r.message.startswith("no convergence in 60 Newton iterations; the energy fell by")
    neg, band, _, _, _ = _dense_modes(r, 1e-3)
    assert band - 2 > 0 and neg == 0
    assert (r.counters["negative_modes"], r.counters["soft_modes"]) == (0, band - 2)
    assert f"the Hessian has {band - 2} soft mode(s)" in r.message
    assert "negative mode" not in r.message and r.message.endswith("take the state as it is")
    fall = float(r.message.split("the energy fell by ")[1].split(" ")[0])
    newton = [h for h in r.history if h[0] == "newton"]
    assert fall == float(f"{newton[-driver.CREEP_WINDOW][1] - r.energy:.2g}")
    # a saddle left by a shorter budget: its negative modes are named as such
    r = pm.relax(pm.Model.vertex_model(pm.generate.voronoi(200, seed=2), 3.9, 1.0),
                 pm.generate.voronoi(200, seed=2), max_iter=30)
    neg, _, _, _, _ = _dense_modes(r, 1e-3)
    assert neg > 0 and f"the Hessian has {neg} negative mode(s)" in r.message
    assert r.message.endswith("raise max_iter (--max-iter)")

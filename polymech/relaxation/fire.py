r"""The first-order phase: FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020))
on the vertices, affine Newton steps on the box, T1/T2 checks as edges shorten.

Far from equilibrium — a Voronoi start, right after many T1s — a step costs one energy +
gradient evaluation (no Hessian, no factorization), so the topology can settle cheaply; the
phase hands over to Newton once no topology change happened for ``FIRE_QUIET`` steps and the
max force is below ``FIRE_HANDOVER`` × the model's force scale.

* Vertices: FIRE in mass-scaled coordinates, each vertex with its own mass: the mean of
  its two diagonal Hessian entries (absolute), at least ``MASS_FLOOR`` × their mean over
  the vertices, updated every ``MASS_EVERY`` steps — FIRE on the Jacobi-preconditioned
  system, so the time step is O(1) for stiff and soft vertices alike. On a Voronoi start
  the curvatures spread widely (an edge's perimeter term curves as 1/L); with one mass
  (the mean |diag H|, as before) the stiff vertices set the pace. 10⁴-cell Voronoi starts,
  seeds 1–6, relaxed to 1e-10: 116 s against 155 s in all, 3371 FIRE steps against 4230,
  179 factorizations against 253 (floors 0.2 and 0.5, or updates every 25 or 100 steps:
  134–145 s). Semi-implicit Euler, FIRE 2.0's velocity mixing and initial delay, but not its
  half step back on uphill power: the velocities are zeroed and the vertices stay (FIRE 1.0).
  Taken from the velocity, that half step was not capped (below) and turned edges; half of
  the step as taken (capped) was slower than none: 10⁴-cell Voronoi starts, seeds 1–6,
  172 s against 155 s in all (4 of 6 seeds faster without). And, per vertex, a velocity
  against the vertex's own force is zeroed (global FIRE resets only when the total power
  turns negative: one small cell can overshoot into collapse while the rest of the tissue
  accelerates).
* Box: not a FIRE coordinate. Its force is a sum over every cell, and a box accelerated by it
  strains all cells at once and drives the small ones through collapse (seen on 10⁴-cell
  Voronoi starts). Every ``BOX_EVERY`` steps instead the box takes one damped Newton step on
  the affine energy E(e) (vertices carried by the strain), at most 2 % strain, kept only if
  the energy falls.
* Safety: a step never moves a vertex by more than 5 % of the mean edge length nor by more
  than a quarter of its shortest edge (a short edge then shrinks through the T1 threshold
  instead of turning over: no edge can turn around in one step); a step that would invert a
  cell is not taken (T1s due are done first, else the time step is halved and the velocities
  zeroed). The inversion check reads the areas off the trial's energy evaluation, which is
  the next step's (one pass over the corners, not two).
* Topology checks: every ``check_interval`` steps, after a refused step, and at once when an
  edge falls below a quarter of the T1 threshold (:data:`~polymech.relaxation.topology.URGENT`;
  with the per-step cap above an edge needs at least two steps for that). Checking whenever
  one more edge crossed the threshold rebuilt the topology at 268 of 299 checks on a
  10⁴-cell Voronoi start (a third of the phase).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import NonFiniteEnergy
from ..geometry import lengths
from ..tolerances import FIRE_HANDOVER, FIRE_QUIET
from . import topology
from .newton import Outcome
from .state import State, Step

N_DELAY, ALPHA0, F_INC, F_DEC, F_ALPHA = 20, 0.25, 1.1, 0.5, 0.99
DT_MAX = 1.0
MAX_MOVE = 0.05  # × mean edge length per step
LOCAL_MOVE = 0.25  # × the vertex's shortest edge per step
BOX_EVERY = 100  # steps between affine box steps (more often drives small cells to collapse)
BOX_MAX_STRAIN = 0.02
MAX_BAD = 50  # consecutive refused steps before the phase gives up ("stuck")
QUIET_RATE = 1e-4  # topology changes per cell in one check that still count as settled
VANISHING = 1e-4  # × mean edge: an edge this short that no T1 can take ends the phase
MASS_FLOOR = 0.3  # × the mean vertex mass: the lightest a vertex gets
MASS_EVERY = 50  # steps between mass updates (and after a T2 renumbered the vertices)


def _dot(a, b) -> float:
    """Σ a·b over (V, 2) arrays, without BLAS: a threaded BLAS dot of a few 10⁴ numbers costs
    milliseconds when its threads find the cores busy (measured: 2.7 ms against 23 µs idle)."""
    return float(np.einsum("ij,ij->", a, b))


def _shortest_edge_at_vertices(mesh) -> np.ndarray:
    """Length of the shortest edge at each vertex, (V,) (the edge lengths are cached: the last
    step's trial). Where every vertex has three edges (a tiling's rule) the minimum of three
    columns (1.5 ms at 10⁵ cells); else a scatter-minimum over the edges' ends."""
    L = mesh.edge_lengths()
    topo = mesh.topology
    three = topo.trivalent_edges
    if three is not None:
        x = np.take(L, three)
        return np.minimum(np.minimum(x[:, 0], x[:, 1]), x[:, 2])
    out = np.full(mesh.n_vertices, np.inf)
    v = topo.edges.verts
    np.minimum.at(out, v[:, 0], L)
    np.minimum.at(out, v[:, 1], L)
    return out


def vertex_masses(state, ctx) -> np.ndarray:
    """Per-vertex masses, repeated for both coordinates (V, 2): the mean of each vertex's two
    diagonal Hessian entries (absolute), floored at ``MASS_FLOOR`` × their mean over the
    vertices (one local-Hessian pass, no sparse matrix). (V, 2) rather than (V, 1): a
    product broadcasting (V, 1) over (V, 2) costs 10 × a same-shape one (0.30 against
    0.03 ms at 2·10⁴ vertices)."""
    diag, _ = state.assembler.diagonal(state.corners(), mixed=False)
    ctx.counters["hessian_diagonal"] = ctx.counters.get("hessian_diagonal", 0) + 1
    d = np.abs(diag).reshape(-1, 2).mean(axis=1)
    mean = float(d.mean())
    if not mean > 0:  # no curvature anywhere (a flat energy): unit masses
        return np.ones((len(d), 2))
    return np.repeat(np.maximum(d, MASS_FLOOR * mean)[:, None], 2, axis=1)


def _step_scale(state, ctx) -> np.ndarray:
    """1/√m per vertex and coordinate, (V, 2): x̃ = √m x, so dx = (1/√m) dx̃."""
    return 1.0 / np.sqrt(vertex_masses(state, ctx))


def affine_box_step(state, ctx, modes) -> State:
    """One damped Newton step of the box strain on the affine energy (vertices carried by the
    strain); the state unchanged when it does not lower the energy."""
    Y = state.corners()
    _, D = state.assembler.diagonal(Y, mixed=True)
    ev = state.assembler.evaluate(Y, order=1, mixed=True)
    ctx.counters["hessian_diagonal"] = ctx.counters.get("hessian_diagonal", 0) + 1
    ctx.counters["energy_gradient"] += 1
    g, Dm = ev.dE_de[modes], D[np.ix_(modes, modes)]
    w = np.linalg.eigvalsh(Dm)
    if w[0] <= 0:
        return state
    de_m = -np.linalg.solve(Dm, g)
    big = np.abs(de_m).max()
    if big > BOX_MAX_STRAIN:
        de_m *= BOX_MAX_STRAIN / big
    for _ in range(6):
        de = np.zeros(3)
        de[modes] = de_m
        step = Step(np.zeros((state.nv, 2)), de)
        dY = state.dcorners(step)
        if ((state.mesh.cell_areas(Y + dY) > 0).all()
                and state.assembler.energy_change(Y, dY) < 0):
            return state.moved(state.apply(step))
        de_m = 0.5 * de_m
    return state


def fire(state, ctx, budget, handover=True) -> Outcome:
    """Run the first-order phase on ``state`` for at most ``budget`` steps.

    Returns
    -------
    Outcome
        ``handover`` (topology settled, forces small — or converged), ``collapsed``,
        ``stuck`` (steps refused ``MAX_BAD`` times in a row), ``vanishing`` (an edge going to
        zero that no T1 can take) or ``budget``.
    """
    opts = ctx.opts
    t_phase = time.perf_counter()
    box_modes = state.modes
    cell_ids = state.cell_ids
    state = State(state.model, state.mesh, False, cell_ids, state.vertex_ids)
    dt_max, dt = DT_MAX, 0.1 * DT_MAX
    dt_min = 0.02 * dt
    alpha, n_pos = ALPHA0, 0
    sv = _step_scale(state, ctx)
    changes_on = opts.t1 or opts.t2
    if changes_on and topology.pending(state, opts):  # the start's short edges
        state = topology.apply(state, opts, ctx.tlog, ctx.timings) or state
        if state.nv != len(sv):  # vertices renumbered (a T2, a dissolved two-fold vertex)
            sv = _step_scale(state, ctx)
    if len(box_modes):
        state = affine_box_step(state, ctx, box_modes)
    v = np.zeros((state.nv, 2))  # velocities in scaled coordinates
    ev = ctx.evaluate(state, 1, mixed=False)
    thr = topology.t1_threshold(state.mesh, opts)
    quiet, n_bad = 0, 0
    f_hand = FIRE_HANDOVER * ctx.force_scale
    out = None
    for it in range(budget):
        maxf = float(lengths(ev.gradient).max())
        ctx.n_fire += 1
        ctx.record("fire", state, ev.energy, maxf, 0.0)
        if maxf <= ctx.ftol or (handover and quiet >= FIRE_QUIET and maxf < f_hand):
            out = Outcome("handover", state, ev)
            break
        f = -ev.gradient * sv
        P = _dot(f, v)
        if P > 0:
            n_pos += 1
            if n_pos > N_DELAY:
                dt = min(dt * F_INC, dt_max)
                alpha *= F_ALPHA
        else:
            n_pos = 0
            if it >= N_DELAY:
                dt = max(dt * F_DEC, dt_min)
                alpha = ALPHA0
            v[:] = 0.0  # no half step back (see the module docstring)
        v[np.einsum("ij,ij->i", f, v) < 0] = 0.0  # local damping (see the module docstring)
        v += dt * f
        if P > 0:
            nf, nv = np.sqrt(_dot(f, f)), np.sqrt(_dot(v, v))
            if nf > 0:
                v = (1 - alpha) * v + alpha * (nv / nf) * f
        du = dt * sv * v
        mesh = state.mesh
        lmin = _shortest_edge_at_vertices(mesh)
        cap = np.minimum(LOCAL_MOVE * lmin, MAX_MOVE * ctx.L_ref)
        dn = lengths(du)
        over = dn > cap
        if over.any():
            du[over] *= (cap[over] / dn[over])[:, None]
        trial = mesh.with_geometry(mesh.vertices + du)  # its edges and areas are cached
        # No edge turns over in this step: each of its ends moves at most LOCAL_MOVE × its
        # length, so e_old · e_new ≥ (1 − 2 LOCAL_MOVE) L² > 0. A cell can still invert.
        L_min = float(trial.edge_lengths().min())
        urgent = L_min < topology.URGENT * thr
        scheduled = (it + 1) % opts.check_interval == 0
        ev_trial = None
        if scheduled or urgent:  # a topology check follows: the areas from the mesh
            bad = bool((trial.cell_areas() <= 0).any())
        else:  # the trial's evaluation is the next step's, and it carries the areas
            try:
                ev_trial = ctx.evaluate(state.moved(trial), 1, mixed=False, areas=True)
            except NonFiniteEnergy:  # a term undefined there (log A at an inverted cell):
                if not (trial.cell_areas() <= 0).any():  # refused if a cell inverted
                    raise
                ev_trial, bad = None, True
            else:
                A = ev_trial.cell_areas if ev_trial.cell_areas is not None else trial.cell_areas()
                bad = bool((A <= 0).any())
        if not bad and L_min < VANISHING * ctx.L_ref and not (
                changes_on and topology.pending(state.moved(trial), opts)):
            # an edge vanishing where no T1 can take it: the phase cannot go on (the driver
            # and Newton diagnose the singular state)
            state = state.moved(trial)
            out = Outcome("vanishing", state, ctx.evaluate(state, 1))
            break
        due = scheduled or bad or urgent
        if not bad:
            state = state.moved(trial)
            quiet += 1
        ev_new = None  # the evaluation after a topology change (with the areas)
        if due:
            coll = ctx.collapsed(state)
            if changes_on and topology.pending(state, opts):
                nv_old, n1, n_all = state.nv, ctx.tlog.n_t1, ctx.tlog.n_changes
                new = topology.apply(state, opts, ctx.tlog, ctx.timings)
                if new is not None:
                    # settled = a change rate below QUIET_RATE per cell (not "no change at all":
                    # at 10^5 cells some edge somewhere swaps every few steps, and FIRE never
                    # handed over); Newton takes the remaining swaps in deferred batches
                    n_changes = ctx.tlog.n_changes - n_all
                    if n_changes > QUIET_RATE * state.mesh.n_cells:
                        quiet = 0
                    state, bad = new, False  # the topology change was the way out
                    if state.nv != nv_old:  # vertices renumbered (T2, two-fold vertex)
                        v = np.zeros((state.nv, 2))
                    else:  # T1 keeps vertex ids; the swapped pairs start at rest
                        v[[x for r in ctx.tlog.t1[n1:] for x in r["edge"]]] = 0.0
                    # the new state's evaluation, needed next, carries its areas
                    ev_new, ev_mesh = ctx.evaluate(state, 1, mixed=False, areas=True), state.mesh
                    coll = ctx.collapsed(state, ev_new.cell_areas)
                    if state.nv != nv_old:  # (a T1 keeps the vertices and their masses)
                        sv = _step_scale(state, ctx)
            thr = topology.t1_threshold(state.mesh, opts)
            if len(coll):
                out = Outcome("collapsed", state, ctx.evaluate(state, 1), coll)
                break
        if bad:
            dt = max(dt * F_DEC, dt_min)
            v[:] = 0.0
            alpha, n_pos = ALPHA0, 0
            n_bad += 1
            if n_bad > MAX_BAD:
                out = Outcome("stuck", state, ctx.evaluate(state, 1))
                break
            continue
        n_bad = 0
        if len(box_modes) and (it + 1) % BOX_EVERY == 0:
            state = affine_box_step(state, ctx, box_modes)
        if (it + 1) % MASS_EVERY == 0:  # the masses follow the geometry
            sv = _step_scale(state, ctx)
        if ev_trial is not None and state.mesh is trial:
            ev = ev_trial
        elif ev_new is not None and state.mesh is ev_mesh:
            ev = ev_new
        else:  # a topology change or a box step moved the state
            ev = ctx.evaluate(state, 1, mixed=False)
    if out is None:
        out = Outcome("budget", state, ev)
    ctx.timings["fire"] += time.perf_counter() - t_phase
    out.state = State(out.state.model, out.state.mesh, ctx.opts.box, out.state.cell_ids,
                      out.state.vertex_ids)
    return out

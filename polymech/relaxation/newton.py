r"""The Newton phase: damped Newton at a fixed topology, vertices and box together.

Each iteration assembles the Hessian once and factorizes the damped vertex Hessian H + μ h̄ I
(no DOF pinned: the damping keeps the translations regular and the gradient has no
translation component) — the pattern never changes within a topology and is the one of the
final stability check, so the factorization's symbolic analysis is reused throughout — and
solves the box by its Schur complement (:mod:`~polymech.relaxation.state`).
μ is the Levenberg–Marquardt damping of the Jacobi-scaled system: raised until the damped
augmented matrix is positive definite (inertia of the factorization and of the box Schur
complement), so every step is a descent step even where H is indefinite or singular. Trial
steps are accepted on the ratio of actual to predicted energy decrease, the actual one
computed per element without cancellation, so the ratio stays meaningful down to forces of
1e-12. Where the model is exact (|ρ − 1| < ``NEWTON_EXACT``), the forces are far above the
tolerance and the damped matrix was definite, μ falls 10× (quadratic convergence); else by
at most 3×. Steps that invert a cell or make one self-intersecting are rejected; where they
spoil a few cells (at most ``LOCAL_CELLS`` of them) the step is first shortened at those
cells' vertices only (halved up to ``LOCAL_RETREAT`` times, the rest of the tissue taking its
full step) — at 10⁵ cells some cell folds at most trials, and each refusal cost a
factorization at a larger damping. A refused step (too little decrease, an inverted or folded
cell) is next halved (twice at most, far from the tolerance) before μ is raised, and no step
carries a rigid translation (an exact zero mode). Once the tolerances are met a few polishing
steps take the state to rounding level (moduli at a residual stress σ are off by O(σ)).

**Chord steps** (``RelaxOptions.chord``; on from ``CHORD_MIN_VERTICES`` vertices): after a
step whose quadratic model was exact, the factorization of its damped matrix is kept and the
next gradients are solved with it (modified Newton): one solve and one energy + gradient per
step, no assembly, no factorization. A chord step is kept while it lowers the energy, folds no
cell and contracts the residual by ``CHORD_RATE``; else a Newton step follows. Its rate is
set by the damping of the kept factorization (~10× per step in the last iterations of a
10⁴-cell Voronoi relaxation, where a Newton iteration costs ~6 chord steps).

The phase ends with an :class:`Outcome`: ``converged`` (hand over to the stability check),
``topology`` (a T1 or T2 is due: the driver applies the batch and comes back; T1s of edges
still above a quarter of the threshold are deferred to convergence, so that each symbolic
analysis serves more iterations and each batch holds more swaps; an edge whose turning over
inside a cell keeps refusing the steps is swapped whatever its length — geometrically the
T1 has happened), ``collapsed``,
``stalled`` (no acceptable step: the driver falls back to FIRE), ``slow`` (far from the
basin, the max force not halving: FIRE is cheaper there) or ``budget``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from .. import linalg
from ..mesh.validate import side_crossings
from ..tolerances import (CHORD_MIN_VERTICES, CHORD_RATE, DEFER_NEAR, FIRE_HANDOVER,
                          NEWTON_ACCEPT, NEWTON_EXACT, NEWTON_MU0, NEWTON_MU_MIN, NEWTON_SLOW,
                          STEP_WAIVER)
from . import topology
from .escape import line_search, lowest_vertex_mode
from .state import Step

log = logging.getLogger(__name__)

#: the damping falls 10× per exact step only while the max force exceeds this × the tolerance
FAST_DAMPING_ABOVE = 1e3

#: halvings of a refused damped step tried before the damping is raised (an energy change
#: each, against a factorization for a larger damping: at 10⁵ cells, after a T1 batch, the
#: damping otherwise rose 2000× over six factorizations with the step length barely
#: changing; 4 against 2: 327 against 349 s, 39 against 44 factorizations; at 10⁴ the same
#: paths)
BACKTRACK = 4

#: a damped step that inverts or folds at most this fraction of the cells is shortened there
#: (halved up to ``LOCAL_RETREAT`` times at their vertices) before the whole step is
LOCAL_CELLS = 0.01
LOCAL_RETREAT = 4

#: a Newton trial refused this many times because the same edge would turn over inside a
#: cell (the sides before and after it crossing) ends the phase with that edge swapped (T1)
FOLD_T1 = 3


def _turning_edge(mesh, c, i, j):
    """The edge between crossing sides i and j of cell c when they are one side apart (the
    cell folds around it), else None."""
    k = int(mesh.topology.sides[c])
    mid = None
    if (i + 2) % k == j:
        mid = (i + 1) % k
    elif (j + 2) % k == i:
        mid = (j + 1) % k
    if mid is None:
        return None
    return int(mesh.topology.edges.side[mesh.offsets[c] + mid])


@dataclass
class Outcome:
    """How a phase ended: ``kind``, the state reached, and the last evaluation there."""

    kind: str
    state: object
    evaluation: object = None
    cells: np.ndarray | None = None


def newton(state, ctx, slow_exit=True) -> Outcome:
    """Run damped Newton on ``state`` until converged, a topology change is due, collapse,
    a stall, slow progress far from the basin (``slow_exit``: the max force above the FIRE
    handover force and not halved in ``NEWTON_SLOW`` iterations) or the iteration budget
    (``ctx.opts.max_iter`` Newton iterations in all)."""
    opts = ctx.opts
    best_f, since_best = np.inf, 0
    f_far = FIRE_HANDOVER * ctx.force_scale
    mu, nu = NEWTON_MU0, 2.0
    polish_left, last_metric, last_step = opts.polish_steps, None, np.inf
    indefinite_streak = 0
    raised_before = 0.0
    step_tol = opts.step_tol * ctx.L_ref
    chord, ev_next = None, None
    # vertices of a step shortened locally; with T1s off none is: a fold there is an edge going
    # to zero that no swap can take, and the shortened steps walked the state onto it
    retreated = np.zeros(state.nv, dtype=bool) if opts.t1 else None
    use_chord = opts.chord == "on" or (opts.chord == "auto"
                                       and state.nv >= CHORD_MIN_VERTICES)
    while True:
        if ctx.n_newton >= opts.max_iter:
            return Outcome("budget", state)
        # after an accepted chord step its evaluation (gradient and stress only) is this one's
        ev, ev_next = (ev_next, None) if ev_next is not None else (ctx.evaluate(state, 2), None)
        maxf, smax, _ = ctx.metrics(state, ev)
        ctx.record("newton", state, ev.energy, maxf, smax)
        if maxf < 0.5 * best_f:
            best_f, since_best = maxf, 0
        else:
            since_best += 1
        if slow_exit and since_best >= NEWTON_SLOW and maxf > f_far:
            return Outcome("slow", state, ev)
        coll = ctx.collapsed(state)
        if len(coll) or ((opts.t1 or opts.t2) and topology.pending(state, opts, urgent=True)):
            return Outcome("topology" if not len(coll) else "collapsed", state, ev, coll)
        turning = [e for e, cnt in ctx.fold_counts.items()
                   if cnt >= FOLD_T1 and e not in ctx.unswappable]
        if opts.t1 and turning:
            ctx.fold_counts.clear()
            ctx.forced_t1 = turning
            return Outcome("topology", state, ev)
        metric = max(maxf, smax)
        met = maxf <= ctx.ftol and smax <= ctx.stol and (
            last_step <= step_tol
            or (maxf <= STEP_WAIVER * ctx.ftol and smax <= STEP_WAIVER * ctx.stol))
        near = met or (maxf <= DEFER_NEAR * ctx.force_scale and smax <= 1e3 * ctx.stol)
        if near and (opts.t1 or opts.t2) and topology.pending(state, opts):
            ctx.at_convergence = True  # the deferred swaps, before the last iterations
            return Outcome("topology", state, ev)
        polishing = False
        if met:
            if (polish_left > 0 and metric > 1e-15
                    and (last_metric is None or metric < 0.1 * last_metric)):
                polish_left -= 1
                polishing = True
            last_metric = metric
        if met and not polishing:
            if ev.hessian_upper is None:  # the stability check takes the Hessian
                ev = ctx.evaluate(state, 2)
            return Outcome("converged", state, ev)
        # ------------------------------------------ chord step (the last factorization reused)
        if chord is not None:
            t0 = time.perf_counter()
            trial = _chord_step(state, ev, ctx, chord, metric)
            ctx.timings["chord"] += time.perf_counter() - t0
            _count(ctx, "chord_steps" if trial is not None else "chord_refused")
            if trial is None:
                chord = None  # a Newton step follows (polishing too, as without chord steps)
            else:
                state, ev_next, last_step = trial
                ctx.n_newton += 1
                continue
        if ev.hessian_upper is None:
            ev = ctx.evaluate(state, 2)
        # ------------------------------------------ negative-curvature step (Newton creeps)
        if (opts.escape_saddles and indefinite_streak >= 4
                and ctx.n_curvature_steps < opts.max_curvature_steps):
            t0 = time.perf_counter()
            indefinite_streak = 0
            lm = lowest_vertex_mode(state, ev, ctx.fz, opts.zero_tol)
            found = None if lm is None or lm[0] >= 0 else line_search(state, lm[1], ctx.L_ref)
            ctx.timings["eigen"] += time.perf_counter() - t0
            if found is not None:
                ctx.n_curvature_steps += 1
                state = state.moved(state.apply(found[1]))
                mu, nu, last_step = NEWTON_MU0, 2.0, np.inf
                ctx.n_newton += 1
                continue
        # ------------------------------------------------------------ damped Newton step
        step, mu, nu, raised, chord = _damped_step(state, ev, ctx, mu, nu,
                                                   far=maxf > FAST_DAMPING_ABOVE * ctx.ftol,
                                                   indefinite=bool(raised_before),
                                                   retreated=retreated)
        chord = chord if use_chord else None
        ctx.n_newton += 1
        raised_before = raised
        indefinite_streak = indefinite_streak + 1 if raised else 0
        if step is None:
            if polishing:  # rounding level reached: go on to the stability check
                polish_left = 0
                continue
            return Outcome("stalled", state, ev)
        state = state.moved(step[0])
        last_step = step[1]


def _damped_step(state, ev, ctx, mu, nu, far=False, indefinite=False, retreated=None):
    """One accepted damped Newton step: ((new mesh, step size), mu, nu, raised, chord) or
    (None, mu, nu, raised, None) when no trial was acceptable; ``raised`` is the largest μ at
    which the damped matrix was indefinite (0 when none was); ``chord`` the step's
    factorization for :func:`_chord_step` where its quadratic model was exact (else None).
    ``far``: the max force is far above the tolerance (μ may fall 10×, refused steps are
    halved); ``indefinite``: the previous step met an indefinite damped matrix (then μ falls by
    3× at most); ``retreated`` (V,) bool: vertices at which a step of this phase was shortened
    (:func:`_local_retreat`; updated), None: no local shortening."""
    H = ev.hessian_upper  # the upper triangle: all a factorization takes
    h_bar = linalg.diag_scale(H)
    g, ge = ev.gradient, (ev.dE_de[state.modes] if state.relax_box else np.zeros(0))
    md = state.modes
    nb = len(md)
    B = np.empty((H.shape[0], 1 + nb))
    B[:, 0] = g.ravel()
    if nb:
        B[:, 1:] = ev.xi[:, md]
        D = ev.d2E_de2[np.ix_(md, md)]
        d_bar = max(float(np.abs(np.diag(D)).mean()), 1e-300)
        Xi_b = B[:, 1:]
    raised = 0.0
    for attempt in range(60):
        t0 = time.perf_counter()
        try:
            F = ctx.fz.factorize(H, shift=mu * h_bar, upper=True)
        except np.linalg.LinAlgError:
            F = None
        ctx.timings["factorization"] += time.perf_counter() - t0
        if ctx.n_newton == 0 and attempt == 0 and F is not None and F.inertia is not None:
            ctx.n_neg_start = F.inertia[1]  # below −μ0 h̄: the start is unstable (a saddle)
        if F is None or (F.inertia is not None and F.inertia[1] > 0):
            log.debug("mu %.3g: %s negative eigenvalue(s)", mu,
                      "?" if F is None else F.inertia[1])
            raised = max(raised, mu)
            mu *= 8.0
            continue
        t0 = time.perf_counter()
        PQ = F.solve(B)
        ctx.timings["solve"] += time.perf_counter() - t0
        p = PQ[:, 0]
        Q = S = None
        if nb:
            Q = PQ[:, 1:]
            S = D + mu * d_bar * np.eye(nb) - Xi_b.T @ Q
            S = 0.5 * (S + S.T)
            if np.linalg.eigvalsh(S)[0] <= 0:
                raised = max(raised, mu)
                mu *= 8.0
                continue
        du, de_m = _box_solve(p, Q, S, Xi_b if nb else None, ge)
        du = du.reshape(-1, 2)
        du = du - du.mean(axis=0)  # no rigid translation: an exact zero mode of every term,
        # in which the step is rounding noise amplified by 1/μ (a drift of the whole tissue)
        step = Step(du, state.box_step(de_m))
        pred = -state.quadratic(ev, step)
        if not (pred > 0) or not np.isfinite(pred):
            mu *= 4.0
            continue
        t0 = time.perf_counter()
        dY = state.dcorners(step)
        Y = state.corners()
        inverted, folds, spoiled = _spoiled(state, Y + dY)
        if inverted or folds:
            for c, i, j in folds:
                e = _turning_edge(state.mesh, c, i, j)
                if e is not None:
                    ctx.fold_counts[e] = ctx.fold_counts.get(e, 0) + 1
            # the step shortened at the few cells it inverts or folds, the rest of the tissue
            # taking it in full (same matrix): at 10⁵ cells some cell folds at most steps,
            # and each refusal cost a factorization at a larger damping
            local = (None if retreated is None
                     else _local_retreat(state, ev, step, Y, Y + dY, retreated, bad=spoiled))
            if local is not None:
                ctx.timings["line_search"] += time.perf_counter() - t0
                _count(ctx, "local_retreats")
                return (state.apply(local), local.size(ctx.L_ref)), mu, 2.0, raised, None
            # far from the tolerance, the halved step next (same matrix): at 10^4 cells a
            # fifth of the factorizations were a larger damping after such a refusal
            half = _backtrack(state, ev, step, Y) if far else None
            ctx.timings["line_search"] += time.perf_counter() - t0
            if half is not None:
                return (state.apply(half), half.size(ctx.L_ref)), 2.0 * mu, 2.0, raised, None
            mu *= 4.0
            nu = 2.0
            continue
        actual = -state.assembler.energy_change(Y, dY)
        ctx.timings["line_search"] += time.perf_counter() - t0
        rho = actual / pred
        log.debug("mu %.3g: rho %.4f, step %.3g", mu, rho, step.size(ctx.L_ref))
        if rho > NEWTON_ACCEPT:
            # ÷10 where the model is exact, the forces are still far above the tolerance and
            # the damped matrix was definite lately; near the tolerance (degenerate minima,
            # the floppy manifold above p*) the usual ÷3 at most, so that Newton does not
            # stride along zero modes with a vanishing damping; in an indefinite region (a
            # saddle left along its negative modes) ÷10 only met a refused factorization next
            exact = abs(rho - 1.0) < NEWTON_EXACT
            fast = exact and far and not (indefinite or raised)
            shrink = 0.1 if fast else max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            chord = (_Chord(F, ctx.fz.n_factorizations, Q, S, Xi_b if nb else None)
                     if exact else None)
            mu = max(mu * shrink, NEWTON_MU_MIN)
            return (state.apply(step), step.size(ctx.L_ref)), mu, 2.0, raised, chord
        t0 = time.perf_counter()
        half = _backtrack(state, ev, step, Y) if far else None
        ctx.timings["line_search"] += time.perf_counter() - t0
        if half is not None:  # the direction is good, the length was not: same matrix
            return (state.apply(half), half.size(ctx.L_ref)), 2.0 * mu, 2.0, raised, None
        mu *= nu
        nu *= 2.0
    return None, mu, nu, raised, None


@dataclass
class _Chord:
    """The damped augmented matrix of an accepted Newton step whose quadratic model was exact,
    factorized: ``F`` of H + μ h̄ I (valid while the factorizer has made ``n_fact``
    factorizations), and of the box's Schur complement Q = F⁻¹ Ξ_b, S (nb, nb), Ξ_b."""

    F: object
    n_fact: int
    Q: np.ndarray | None = None
    S: np.ndarray | None = None
    Xi_b: np.ndarray | None = None


def _box_solve(p, Q, S, Xi_b, ge):
    """The augmented solve's box part: (du (n,), de over the relaxed modes) from p = F⁻¹ g."""
    if Q is None:
        return -p, np.zeros(0)
    de_m = -np.linalg.solve(S, ge - Xi_b.T @ p)
    return -(p + Q @ de_m), de_m


def _chord_step(state, ev, ctx, chord, metric):
    r"""A chord (modified Newton) step: the gradient at ``ev`` (order 1 suffices) solved with the
    last exact step's factorization, z = −M_old⁻¹ [g; g_e]. Accepted, as (state, its order-1
    evaluation, step size), when it inverts and folds no cell, lowers the energy and contracts
    max(max force, max |σ|) from ``metric`` by ``CHORD_RATE`` at least; else None (a Newton
    step follows). Near a minimum the matrix changes by O(step) between iterations, and the
    chord contracts at the rate the kept factorization's damping allows (~10× per step
    measured) for one solve and one energy + gradient (no assembly, no factorization)."""
    if ctx.fz.n_factorizations != chord.n_fact:
        return None  # superseded (another factorization on the same factorizer)
    t0 = time.perf_counter()
    p = chord.F.solve(ev.gradient.ravel())
    ctx.timings["solve"] += time.perf_counter() - t0
    ge = ev.dE_de[state.modes] if chord.Q is not None else None
    du, de_m = _box_solve(p, chord.Q, chord.S, chord.Xi_b, ge)
    du = du.reshape(-1, 2)
    step = Step(du - du.mean(axis=0), state.box_step(de_m))
    dY = state.dcorners(step)
    Y = state.corners()
    inverted, folds = _refused(state, Y + dY)
    if inverted or folds or not (-state.assembler.energy_change(Y, dY) > 0):
        log.debug("chord at %.3g: %s", metric, "inverted or folded" if inverted or folds
                  else "no decrease")
        return None
    new = state.moved(state.apply(step))
    ev_new = ctx.evaluate(new, 1, mixed=True)
    maxf, smax, _ = ctx.metrics(new, ev_new)
    log.debug("chord: %.3g -> %.3g", metric, max(maxf, smax))
    if not max(maxf, smax) <= CHORD_RATE * metric:
        return None
    return new, ev_new, step.size(ctx.L_ref)


def _count(ctx, key):
    ctx.counters[key] = ctx.counters.get(key, 0) + 1


def _spoiled(state, Yn):
    """Why the corners ``Yn`` (nnz, 2) are no admissible state, from one area pass and one
    side-crossing pass: (a cell inverted, the first self-intersection (cell, side, side) of
    each side-count bucket — :func:`~polymech.mesh.validate.self_intersections` —, the ids of
    every cell inverted or folded, sorted and unique)."""
    mesh = state.mesh
    inverted = np.flatnonzero(mesh.cell_areas(Yn) <= 0)
    folds, bad = [], [inverted]
    for b, cross, i, j in side_crossings(mesh, Yn):
        if cross.any():
            c, k = np.argwhere(cross)[0]
            folds.append((int(b.cells[c]), int(i[k]), int(j[k])))
            bad.append(np.asarray(b.cells)[cross.any(axis=1)])
    return len(inverted) > 0, folds, np.unique(np.concatenate(bad))


def _refused(state, Yn):
    """(a cell inverted, the self-intersections (cell, side, side)) of the corners ``Yn``."""
    return _spoiled(state, Yn)[:2]


def _bad_cells(state, Yn) -> np.ndarray:
    """Ids of the cells that the corners ``Yn`` (nnz, 2) invert or fold (sorted, unique)."""
    return _spoiled(state, Yn)[2]


def _local_retreat(state, ev, step, Y, Yn, retreated, tries=LOCAL_RETREAT, bad=None):
    """The damped step with the vertices of the cells it inverts or folds moved by ½, ¼, … of
    their share (the other vertices by all of theirs, the box strain unchanged; cells the
    shortened step newly spoils join), when at most ``LOCAL_CELLS`` × the cells are spoiled,
    none of their vertices was shortened before in this phase (``retreated``, (V,) bool,
    marked on success) and the energy decrease passes ``NEWTON_ACCEPT`` against the model's
    prediction for the step as taken; else None. A fold is local, and halving the whole step
    (or raising the damping) for it costs the whole tissue its Newton step. Once per place:
    shortened step after shortened step towards the same fold walks the state onto it (an
    edge driven to zero length with T1s off), where the damping turns the step away.
    ``bad``: the cells ``Yn`` spoils, where the caller has them (:func:`_spoiled`)."""
    mesh = state.mesh
    bad = _bad_cells(state, Yn) if bad is None else bad
    limit = max(1, int(LOCAL_CELLS * mesh.n_cells))
    scale = np.ones(state.nv)
    for _ in range(tries):
        if not 0 < len(bad) <= limit:
            return None
        mask = np.zeros(mesh.n_cells, dtype=bool)
        mask[bad] = True
        verts = np.unique(mesh.indices[np.repeat(mask, np.diff(mesh.offsets))])
        if retreated[verts].any():
            return None
        scale[verts] *= 0.5
        du = step.du * scale[:, None]
        trial = Step(du - du.mean(axis=0), step.de)
        dY = state.dcorners(trial)
        bad = _bad_cells(state, Y + dY)
        if len(bad):
            continue
        pred = -state.quadratic(ev, trial)
        if not pred > 0:
            return None
        actual = -state.assembler.energy_change(Y, dY)
        log.debug("local retreat: rho %.4f at %d vertices", actual / pred, int((scale < 1).sum()))
        if not actual / pred > NEWTON_ACCEPT:
            return None
        retreated[scale < 1] = True
        return trial
    return None


def _backtrack(state, ev, step, Y, tries=None):
    """The damped step halved up to ``tries`` times until its actual energy decrease exceeds
    ``NEWTON_ACCEPT`` × the predicted one (a quadratic model that fails at full length along
    soft, strongly anharmonic directions, as near the rigidity transition, still holds at a
    fraction of it); None when none does. Spares a factorization at a larger damping."""
    for _ in range(BACKTRACK if tries is None else tries):
        step = step * 0.5
        pred = -state.quadratic(ev, step)
        if not (pred > 0):
            return None
        dY = state.dcorners(step)
        inverted, folds = _refused(state, Y + dY)
        if inverted or folds:
            return None
        actual = -state.assembler.energy_change(Y, dY)
        log.debug("backtrack: rho %.4f, step %.3g", actual / pred, step.size(1.0))
        if actual / pred > NEWTON_ACCEPT:
            return step
    return None

r"""Ground states: :func:`relax` composes the phases of a relaxation.

1. **FIRE** (:mod:`~polymech.relaxation.fire`) far from equilibrium: energy + gradient only, T1 and
   T2 checks every few steps, until the topology has settled.
2. **Newton** (:mod:`~polymech.relaxation.newton`) at a fixed topology, reusing the factorization's
   symbolic analysis; a T1/T2 that becomes due ends the phase, the driver applies the batch and
   Newton resumes (after a large batch, a batch met far from the basin, or a deferred batch
   that raised the forces above FIRE's hand-over force, FIRE first; the deferred batch, done
   near convergence, also takes the edges just above the threshold). A stall, or
   slow progress far from the basin (when the relaxation began with FIRE), falls back to FIRE.
3. **Stability** (:mod:`~polymech.relaxation.stability`): the converged state's pinned Hessian and
   box Schur complement; a negative mode is left by a line search along it
   (:mod:`~polymech.relaxation.escape`) and Newton resumes. The check is kept in the result: the
   Schur moduli of the same state reuse its factorization.

Every exit is a :class:`~polymech.status.Status` with a message; nothing is rewritten after
the fact except the vanishing-edge diagnosis of a state that stopped on a singular point.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from .. import linalg
from .. import geometry as geo
from ..errors import MeshError, ParameterError
from ..mesh import splits
from ..mesh.changes import t1_candidates
from ..mesh.validate import check_simple
from ..status import Status
from ..tolerances import FIRE_HANDOVER
from . import stability, topology
from .context import Context
from .escape import box_mode, line_search, lowest_vertex_mode
from .fire import fire
from .newton import newton
from .options import RelaxOptions
from .result import RelaxResult
from .state import State

log = logging.getLogger(__name__)

#: a topology batch touching more than this fraction of the cells sends Newton back to FIRE
BIG_BATCH = 0.005
#: FIRE steps of a fallback (Newton stalled or slow, or after a big topology batch or one met
#: far from the basin)
FALLBACK_STEPS = 2000
#: the deferred batch at convergence also takes the swappable edges below this × the T1
#: threshold: the re-equilibration after a batch moves edges near the threshold across it,
#: and each such edge was one more batch and one more Newton phase from a max force ~0.1
#: (10⁴ cells, seed 1: 41 -> 21 Newton iterations, 54 -> 33 factorizations). Kept below the
#: new edge of a swap (``t1_new_length`` × the threshold, and its cap of half the mean edge) so
#: that a swap just made is not taken back (:func:`_widen`)
DEFER_WIDEN = 1.3
#: fallbacks to FIRE after big batches, batches far from the basin or slow Newton progress, at
#: most (then Newton goes on); a stalled Newton falls back at most 3 times besides
MAX_FALLBACKS = 10


def relax(model, mesh, options: RelaxOptions | None = None, **kw) -> RelaxResult:
    """Relax ``mesh`` to a force-balanced, stable state of ``model``: vertices, the box (unless
    ``box=False``) and the topology (T1, T2; unless switched off).

    Parameters
    ----------
    model : Model
        Bound to ``mesh``'s topology.
    mesh : PolygonMesh
        Start state.
    options : RelaxOptions, optional
        Or keyword arguments of :class:`RelaxOptions` (which override ``options``).

    Returns
    -------
    RelaxResult
    """
    opts = options or RelaxOptions(**kw)
    if options is not None and kw:
        opts = dataclasses.replace(options, **kw)
    backend = linalg.resolve_backend(opts.solver, 2 * mesh.n_vertices)
    if backend in linalg.ITERATIVE:
        raise ParameterError(f"the relaxation needs a direct solver (Newton factorizes), not "
                             f"'{backend}'")
    fz = linalg.Factorizer(backend)
    ctx = Context(opts, fz, mesh, model)
    state = State(model, mesh, opts.box)
    max_t1 = opts.max_t1 if opts.max_t1 is not None else 10 * mesh.n_cells
    ev0 = ctx.evaluate(state, 1)
    f0 = float(geo.lengths(ev0.gradient).max())
    use_fire = opts.first_order == "fire" or (
        opts.first_order == "auto" and f0 > 1e-2 * ctx.force_scale)
    phase = "fire" if use_fire else "newton"
    fire_budget = opts.fire_max_iter
    status, message, stab, last_ev, coll = None, "", None, ev0, np.zeros(0, dtype=np.int64)
    budget = False  # stopped by the Newton iteration budget
    while status is None:
        if ctx.tlog.n_t1 > max_t1:
            status, message = Status.NOT_CONVERGED, f"more than {max_t1} T1 transitions; stopped"
            break
        if phase == "fire":
            out = fire(state, ctx, fire_budget)
            state, last_ev = out.state, out.evaluation
            if out.kind == "collapsed":
                status, coll = Status.COLLAPSED, out.cells
                break
            phase = "newton"
            continue
        # slow Newton goes back to FIRE only where the relaxation began with FIRE (a start far
        # from balance); from a near-balanced start (a generated lattice) Newton keeps going:
        # FIRE does not refuse folds, and very floppy lattices (p0 = 4.6, r = 1e3) then met a
        # T1 batch that tangled them
        out = newton(state, ctx, slow_exit=use_fire and ctx.n_fallbacks < MAX_FALLBACKS)
        state, last_ev = out.state, out.evaluation
        if out.kind == "topology":
            n_before = ctx.tlog.n_changes
            forced, ctx.forced_t1 = ctx.forced_t1, []
            at_convergence, ctx.at_convergence = ctx.at_convergence, False
            widen = _widen(opts) if at_convergence else 1.0
            new = topology.apply(state, opts, ctx.tlog, ctx.timings, forced, widen=widen)
            if new is None and forced:  # a turning edge that cannot be swapped: go on without
                ctx.unswappable.update(forced)
                continue
            if new is None:
                status = Status.NOT_CONVERGED
                message = "T1/T2 transitions are due but none could be applied"
                break
            state = new
            ctx.unswappable.clear()  # edge ids of the old topology
            ctx.fold_counts.clear()
            ctx.set_tolerances(state.model, state.mesh)
            batch = ctx.tlog.n_changes - n_before
            # an urgent batch met far from the basin (max force above FIRE's hand-over force,
            # in a relaxation that began with FIRE): the topology has not settled, and Newton's
            # long steps there keep shrinking edges (10⁴ cells, seed 2: 9 and 11 Newton
            # iterations at forces ~1, a T1 batch each, before the slow exit) — FIRE again
            big = batch > BIG_BATCH * state.mesh.n_cells
            f_far = FIRE_HANDOVER * ctx.force_scale
            far = (not big and not at_convergence and use_fire and out.evaluation is not None
                   and ctx.metrics(state, out.evaluation)[0] > f_far)
            # the deferred batch, done near convergence, that kicked the forces above the
            # hand-over force: FIRE settles them (10⁵ cells: five Newton iterations of 4–23 s
            # at forces 0.2–0.6 before the slow exit, against ~50 FIRE steps of 0.1 s)
            kicked = (not big and at_convergence and use_fire
                      and ctx.n_fallbacks < MAX_FALLBACKS
                      and ctx.metrics(state, ctx.evaluate(state, 1, mixed=False))[0] > f_far)
            if (big or far or kicked) and ctx.n_fallbacks < MAX_FALLBACKS:
                _fallback(ctx, "big_batch" if big else "far_batch" if far else "kicked_batch")
                phase, fire_budget = "fire", FALLBACK_STEPS
            continue
        if out.kind == "collapsed":
            status, coll = Status.COLLAPSED, out.cells
            break
        if out.kind == "budget":
            status, budget = Status.NOT_CONVERGED, True
            message = f"no convergence in {opts.max_iter} Newton iterations"
            break
        if out.kind == "slow":
            _fallback(ctx, "slow")
            phase, fire_budget = "fire", FALLBACK_STEPS
            continue
        if out.kind == "stalled":
            if ctx.counters.get("fallbacks_stalled", 0) < 3:
                _fallback(ctx, "stalled")
                phase, fire_budget = "fire", FALLBACK_STEPS
                continue
            status = Status.NOT_CONVERGED
            message = "Newton stalled (no acceptable step) and the FIRE fallback did not help"
            break
        # converged: is it a minimum, also against splitting a higher-order vertex (a mesh
        # from elsewhere)? Decided here, at force balance, where the energy change of a split
        # is its own: split at an unbalanced start, a vertex that is stable at balance had its
        # new edge shrink and swap back and forth (1000 T1s on a 100-cell tissue)
        if opts.t1 and opts.split_vertices:
            if len(splits.higher_order_vertices(state.mesh)):
                split = topology.resolve_vertices(state, opts, ctx.tlog, ctx.timings)
                if split is not None:
                    state = split
                    ctx.unswappable.clear()  # edge ids of the old topology
                    ctx.fold_counts.clear()
                    ctx.set_tolerances(state.model, state.mesh)
                    continue
            else:  # (a kept one gone since, by a T2)
                ctx.tlog.kept, ctx.tlog.unsplittable = {}, {}
        if not opts.escape_saddles:
            status = Status.OK
            break
        t0 = time.perf_counter()
        stab = stability.check(state, out.evaluation, fz, opts.zero_tol)
        ctx.timings["eigen"] += time.perf_counter() - t0
        if not stab.n_negative:
            status = Status.OK
            break
        if len(ctx.escapes) >= opts.max_escapes:
            status = Status.UNSTABLE
            message = (f"{stab.n_negative} negative mode(s) remain after {len(ctx.escapes)} "
                       "saddle escapes")
            break
        t0 = time.perf_counter()
        if stab.solve.modes.n_negative:
            lm = lowest_vertex_mode(state, out.evaluation, fz, opts.zero_tol)
        else:
            lm = box_mode(state, stab)
        found = None if lm is None or lm[0] >= 0 else line_search(state, lm[1], ctx.L_ref)
        ctx.timings["eigen"] += time.perf_counter() - t0
        if found is None:
            status = Status.UNSTABLE
            message = (f"{stab.n_negative} negative mode(s) but no descent along the lowest "
                       "one")
            break
        ctx.escapes.append({"eigenvalue": float(lm[0]), "energy_change": float(found[0]),
                            "energy_before": float(out.evaluation.energy)})
        log.info("left a saddle along a negative mode: lambda=%.3g, dE=%.3g", lm[0], found[0])
        state = state.moved(state.apply(found[1]))
        stab = None
    return _finish(ctx, state, status, message, stab, last_ev, coll, budget)


def _widen(opts) -> float:
    """The widening of the batch at convergence: DEFER_WIDEN, but below 0.9 × the new edge of
    a swap (``t1_new_length`` × the threshold, capped at half the mean edge)."""
    new_edge = min(opts.t1_new_length, 0.5 / opts.t1_threshold)
    return max(1.0, min(DEFER_WIDEN, 0.9 * new_edge))


def _fallback(ctx, reason):
    """Count a fall-back from Newton to FIRE (``counters['fallbacks_<reason>']``)."""
    key = f"fallbacks_{reason}"
    ctx.counters[key] = ctx.counters.get(key, 0) + 1


def simple_polygons(mesh) -> str:
    """'' when every cell is a simple polygon, else the problem (cell id)."""
    try:
        check_simple(mesh)
    except MeshError as exc:
        return str(exc)
    return ""


#: an edge shorter than this × the reference length at the end of a relaxation has vanished
VANISHED = 1e-4


def _sliding_edge(ctx, state, ev, lengths):
    """Id of the edge a relaxation that ran out of Newton iterations is sliding onto, or None:
    the shortest edge below the T1 threshold, that no T1 can take (or T1 is off), ending at the
    vertex of the largest force (above the tolerance). A shrinking edge keeps pulling its ends
    with its full tension whatever its length (the perimeter's kink at zero length), so the
    unbalanced force of a state sliding onto that kink sits there, at any length the
    iteration limit happens to stop it."""
    f = geo.lengths(ev.gradient)
    if not len(f) or len(f) != state.mesh.n_vertices or f.max() <= ctx.ftol:
        return None
    v = int(np.argmax(f))
    verts = state.mesh.topology.edges.verts
    cand = np.flatnonzero(((verts[:, 0] == v) | (verts[:, 1] == v))
                          & (lengths < ctx.opts.t1_threshold * float(lengths.mean())))
    if not len(cand):
        return None
    k = int(cand[np.argmin(lengths[cand])])
    if ctx.opts.t1 and len(t1_candidates(state.mesh, np.inf, among=[k])):
        return None  # a T1 can still take it (pending): not a kink the run is stuck on
    return k


#: Hessian eigenvalues within ± this × its mean |diagonal| are soft modes, those below −this ×
#: it negative modes (the diagnosis of a relaxation that ran out of Newton iterations)
SOFT_MODE = 1e-6
#: the Newton evaluations over which that diagnosis reports the energy change
CREEP_WINDOW = 50


def mode_counts(H, fz, vertices=None, below=None):
    """(negative, soft) eigenvalue counts of the vertex Hessian ``H`` (its sorted upper
    triangle, CSR): below −b·h̄, and within [−b·h̄, b·h̄) less the rigid modes there, for
    b = ``below`` (default ``SOFT_MODE``) and h̄ the mean |diagonal| — the inertia of H ∓ b·h̄·I
    by the factorizer ``fz`` (:func:`polymech.linalg.count_modes`) — or None where they
    cannot be counted.

    The two translations are exact zero modes at any state. An open patch (``vertices``
    (V, 2) given) has the rotation too, but away from force balance the straight rotation
    is no zero mode of H: its Rayleigh quotient (≈ g·x / |Jx|²) says where it lies, and it is
    taken off the band (or off the negative modes) it falls in."""
    H = linalg.SymmetricUpper(H)
    try:
        mc = linalg.count_modes(H, zero_tol=SOFT_MODE if below is None else below, backend=fz)
    except np.linalg.LinAlgError:
        return None
    if mc.n_negative is None or mc.n_zero is None:
        return None
    neg, band = mc.n_negative, mc.n_zero - 2  # the translations
    if vertices is not None:
        x = np.asarray(vertices, dtype=float)
        x = x - x.mean(axis=0)
        rot = np.column_stack([-x[:, 1], x[:, 0]]).ravel()
        q = float(rot @ (H @ rot)) / max(float(rot @ rot), 1e-300)
        if q < -mc.tau:
            neg -= 1
        elif q < mc.tau:
            band -= 1
    return max(neg, 0), max(band, 0)


def _creep(ctx, state, ev, maxf, smax) -> str:
    """Why a relaxation that ran out of Newton iterations did not finish, or '': the energy
    change over its last ``CREEP_WINDOW`` Newton evaluations, and the negative and soft modes
    of the final state (:func:`mode_counts`; ``counters['negative_modes']``,
    ``counters['soft_modes']``).

    Near the rigidity transition the line tensions are small and the Hessian has modes on a
    few vertices that are nearly flat: on a 10³-cell tissue at p0 = 3.9 that Newton could
    not finish, ten eigenvalues between 3e-8 and 3e-7 × h̄, each mode on 3–6 vertices (the
    relaxed minima of the same tissues have none below 1e-6 × h̄, the lowest at 2e-6 and
    6e-6). The gradient has 0.5 % of its norm on them, yet Newton's step along them
    (component / eigenvalue) is ~1e-3 of the mean edge, past the reach of the quadratic
    model (the energy rises there where it predicts a fall), and the state creeps down by
    ~1e-12 per iteration."""
    rows = [h for h in ctx.history if h[0] == "newton"][-CREEP_WINDOW:]
    if len(rows) < 2:
        return ""
    if ev.hessian_upper is None:
        ev = ctx.evaluate(state, 2, mixed=False)
    counts = mode_counts(ev.hessian_upper, ctx.fz,
                         None if state.mesh.periodic else state.mesh.vertices)
    fall = rows[0][1] - float(ev.energy)
    stress = f", max |stress| {smax:.2g}" if state.relax_box else ""
    text = (f"the energy fell by {fall:.2g} over the last {len(rows)} Newton evaluations "
            f"(max force {maxf:.2g}{stress})")
    if counts is None:
        return text
    neg, soft = counts
    ctx.counters["negative_modes"], ctx.counters["soft_modes"] = neg, soft
    if neg:
        text += (f"; the Hessian has {neg} negative mode(s) (eigenvalues below "
                 f"-{SOFT_MODE:g} × its mean diagonal), so the state is no minimum yet")
    if soft:
        text += (f"; {'and' if neg else 'the Hessian has'} {soft} soft mode(s) (eigenvalues "
                 f"within ±{SOFT_MODE:g} × its mean diagonal, rigid modes not counted), along "
                 f"which the energy is nearly flat and its quadratic model holds only over "
                 f"short steps, as near or above the rigidity transition")
    if neg or soft:
        text += ": raise max_iter (--max-iter)" + ("" if neg else ", or take the state as it is")
    return text


def _no_change_hint(opts, mesh, k) -> str:
    """Why no topology change took the vanishing edge ``k``."""
    if not opts.t1:
        return ("; T1 transitions are off (t1=False), and with them the dissolving of "
                "two-fold vertices")
    topo = mesh.topology
    if (topo.edge_degree[topo.edges.verts[k]] == 2).any():
        return ("; its two-fold end could not be dissolved (a cell there would keep fewer than "
                "three corners or stop being a simple counter-clockwise polygon, the side "
                "replacing it would cut a neighbour, or one cell lies on both sides of it)")
    deg = topo.edge_degree[topo.edges.verts[k]]
    if (deg >= 4).any():
        return (f"; no T1 is possible there: its end has {int(deg.max())} edges (a vertex of "
                "four or more cells, from the input; such vertices are tested for a split "
                "only at force balance, which this state did not reach)")
    return "; no T1 is possible there (not two trivalent vertices between four cells)"


def _finish(ctx, state, status, message, stab, ev, coll, budget=False) -> RelaxResult:
    opts = ctx.opts
    mesh = state.mesh
    if ev is None:
        ev = ctx.evaluate(state, 1)
    maxf, smax, stress = ctx.metrics(state, ev)
    if status == Status.NOT_CONVERGED and not message:
        message = f"max force {maxf:.3g} > {ctx.ftol:g}"
    if ctx.ftol > opts.force_tol or ctx.stol > opts.stress_tol:
        note = (f"tolerances raised to the rounding floor of this model (force {ctx.ftol:.2g}, "
                f"stress {ctx.stol:.2g}): its forces are sums of terms up to "
                f"~{ctx.ftol / 64 / 2.2e-16:.2g}")
        message = f"{message}; {note}" if message else note
    lengths = mesh.edge_lengths()
    min_edge = float(lengths.min()) if len(lengths) else float("nan")
    if status in (Status.NOT_CONVERGED, Status.OK) and min_edge < VANISHED * ctx.L_ref:
        k = int(np.argmin(lengths))
        a, b = (int(x) for x in mesh.topology.edges.verts[k])
        hint = _no_change_hint(opts, mesh, k)
        status = Status.SINGULAR
        message = (f"edge ({a}, {b}) vanishes (length {min_edge:.2g}, mean "
                   f"{float(lengths.mean()):.3g}): the perimeter term is not differentiable "
                   f"there and H grows like 1/length{hint}")
    elif status == Status.NOT_CONVERGED and budget and len(lengths):
        k = _sliding_edge(ctx, state, ev, lengths)
        if k is not None:
            a, b = (int(x) for x in mesh.topology.edges.verts[k])
            hint = _no_change_hint(opts, mesh, k)
            message = (f"{message}; edge ({a}, {b}) is vanishing (length "
                       f"{float(lengths[k]):.2g}, mean {float(lengths.mean()):.3g}) and the "
                       f"largest unbalanced force ({maxf:.2g}) is at its end: the state slides "
                       f"onto the perimeter's kink at zero length{hint}")
        else:
            creep = _creep(ctx, state, ev, maxf, smax)
            if creep:
                message = f"{message}; {creep}"
    if status in (Status.OK, Status.NOT_CONVERGED, Status.UNSTABLE):
        tangle = simple_polygons(mesh)
        if tangle:
            status, message = Status.SINGULAR, f"the final state is tangled: {tangle}"
    if status == Status.COLLAPSED:
        ids = state.cell_ids[coll]
        message = (f"{len(coll)} cell(s) collapsed to zero area (ids "
                   f"{', '.join(str(int(c)) for c in ids[:10])}{', ...' if len(ids) > 10 else ''}"
                   f"{'' if opts.t2 else '; T2 transitions are off'})")
    notes = []
    if status == Status.OK and ctx.escapes:
        notes.append(f"left {len(ctx.escapes)} saddle(s) along negative modes (lowest "
                     f"eigenvalue {min(e['eigenvalue'] for e in ctx.escapes):.3g}, energy "
                     f"{ctx.escapes[0]['energy_before']:.6g} -> {ev.energy:.6g})")
    elif status == Status.OK and ctx.n_neg_start:
        notes.append(f"left an unstable start (its Hessian had {ctx.n_neg_start} negative "
                     f"mode(s): a saddle region) along its negative modes; energy "
                     f"{ctx.history[0][1]:.6g} -> {ev.energy:.6g}, final state stable")
    if ctx.tlog.twofold:
        tw = ctx.tlog.twofold
        where = ", ".join(f"{a}|{b}" if b >= 0 else f"{a}|outside"
                          for a, b in (r["cells"] for r in tw[:5]))
        notes.append(f"{len(tw)} two-fold vertex(es) dissolved where an edge at one fell below "
                     f"the T1 threshold (between cells {where}{', ...' if len(tw) > 5 else ''})")
    if ctx.tlog.splits:
        sp = ctx.tlog.splits
        where = ", ".join("|".join(str(c) if c >= 0 else "outside" for c in r["pair"])
                          for r in sp[:5])
        notes.append(f"{len(sp)} vertex split(s) of vertices where four or more cells met (the "
                     f"new edge between cells {where}{', ...' if len(sp) > 5 else ''})")
    for rings, why in ((ctx.tlog.kept, "kept: no split lowers the energy there at first "
                        "order"),
                       (ctx.tlog.unsplittable, "left unsplit although a split lowers the "
                        "energy: every split tried folds a cell")):
        if rings:
            rr = list(rings.values())
            where = "; ".join(",".join(map(str, r)) for r in rr[:3])
            notes.append(f"{len(rr)} vertex(es) of four or more cells {why} (cells {where}"
                         f"{'; ...' if len(rr) > 3 else ''})")
    if ctx.tlog.n_t2:
        cells = [r["cell"] for r in ctx.tlog.t2]
        notes.append(f"{len(cells)} collapsing triangle(s) removed by T2 (cells "
                     f"{', '.join(map(str, cells[:10]))}{', ...' if len(cells) > 10 else ''})")
    if notes:
        message = "; ".join(([message] if message else []) + notes)
    ctx.record("done", state, ev.energy, maxf, smax, final=True)
    if stab is None or stab.mesh is not mesh:
        stab = None
        ctx.fz.close()
    ctx.timings["total"] = time.perf_counter() - ctx.t_start
    counters = dict(ctx.counters, factorizations=ctx.fz.n_factorizations,
                    analyses=ctx.fz.n_analyses, fire_steps=ctx.n_fire,
                    newton_iterations=ctx.n_newton)
    if ctx.tlog.twofold:
        counters["twofold_dissolved"] = len(ctx.tlog.twofold)
    if ctx.tlog.splits:
        counters["vertices_split"] = len(ctx.tlog.splits)
    if ctx.tlog.kept:
        counters["vertices_kept"] = len(ctx.tlog.kept)
    if ctx.tlog.unsplittable:
        counters["vertices_unsplittable"] = len(ctx.tlog.unsplittable)
    return RelaxResult(
        mesh=mesh, model=state.model, energy=float(ev.energy), max_force=maxf,
        stress=None if stress is None else np.asarray(stress, dtype=float), status=status,
        message=message, n_iter=ctx.n_newton, n_fire=ctx.n_fire, escapes=ctx.escapes,
        n_negative_modes=None if stab is None else stab.n_negative,
        n_negative_start=ctx.n_neg_start, n_t1=ctx.tlog.n_t1, n_t2=ctx.tlog.n_t2,
        t1_events=ctx.tlog.t1, t2_events=ctx.tlog.t2, twofold_events=ctx.tlog.twofold,
        split_events=ctx.tlog.splits, kept_vertices=list(ctx.tlog.kept.values()),
        t2_cells=np.asarray([r["cell"] for r in ctx.tlog.t2], dtype=np.int64),
        cell_ids=state.cell_ids, vertex_ids=state.vertex_ids,
        collapsed_cells=state.cell_ids[coll], min_edge=min_edge,
        force_tol=ctx.ftol, stress_tol=ctx.stol, history=ctx.history, timings=ctx.timings,
        counters=counters, linear=stab, solver=ctx.fz.backend,
    )

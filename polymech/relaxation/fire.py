r"""The first-order phase: FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020))
on vertices and box, with T1/T2 checks every few steps.

Far from equilibrium — a Voronoi start, right after many T1s — a step costs one energy +
gradient evaluation (no Hessian, no factorization), so the topology can settle cheaply; the
phase hands over to Newton once no topology change happened for ``FIRE_QUIET`` steps and the
max force is below ``FIRE_HANDOVER`` × the model's force scale.

Dynamics in mass-scaled coordinates: vertices have the mass h̄ (mean |diag H|), each relaxed box
mode the mass ∂²E/∂e_m² (its affine stiffness), so that every coordinate has the same natural
frequency scale and the time step is O(1). Semi-implicit Euler, FIRE 2.0's velocity mixing
after the velocity update, the half-step correction on uphill power, and an initial delay.
A step never moves a vertex by more than 5 % of the mean edge length, and a step that would
invert a cell is undone (time step halved, velocities zeroed).
"""

from __future__ import annotations

import time

import numpy as np

from ..tolerances import FIRE_HANDOVER, FIRE_QUIET
from . import topology
from .newton import Outcome
from .state import Step

N_DELAY, ALPHA0, F_INC, F_DEC, F_ALPHA = 20, 0.25, 1.1, 0.5, 0.99
MAX_MOVE = 0.05  # × mean edge length per step


def masses(state, ctx):
    """(vertex mass, box-mode masses (nb,)) from one local-Hessian pass at ``state``."""
    diag, d2E = state.assembler.diagonal(state.corners(), mixed=state.relax_box)
    ctx.counters["hessian_diagonal"] = ctx.counters.get("hessian_diagonal", 0) + 1
    h = float(np.abs(diag).mean()) or 1.0
    me = np.abs(np.diag(d2E))[state.modes] if state.relax_box else np.zeros(0)
    return h, np.where(me > 0, me, h * state.nv)


def fire(state, ctx, budget, handover=True) -> Outcome:
    """Run FIRE on ``state`` for at most ``budget`` steps; hand over (``Outcome('handover')``)
    once the topology has settled and forces are small, or end ``collapsed`` / ``budget``."""
    opts = ctx.opts
    t_phase = time.perf_counter()
    m_v, m_e = masses(state, ctx)
    sv, se = 1.0 / np.sqrt(m_v), 1.0 / np.sqrt(m_e)  # x̃ = √m x, so dx = s · dx̃
    dt_max, dt = 1.0, 0.1
    dt_min = 0.02 * dt
    alpha, n_pos = ALPHA0, 0
    v = np.zeros((state.nv, 2))  # velocities in scaled coordinates
    ve = np.zeros(len(state.modes))
    ev = ctx.evaluate(state, 1)
    quiet = 0
    f_hand = FIRE_HANDOVER * ctx.force_scale
    out = None
    for it in range(budget):
        maxf, smax, _ = ctx.metrics(state, ev)
        ctx.n_fire += 1
        ctx.record("fire", state, ev.energy, maxf, smax)
        if maxf <= ctx.ftol and smax <= ctx.stol:
            out = Outcome("handover", state, ev)
            break
        if handover and quiet >= FIRE_QUIET and maxf < f_hand:
            out = Outcome("handover", state, ev)
            break
        f = -ev.gradient * sv
        fe = -ev.dE_de[state.modes] * se if state.relax_box else np.zeros(0)
        P = float(np.vdot(f, v) + np.vdot(fe, ve))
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
            if np.any(v) or np.any(ve):
                state = state.moved(state.apply(Step(-0.5 * dt * v * sv,
                                                     state.box_step(-0.5 * dt * ve * se))))
            v[:] = 0.0
            ve[:] = 0.0
        v += dt * f
        ve += dt * fe
        if P > 0:
            nf = np.sqrt(np.vdot(f, f) + np.vdot(fe, fe))
            nv = np.sqrt(np.vdot(v, v) + np.vdot(ve, ve))
            if nf > 0:
                v = (1 - alpha) * v + alpha * (nv / nf) * f
                ve = (1 - alpha) * ve + alpha * (nv / nf) * fe
        step = Step(dt * v * sv, state.box_step(dt * ve * se))
        size = step.size(ctx.L_ref)
        if size > MAX_MOVE * ctx.L_ref:
            step = step * (MAX_MOVE * ctx.L_ref / size)
        dY = state.dcorners(step)
        if (state.mesh.cell_areas(state.corners() + dY) <= 0).any():
            dt = max(dt * F_DEC, dt_min)
            v[:] = 0.0
            ve[:] = 0.0
            alpha, n_pos = ALPHA0, 0
            continue
        state = state.moved(state.apply(step))
        quiet += 1
        if (it + 1) % opts.check_interval == 0:
            coll = ctx.collapsed(state)
            if (opts.t1 or opts.t2) and topology.pending(state, opts):
                nv_old, n1 = state.nv, ctx.tlog.n_t1
                new = topology.apply(state, opts, ctx.tlog, ctx.timings)
                if new is not None:
                    state = new
                    quiet = 0
                    if state.nv != nv_old:  # a T2 renumbered the vertices
                        v = np.zeros((state.nv, 2))
                    else:  # T1 keeps vertex ids; the swapped pairs start at rest
                        v[[x for r in ctx.tlog.t1[n1:] for x in r["edge"]]] = 0.0
                    coll = ctx.collapsed(state)
            if len(coll):
                ev = ctx.evaluate(state, 1)
                out = Outcome("collapsed", state, ev, coll)
                break
        ev = ctx.evaluate(state, 1)
    if out is None:
        out = Outcome("budget", state, ev)
    ctx.timings["fire"] += time.perf_counter() - t_phase
    return out

"""Viscoelastic moduli at 10^4 cells (issue 14): the fast route against the exact one and
against one static Schur moduli computation of the same state, and the time-domain protocol's
cost for one frequency.

    python benchmarks/bench_rheology.py [--cells 10000] [--seed 1] [--n-omega 100]
                                        [--state CACHE.npz] [--threads N] [--json OUT]

1. A disordered Voronoi tissue is relaxed once (p0 = 3.5, r = 1; ~1–2 min at 10^4 cells);
   ``--state`` caches the relaxed mesh for reruns.
2. Reference: ``schur_moduli`` of that state from scratch (assembly, mode count and
   factorization, solves) — best of ``--repeat`` (2) runs, as every timing here.
3. Fast route (``rheology(method="fast")``, from scratch, no reuse) at 100 frequencies over
   1e-4 … 1e4 for several tolerances: time, ratio to the Schur time, basis, the estimated
   error, and the true error against the exact route (max over ω of ‖ΔC*‖_F/‖C*‖_F, and of
   the loss alone); once more reusing the relaxation's factorization.
4. Exact route at the same 100 frequencies (real 2n PARDISO form), and SciPy's complex SuperLU
   at a few of them, per-frequency time.
5. Time-domain protocol (BDF2, 32 steps per period, 2 + 2 + 1 periods) at ω = 1: time per step
   and in all, its error against C*(iω) and against C*(s_h), and the cost of 1e-6 by BDF2's
   Δt² (extrapolated).

``--threads N`` sets the BLAS/MKL threads before numpy loads (the machine may be shared).
"""

import os
import sys


def _early_threads(argv):
    if "--threads" in argv:
        n = argv[argv.index("--threads") + 1]
        for k in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[k] = n


_early_threads(sys.argv)

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import polymech as pm  # noqa: E402
from polymech.response.rheology import complex_moduli  # noqa: E402
from polymech.response.rheology_time import oscillatory_strain  # noqa: E402

SHEAR = np.array([0.5, -0.5, 0.0])


def relaxed_state(args):
    if args.state and os.path.exists(args.state):
        z = np.load(args.state)
        mesh = pm.PolygonMesh(z["vertices"], z["offsets"], z["indices"], z["images"], z["box"])
        print(f"state read from {args.state}: {mesh.n_cells} cells")
        return pm.Model.vertex_model(mesh, args.p0, args.r), mesh, None, float("nan")
    m = pm.generate.voronoi(args.cells, args.seed)
    t = time.perf_counter()
    rres = pm.relax(pm.Model.vertex_model(m, args.p0, args.r), m)
    tr = time.perf_counter() - t
    print(f"relaxed {args.cells} cells in {tr:.1f} s: {rres.status}, {rres.n_t1} T1, "
          f"{rres.n_t2} T2, max force {rres.max_force:.1e}")
    if rres.status != "ok":
        raise SystemExit(f"relaxation failed: {rres.message}")
    if args.state:
        M = rres.mesh
        np.savez(args.state, vertices=M.vertices, offsets=M.offsets, indices=M.indices,
                 images=M.images, box=M.box)
    return rres.model, rres.mesh, rres, tr


def errors(C, ref):
    full = np.linalg.norm(C - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))
    loss = np.linalg.norm(C.imag - ref.imag, axis=(1, 2)) / np.linalg.norm(ref.imag, axis=(1, 2))
    return float(full.max()), float(loss.max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--p0", type=float, default=3.5)
    ap.add_argument("--r", type=float, default=1.0)
    ap.add_argument("--n-omega", type=int, default=100)
    ap.add_argument("--tols", type=float, nargs="*", default=[1e-2, 1e-4, 1e-6, 1e-8, 1e-10])
    ap.add_argument("--superlu", type=int, default=3, help="frequencies solved by SuperLU")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many timings")
    ap.add_argument("--state", help="cache of the relaxed mesh (.npz)")
    ap.add_argument("--threads", help="BLAS / MKL threads (set before numpy loads)")
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args(argv)
    omega = np.logspace(-4, 4, args.n_omega)
    out = {"cells": args.cells, "n_omega": args.n_omega, "threads": args.threads}

    model, mesh, rres, t_relax = relaxed_state(args)
    out["relax_seconds"] = t_relax
    print(f"{mesh.n_cells} cells, {mesh.n_vertices} vertices, {2 * mesh.n_vertices} DOFs")

    ts = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        s = pm.schur_moduli(model, mesh)
        ts.append(time.perf_counter() - t)
    t_schur = min(ts)
    print(f"static Schur moduli (from scratch): {t_schur:.2f} s (runs: "
          + ", ".join(f"{x:.2f}" for x in ts) + f"); G = {s.relaxed.G:.6f}, status {s.status}")

    def schur_time():
        t = time.perf_counter()
        pm.schur_moduli(model, mesh)
        ts.append(time.perf_counter() - t)
        return min(ts)

    t = time.perf_counter()
    ex = pm.rheology(model, mesh, omega, method="exact")
    t_exact = time.perf_counter() - t
    ref = ex.C
    out["exact"] = {"seconds": t_exact, "per_frequency": t_exact / len(omega),
                    "max_residual": float(ex.error_estimate.max()), "solver": ex.solver}
    print(f"exact route, {len(omega)} frequencies: {t_exact:.1f} s "
          f"({t_exact / len(omega):.2f} s per frequency, {ex.solver}), largest relative "
          f"residual {ex.error_estimate.max():.1e}, status {ex.status}")
    sub = omega[np.linspace(0, len(omega) - 1, args.superlu).astype(int)] if args.superlu else []
    if len(sub):
        t = time.perf_counter()
        su = pm.rheology(model, mesh, sub, method="exact", solver="superlu")
        t_su = time.perf_counter() - t
        idx = np.searchsorted(omega, sub)
        e_su = errors(su.C, ref[idx])[0]
        out["superlu"] = {"seconds": t_su, "per_frequency": t_su / len(sub),
                          "max_rel_diff_to_pardiso": e_su}
        print(f"complex SuperLU, {len(sub)} frequencies: {t_su:.1f} s "
              f"({t_su / len(sub):.2f} s per frequency); differs from the PARDISO real form "
              f"by {e_su:.1e}")

    rows = []
    for tol in args.tols:
        tf = np.inf
        for _ in range(args.repeat):  # best of: the machine may be shared
            t = time.perf_counter()
            f = pm.rheology(model, mesh, omega, tol=tol)
            tf = min(tf, time.perf_counter() - t)
        schur_time()  # Schur runs spread between the fast ones
        e, el = errors(f.C, ref)
        rows.append({"route": "fast", "tol": tol, "seconds": tf, "basis": f.n_basis,
                     "estimate": float(f.error_estimate.max()), "error": e, "loss_error": el,
                     "status": str(f.status), "n_factorizations": f.n_factorizations,
                     "timings": f.timings})
    if rres is not None:
        tf = np.inf
        for _ in range(args.repeat):
            t = time.perf_counter()
            f = pm.rheology(rres, None, omega, tol=1e-6)
            tf = min(tf, time.perf_counter() - t)
        e, el = errors(f.C, ref)
        rows.append({"route": "fast, reused factor.", "tol": 1e-6, "seconds": tf,
                     "basis": f.n_basis, "estimate": float(f.error_estimate.max()), "error": e,
                     "loss_error": el, "status": str(f.status),
                     "n_factorizations": f.n_factorizations, "timings": f.timings})
    t_schur = min(ts)
    for row in rows:
        row["ratio_to_schur"] = row["seconds"] / t_schur
    out["fast"] = rows
    print()
    print(f"ratios against the fastest of {len(ts)} static Schur runs, {t_schur:.2f} s")
    print(f"{'route':>22} {'tol':>8} {'seconds':>8} {'x Schur':>8} {'basis':>6} "
          f"{'estimate':>9} {'error':>9} {'loss err':>9} {'status':>8}")
    print(f"{'exact (real 2n)':>22} {'-':>8} {t_exact:8.2f} {t_exact / t_schur:8.2f} "
          f"{'-':>6} {'-':>9} {'(ref)':>9} {'(ref)':>9} {str(ex.status):>8}")
    for row in rows:
        print(f"{row['route']:>22} {row['tol']:8.0e} {row['seconds']:8.2f} "
              f"{row['ratio_to_schur']:8.2f} {row['basis']:6d} {row['estimate']:9.1e} "
              f"{row['error']:9.1e} {row['loss_error']:9.1e} {row['status']:>8}")
    f6 = pm.rheology(model, mesh, omega, tol=1e-6)
    slow = f6.slowest_rate
    print(f"\nslowest relaxation rate {slow:.3g} (longest relaxation time {1 / slow:.3g} ζ/(K A0))"
          f"; G' from {f6.relaxed.G:.5f} (relaxed) to {f6.affine.G:.5f} (affine); crossovers "
          f"{f6.crossover('G')}")

    # ---- time domain, one frequency
    w = 1.0
    t = time.perf_counter()
    td = oscillatory_strain(model, mesh, w, steps_per_period=32, ramp=2, settle=2, measure=1)
    t_td = time.perf_counter() - t
    G = complex_moduli(f6.at([w]))["G"][0]
    red = f6.reduced
    Cs = red.C_aff - red.transfer([td.symbol])[0] / red.area
    e_iw = abs(td.modulus - G) / abs(G)
    e_sh = abs(td.modulus - SHEAR @ Cs @ SHEAR) / abs(G)
    # BDF2's error falls as Δt²: the steps per period it needs for 1e-6 (5 periods, as here)
    steps_1e6 = 32 * np.sqrt(max(e_iw, 1e-300) / 1e-6)
    sec_1e6 = steps_1e6 * 5 * td.seconds_per_step
    fast6 = next((r for r in rows if r["route"] == "fast" and r["tol"] == 1e-6), None)
    out["time_domain"] = {"omega": w, "seconds": t_td, "steps": td.n_steps,
                          "seconds_per_step": td.seconds_per_step,
                          "newton_per_step": td.newton_iterations / td.n_steps,
                          "error_vs_iw": e_iw, "error_vs_symbol": e_sh,
                          "steps_per_period_for_1e-6": steps_1e6,
                          "extrapolated_seconds_for_1e-6": sec_1e6}
    print(f"time domain (BDF2, 32 steps/period, ramp 2 + settle 2 + measure 1 periods, "
          f"{td.n_steps} steps): {t_td:.1f} s, {td.seconds_per_step * 1e3:.1f} ms per step "
          f"({td.newton_iterations / td.n_steps:.2f} chord iterations); G* error "
          f"{e_iw:.1e} against C*(iω) (the Δt error), {e_sh:.1e} against C*(s_h) (transient "
          "and non-linear floor)")
    print(f"  for 1e-6 BDF2 needs ~{steps_1e6:.0f} steps per period: ~{sec_1e6:.0f} s for this "
          f"one frequency, against "
          + (f"{fast6['seconds']:.1f} s for all {len(omega)} by the fast route at tol 1e-6"
             if fast6 else "the fast route"))
    if np.isfinite(slow):
        print(f"  (a transient at the slowest rate lives {1 / slow:.3g} time units, "
              f"{w / slow / (2 * np.pi):.0f} periods; the smooth ramp hardly excites it)")
    out["schur_seconds"] = ts
    print("static Schur runs: " + ", ".join(f"{x:.2f}" for x in ts) + " s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Disordered tissue at real sizes: relaxations of periodic Voronoi tissues (issue 10 targets).

    python benchmarks/bench_relax.py [--sizes 1000 10000 100000] [--seeds 1 2 3]
                                     [--p0 3.5] [--near 3.9] [--near-sizes 1000 10000]
                                     [--out benchmarks/results/relax.txt]

For every (N, seed) in its own subprocess (peak memory is its own): generate the Voronoi tissue,
relax it (FIRE, Newton, T1/T2, stability check; p0 = 3.5, r = 1), then time

* one bare factorization of its final Hessian (pinned, fresh PARDISO: symbolic analysis +
  numeric factorization, median of 3) — the unit of the targets,
* the moduli stage after the relaxation (Schur moduli reusing the relaxation's final
  factorization),
* energy + gradient and the Hessian assembly at the final state (medians of 5): H/(E+g) is
  the upper triangle as assembled (what Newton and the factorizations take), Hf/(E+g) the
  full symmetric CSR matrix built from it (``Evaluation.hessian``),

and print one row per run: status, max force, |stress|, negative modes, T1/T2, relaxation time
and its ratio to the bare factorization, the moduli-stage ratio, the assembly ratio, the
profile of the relaxation by stage. ``--near`` adds runs at p0 near the transition (3.9) for
the sizes below 10^5.
"""

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time


def one(n, seed, p0):
    import numpy as np

    import polymech as pm
    from polymech import linalg

    out = {"n": n, "seed": seed, "p0": p0}
    t = time.perf_counter()
    mesh = pm.generate.voronoi(n, seed=seed)
    out["generate"] = time.perf_counter() - t
    model = pm.Model.vertex_model(mesh, p0, 1.0)
    t = time.perf_counter()
    rr = pm.relax(model, mesh)
    out["relax"] = time.perf_counter() - t
    out.update(status=str(rr.status), message=rr.message[:160], max_force=rr.max_force,
               stress=float(np.abs(rr.stress).max()), n_negative=rr.n_negative_modes,
               n_t1=rr.n_t1, n_t2=rr.n_t2, counters=rr.counters,
               timings={k: round(v, 2) for k, v in rr.timings.items()})
    state, model = rr.mesh, rr.model
    t = time.perf_counter()
    res = pm.schur_moduli(model, state, reuse=rr.linear)
    out["moduli"] = time.perf_counter() - t
    out["moduli_status"] = str(res.status)
    out["G"], out["K"] = res.relaxed.G, res.relaxed.K
    asm = model.assembler
    Y = state.corners() if hasattr(state, "corners") else state.corner_positions()
    ev = asm.evaluate(Y, order=2, mixed=False)
    ts1, ts2, ts3 = [], [], []
    for _ in range(5):
        t = time.perf_counter()
        asm.evaluate(Y, order=1, mixed=False)
        ts1.append(time.perf_counter() - t)
        t = time.perf_counter()
        e2 = asm.evaluate(Y, order=2, mixed=False)  # the upper triangle: what Newton factorizes
        ts2.append(time.perf_counter() - t)
        e2.hessian  # noqa: B018 - the full symmetric CSR matrix, built on first access
        ts3.append(time.perf_counter() - t)
    out["energy_gradient"], out["hessian"] = statistics.median(ts1), statistics.median(ts2)
    out["hessian_full"] = statistics.median(ts3)
    H = linalg.constrain(ev.hessian, [0, 1], linalg.diag_scale(ev.hessian))
    A = linalg.add_diagonal(H, 1e-8 * linalg.diag_scale(H))
    tf = []
    for _ in range(3):
        fz = linalg.Factorizer("pardiso" if "pardiso" in linalg.available_backends()
                               else "superlu")
        t = time.perf_counter()
        fz.factorize(A)
        tf.append(time.perf_counter() - t)
        fz.close()
    out["factorization"] = statistics.median(tf)
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3])
    ap.add_argument("--p0", type=float, default=3.5)
    ap.add_argument("--near", type=float, default=3.9)
    ap.add_argument("--near-sizes", type=int, nargs="*", default=None,
                    help="sizes of the --near runs (default: the sizes below 10^5)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--one", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        n, seed, p0 = int(args.one[0]), int(args.one[1]), float(args.one[2])
        print(json.dumps(one(n, seed, p0)))
        return 0
    cases = [(n, s, args.p0) for n in args.sizes for s in args.seeds]
    if args.near:
        near = args.near_sizes if args.near_sizes is not None else [
            n for n in args.sizes if n < 100000]
        cases += [(n, s, args.near) for n in near for s in args.seeds[:1]]
    rows = []
    head = (f"{'N':>7} {'seed':>4} {'p0':>4} {'status':>13} {'max f':>8} {'|σ|':>8} {'neg':>3} "
            f"{'T1':>6} {'T2':>3} {'relax s':>8} {'fact s':>7} {'relax/f':>7} {'mod/f':>6} "
            f"{'H/(E+g)':>7} {'Hf/(E+g)':>8} {'MiB':>6}")
    lines = [head, "-" * len(head)]
    print(head, flush=True)
    for n, s, p0 in cases:
        p = subprocess.run([sys.executable, __file__, "--one", str(n), str(s), str(p0)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            print(f"{n:>7} {s:>4} {p0:>4} failed: {p.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        rows.append(r)
        line = (f"{n:>7} {s:>4} {p0:>4} {r['status']:>13} {r['max_force']:8.1e} "
                f"{r['stress']:8.1e} {str(r['n_negative']):>3} {r['n_t1']:>6} {r['n_t2']:>3} "
                f"{r['relax']:8.1f} {r['factorization']:7.3f} "
                f"{r['relax'] / r['factorization']:7.1f} {r['moduli'] / r['factorization']:6.2f} "
                f"{r['hessian'] / r['energy_gradient']:7.2f} "
                f"{r['hessian_full'] / r['energy_gradient']:8.2f} {r['peak_mib']:6.0f}")
        lines.append(line)
        lines.append(f"{'':>13} profile [s] {r['timings']}  counters {r['counters']}")
        print(line, flush=True)
        print(lines[-1], flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("\n".join(lines) + "\n")
            fh.write(json.dumps(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Time and memory of every stage of the whole job on hexagonal meshes, 10^3 – 10^6 cells,
and the scaling exponents α of time ∝ N^α (issue 10: the 10^6-cell mesh within 16 GiB).

    python benchmarks/bench_pipeline.py [--sizes 1000 10000 100000 1000000] [--repeat 3]
                                        [--solvers pardiso superlu] [--out FILE]

Each (size, solver) runs in a fresh subprocess so that its peak memory (max RSS) is its own.
Stages: generation; the first assembly (it builds the CSR pattern); energy + gradient and the
Hessian assembly (medians of ``--repeat``); the ground state (vertices and box relax: Newton;
the hexagonal start needs only the box and a few steps); one bare factorization of the final
pinned Hessian (fresh analysis + numeric); the moduli stage after the relaxation (it reuses
the relaxation's final factorization). α is fitted over the sizes run. Peak memory (max RSS)
is recorded after the relaxation, after the moduli (the user's job: the 16 GiB target) and
after the benchmark's own extra factorization. "hessian" is the upper triangle as assembled
(what Newton and the factorizations take; ``Evaluation.hessian`` builds the full matrix).
"""

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

import numpy as np


def one(n, solver, repeat):
    import polymech as pm
    from polymech import linalg

    out = {"n": n, "solver": solver}
    side = max(2, int(round(np.sqrt(n) / 2)) * 2)
    t = time.perf_counter()
    mesh = pm.generate.hexagonal(side, side)
    out["cells"] = mesh.n_cells
    out["generate"] = time.perf_counter() - t
    model = pm.Model.vertex_model(mesh, 3.0, 0.1)
    asm = model.assembler
    Y = mesh.corner_positions()
    t = time.perf_counter()
    asm.evaluate(Y, order=2, mixed=True)
    out["assembly_first"] = time.perf_counter() - t
    t1, t2 = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        asm.evaluate(Y, order=1, mixed=False)
        t1.append(time.perf_counter() - t)
        t = time.perf_counter()
        asm.evaluate(Y, order=2, mixed=False)
        t2.append(time.perf_counter() - t)
    out["energy_gradient"], out["hessian"] = statistics.median(t1), statistics.median(t2)
    out["peak_before_relax_MiB"] = _peak()
    t = time.perf_counter()
    rr = pm.relax(model, mesh, solver=solver)
    out["relax"] = time.perf_counter() - t
    out["peak_relax_MiB"] = _peak()
    out["relax_status"] = str(rr.status)
    out["newton_iter"] = rr.n_iter
    t = time.perf_counter()
    res = pm.schur_moduli(rr.model, rr.mesh, solver=solver, reuse=rr.linear)
    out["moduli"] = time.perf_counter() - t
    out["G"], out["K"] = res.relaxed.G, res.relaxed.K
    out["pipeline_peak_MiB"] = _peak()  # generate + relax + moduli: the user's job
    state, final_model = rr.mesh, rr.model
    if rr.linear is not None:
        rr.linear.factorizer.close()
    del rr, res, asm, model
    ev = final_model.evaluate(state, order=2, mixed=False)
    H = linalg.constrain(ev.hessian, [0, 1], linalg.diag_scale(ev.hessian))
    out["dofs"], out["nnz"] = H.shape[0], H.nnz
    fz = linalg.Factorizer(solver)
    t = time.perf_counter()
    fz.factorize(linalg.add_diagonal(H, 1e-8 * linalg.diag_scale(H)))
    out["factorization"] = time.perf_counter() - t
    fz.close()
    out["peak_MiB"] = _peak()
    return out


def _peak():
    """Max RSS of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def alpha(rows, key):
    x = np.log([r["cells"] for r in rows])
    y = np.log([max(r[key], 1e-9) for r in rows])
    return float(np.polyfit(x, y, 1)[0]) if len(rows) > 1 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--solvers", nargs="*", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=None)
    ap.add_argument("--one", nargs=2, metavar=("N", "SOLVER"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one(int(args.one[0]), args.one[1], args.repeat)))
        return 0
    from polymech.linalg import available_backends

    solvers = args.solvers or [b for b in available_backends() if b != "dense"][:1]
    rows = []
    for s in solvers:
        for n in args.sizes:
            p = subprocess.run([sys.executable, __file__, "--one", str(n), s, "--repeat",
                                str(args.repeat)], capture_output=True, text=True)
            if p.returncode != 0:
                print(f"{n} {s}: failed\n{p.stderr[-1500:]}", file=sys.stderr)
                continue
            rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
            print(f"  done {rows[-1]['cells']} cells, {s}", file=sys.stderr, flush=True)
    cols = ["cells", "solver", "dofs", "generate", "assembly_first", "energy_gradient",
            "hessian", "relax", "newton_iter", "relax_status", "factorization", "moduli",
            "peak_relax_MiB", "pipeline_peak_MiB", "peak_MiB"]
    fmt = {"generate": "{:.2f}", "assembly_first": "{:.2f}", "energy_gradient": "{:.4f}",
           "hessian": "{:.4f}", "relax": "{:.2f}", "factorization": "{:.3f}",
           "moduli": "{:.3f}", "peak_MiB": "{:.0f}", "peak_relax_MiB": "{:.0f}",
           "pipeline_peak_MiB": "{:.0f}"}
    lines = [" | ".join(f"{c:>15}" for c in cols)]
    lines.append("-" * len(lines[0]))
    for r in rows:
        lines.append(" | ".join(f"{fmt.get(c, '{}').format(r[c]):>15}" for c in cols))
    lines.append("times in seconds (energy_gradient, hessian: medians of --repeat); max RSS "
                 "of the process: peak_relax_MiB after the relaxation, pipeline_peak_MiB after "
                 "the moduli (generate + relax + moduli: the job), peak_MiB after the "
                 "benchmark's extra bare factorization")
    for s in solvers:
        rs = [r for r in rows if r["solver"] == s]
        if len(rs) > 1:
            lines.append(f"{s}: alpha (time ∝ N^alpha) assembly {alpha(rs, 'hessian'):.2f}, "
                         f"energy+gradient {alpha(rs, 'energy_gradient'):.2f}, factorization "
                         f"{alpha(rs, 'factorization'):.2f}, relax {alpha(rs, 'relax'):.2f}, "
                         f"generate {alpha(rs, 'generate'):.2f}")
        for r in rs:
            lines.append(f"{s} {r['cells']:>8}: hessian / (energy+gradient) = "
                         f"{r['hessian'] / r['energy_gradient']:.2f}, moduli / factorization = "
                         f"{r['moduli'] / r['factorization']:.2f}")
    print("\n".join(lines))
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("\n".join(lines) + "\n" + json.dumps(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

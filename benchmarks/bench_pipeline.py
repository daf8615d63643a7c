"""Time and memory of every stage of the core pipeline, hexagonal and Voronoi, 10^3–10^5 cells.

    python benchmarks/bench_pipeline.py [--sizes 1000 10000 100000] [--repeat 3]
                                        [--solvers pardiso superlu]

Each (mesh, size, solver) runs in a fresh subprocess so that peak memory (max RSS) is its own.
Stages: mesh generation; first assembly (builds the CSR pattern); one assembly (median of
``--repeat``); ground state (Newton over vertices and box; Voronoi meshes relax with T1
transitions, capped at 300 Newton iterations, 30 at 10^5 cells — the status column says how the
relaxation ended, the algebra is timed either way); mode counting (two factorizations, H ± τI);
the Schur solves. Printed as a table, with the solver ratio where more than one solver ran.
"""

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time


def one(kind, n, solver, repeat):
    import numpy as np

    import polymech as pm
    from polymech import solvers
    from polymech.moduli import free_dofs

    out = {"kind": kind, "n": n, "solver": solver}
    t = time.perf_counter()
    if kind == "hexagonal":
        side = max(2, int(round(np.sqrt(n) / 2)) * 2)
        mesh = pm.generate.hexagonal(side, side)
    else:
        mesh = pm.generate.voronoi(n, seed=1)
    out["cells"] = mesh.n_cells
    out["generate"] = time.perf_counter() - t
    model = pm.Model.vertex_model(mesh, 3.0, 0.1)
    t = time.perf_counter()
    model.evaluate(mesh)
    out["assembly_first"] = time.perf_counter() - t
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        model.evaluate(mesh)
        ts.append(time.perf_counter() - t)
    out["assembly"] = statistics.median(ts)
    t = time.perf_counter()
    opts = dict(solver=solver)
    if kind == "voronoi":
        # with T1 transitions a Voronoi tissue relaxes to a true minimum, in a few hundred
        # Newton steps; the 10^5-cell run is capped (its status column says how it ended)
        opts["max_iter"] = 300 if n <= 10000 else 30
    r = pm.relax(model, mesh, **opts)
    out["ground_state"] = time.perf_counter() - t
    out["newton_iter"] = r.n_iter
    out["relax_status"] = r.status
    out["n_t1"] = r.n_t1
    state = r.mesh
    model = r.model  # T1 swaps change the topology
    ev = model.evaluate(state)
    fr = free_dofs(state)
    H = ev.hessian[fr][:, fr].tocsr()
    out["dofs"] = H.shape[0]
    out["nnz"] = H.nnz
    fz = solvers.Factorizer(solver)
    t = time.perf_counter()
    mc = solvers.count_modes(H, 1e-8, fz)
    out["factorization"] = time.perf_counter() - t
    t = time.perf_counter()
    X, rep = solvers.pinv_solve(H, ev.xi[fr], mc.factor_plus, mc.tau,
                                singular=bool(mc.n_zero) if mc.n_zero is not None else True)
    out["solves"] = time.perf_counter() - t
    out["zero_modes"] = mc.n_zero
    A = state.area()
    C = ev.d2E_de2 / A - (ev.xi[fr].T @ X) / A
    out["G"] = float(pm.Moduli.from_C(C).G)
    out["peak_MiB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--kinds", nargs="*", default=["hexagonal", "voronoi"])
    ap.add_argument("--solvers", nargs="*", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--one", nargs=3, metavar=("KIND", "N", "SOLVER"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one[0], int(args.one[1]), args.one[2], args.repeat)))
        return
    from polymech.solvers import available_backends

    solvers = args.solvers or [b for b in available_backends() if b != "dense"][:1]
    rows = []
    for kind in args.kinds:
        for n in args.sizes:
            for s in solvers:
                p = subprocess.run([sys.executable, __file__, "--one", kind, str(n), s,
                                    "--repeat", str(args.repeat)], capture_output=True,
                                   text=True)
                if p.returncode != 0:
                    print(f"{kind} {n} {s}: failed\n{p.stderr[-2000:]}", file=sys.stderr)
                    continue
                rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
                r = rows[-1]
                print(f"  done {kind} {r['cells']} {s}", file=sys.stderr)
    cols = ["kind", "cells", "solver", "dofs", "generate", "assembly_first", "assembly",
            "ground_state", "newton_iter", "relax_status", "factorization", "solves",
            "zero_modes", "peak_MiB"]
    fmt = {"generate": "{:.2f}", "assembly_first": "{:.2f}", "assembly": "{:.3f}",
           "ground_state": "{:.2f}", "factorization": "{:.3f}", "solves": "{:.3f}",
           "peak_MiB": "{:.0f}"}
    head = " | ".join(f"{c:>14}" for c in cols)
    print(head)
    print("-" * len(head))
    for r in rows:
        print(" | ".join(f"{fmt.get(c, '{}').format(r[c]):>14}" for c in cols))
    print("times in seconds (assembly: median of --repeat); peak_MiB = max RSS of the run")
    if len(solvers) > 1:
        base = solvers[0]
        for r in rows:
            if r["solver"] == base:
                continue
            ref = next((q for q in rows if q["solver"] == base and q["kind"] == r["kind"]
                        and q["cells"] == r["cells"]), None)
            if ref:
                print(f"{r['kind']:>10} {r['cells']:>7} cells: factorization {r['solver']} / "
                      f"{base} = {r['factorization'] / ref['factorization']:.1f}x, "
                      f"ground state {r['ground_state'] / ref['ground_state']:.1f}x")


if __name__ == "__main__":
    main()

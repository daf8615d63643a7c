"""User-defined energy terms against the built-in hand-written kernels (issue 15).

    python benchmarks/bench_user_terms.py [--cells 10000 100000] [--repeat 3]
                                          [--pipeline 10000] [--pipeline-kind hexagonal|voronoi]

Part 1, assembly: on a periodic Voronoi tiling of N cells (seed 1) with random per-cell K, A0,
Γ, P0, the built-in vertex model (AreaElasticity + PerimeterElasticity) against the same energy
written as two user cell terms (``examples/terms/vertex_model.py``). Timed: one full evaluation
at order 2 with the mixed derivatives (energy, gradient, sparse Hessian, Ξ, ∂E/∂e, ∂²E/∂e² —
what every Newton step and the Schur moduli assemble), one at order 1 (a FIRE step), and one
energy change (a line-search trial); best of ``--repeat`` after a warm-up, the built-in and
user calls interleaved (a shared machine's load hits both alike). The JAX compile
time (every side count, orders 1 and 2) is reported separately, as is the largest relative
difference of the Hessians.

Part 2, pipeline: :func:`polymech.compute_moduli` (relax vertices and box, Schur moduli) on a
mesh of about ``--pipeline`` cells — a hexagonal lattice with random vertex displacements of
5 % of the edge (Newton has work to do), or a Voronoi tiling — for the built-in vertex model,
the user-term re-implementation, and the built-in model plus a custom term (the gallery's
anisotropic line tension). Compile time is excluded by a warm-up (every kernel the mesh needs).

Each size runs in its own subprocess (fresh JAX caches, own peak memory).
"""

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fs, repeat):
    """Best-of-``repeat`` seconds of each callable, the calls interleaved so that every
    candidate sees the same load of a shared machine."""
    ts = [[] for _ in fs]
    for _ in range(repeat):
        for f, t in zip(fs, ts):
            t0 = time.perf_counter()
            f()
            t.append(time.perf_counter() - t0)
    return [min(t) for t in ts]


def _terms(pm, mesh, p, user):
    from polymech.energy.user_files import load_function

    if not user:
        return [pm.AreaElasticity(p["K"], p["A0"]), pm.PerimeterElasticity(p["Gamma"], p["P0"])]
    f = lambda n: load_function(ROOT / "examples" / "terms" / "vertex_model.py", n)  # noqa
    return [pm.CellTerm(f("area_elasticity"), K=p["K"], A0=p["A0"]),
            pm.CellTerm(f("perimeter_elasticity"), Gamma=p["Gamma"], P0=p["P0"])]


def assembly(n, repeat):
    import numpy as np

    import polymech as pm

    mesh = pm.generate.voronoi(n, seed=1)
    rng = np.random.default_rng(0)
    C = mesh.n_cells
    p = dict(K=rng.uniform(0.5, 2, C), A0=rng.uniform(0.8, 1.2, C),
             Gamma=rng.uniform(0.05, 1, C), P0=rng.uniform(3.0, 4.0, C))
    Y = mesh.corner_positions()
    dY = (1e-6 * rng.standard_normal(mesh.vertices.shape))[mesh.indices]
    out = {"n": C, "sides": sorted(int(k) for k in set(mesh.topology.sides))}
    res, asms = {}, {}
    for label, user in (("builtin", False), ("user", True)):
        model = pm.Model(mesh, _terms(pm, mesh, p, user))
        asm = asms[label] = model.assembler
        t = time.perf_counter()
        e2 = asm.evaluate(Y, order=2, mixed=True)
        first2 = time.perf_counter() - t
        t = time.perf_counter()
        asm.evaluate(Y, order=1, mixed=False)
        first1 = time.perf_counter() - t
        asm.energy_change(Y, dY)
        r = {"first_hessian": first2, "first_gradient": first1}
        if user:
            r["compile"] = sum(sum(t.kernel.compile_seconds.values()) for t in model.terms)
        res[label] = (r, e2)
    for what, call in (("hessian", lambda a: a.evaluate(Y, order=2, mixed=True)),
                       ("gradient", lambda a: a.evaluate(Y, order=1, mixed=False)),
                       ("change", lambda a: a.energy_change(Y, dY))):
        tb, tu = _best([lambda: call(asms["builtin"]), lambda: call(asms["user"])], repeat)
        res["builtin"][0][what], res["user"][0][what] = tb, tu
    (b, eb), (u, eu) = res["builtin"], res["user"]
    out["builtin"], out["user"] = b, u
    Hb, Hu = eb.hessian, eu.hessian
    out["hessian_rel_diff"] = float(abs(Hu - Hb).max() / abs(Hb).max())
    out["xi_rel_diff"] = float(np.abs(eu.xi - eb.xi).max() / np.abs(eb.xi).max())
    out["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def pipeline(n, kind):
    import numpy as np

    import polymech as pm
    from polymech.energy.user_files import load_function

    if kind == "hexagonal":
        side = max(2, int(round(np.sqrt(n) / 2)) * 2)
        mesh = pm.generate.hexagonal(side, side)
        L = float(np.mean(mesh.edge_lengths()))
        rng = np.random.default_rng(0)
        mesh = mesh.with_geometry(mesh.vertices
                                  + 0.05 * L * rng.standard_normal(mesh.vertices.shape))
    else:
        mesh = pm.generate.voronoi(n, seed=1)
    C = mesh.n_cells
    p0, r = 3.6, 1.0
    p = dict(K=1.0, A0=1.0, Gamma=r, P0=p0)
    aniso = load_function(ROOT / "examples" / "terms" / "gallery.py", "anisotropic_tension")
    cases = {
        "builtin": lambda m: _terms(pm, m, p, False),
        "user": lambda m: _terms(pm, m, p, True),
        "builtin+aniso": lambda m: _terms(pm, m, p, False) + [
            pm.EdgeTerm(aniso, lam=0.05, alpha=0.5)],
    }
    # warm-up: compile the kernels of every side count present, both chunk sizes
    small = pm.generate.voronoi(400, seed=2) if kind == "voronoi" else \
        pm.generate.hexagonal(4, 4)
    Y = mesh.corner_positions()
    for make in cases.values():
        pm.Model(small, make(small)).evaluate(small)
        warm = pm.Model(mesh, make(mesh))
        warm.evaluate(mesh)
        warm.evaluate(mesh, order=1, mixed=False)
        warm.assembler.energy_change(Y, 1e-6 * Y)
    out = {"n": C, "kind": kind}
    for label, make in cases.items():
        model = pm.Model(mesh, make(mesh))
        t = time.perf_counter()
        res = pm.compute_moduli(model, mesh)
        total = time.perf_counter() - t
        print(f"  pipeline {label}: {total:.1f} s, {res.status}", file=sys.stderr, flush=True)
        rel = res.relax
        out[label] = {"total": total, "relax": res.timings.get("relax", float("nan")),
                      "status": str(res.status), "G": res.relaxed.G, "K": res.relaxed.K,
                      "C11": float(res.relaxed.C[0, 0]), "C22": float(res.relaxed.C[1, 1]),
                      "n_t1": res.n_t1, "newton": getattr(rel, "n_iter", None)}
    out["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def _sub(args):
    r = subprocess.run([sys.executable, __file__] + args, capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stderr)
        raise SystemExit(f"benchmark subprocess {args} failed")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="*", default=[10000, 100000])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--pipeline", type=int, nargs="*", default=[10000])
    ap.add_argument("--pipeline-kind", choices=("hexagonal", "voronoi"), default="hexagonal")
    ap.add_argument("--_one", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._one:
        what, n = args._one
        res = assembly(int(n), args.repeat) if what == "assembly" else \
            pipeline(int(n), args.pipeline_kind)
        print(json.dumps(res))
        return 0

    if args.cells:
        print("assembly: built-in kernels vs the same energy as user terms (JAX), Voronoi, "
              f"random per-cell parameters; seconds, best of {args.repeat}")
        head = (f"{'cells':>7} {'what':>9} {'built-in':>9} {'user':>9} {'ratio':>6} | "
                f"{'compile':>7} {'first':>7} {'dH rel':>8} {'RSS MB':>7}")
        print(head)
        print("-" * len(head))
        for n in args.cells:
            r = _sub(["--_one", "assembly", str(n), "--repeat", str(args.repeat)])
            b, u = r["builtin"], r["user"]
            for i, what in enumerate(("hessian", "gradient", "change")):
                tail = (f" | {u['compile']:7.2f} {u['first_hessian']:7.2f} "
                        f"{r['hessian_rel_diff']:8.1e} {r['max_rss_mb']:7.0f}") if i == 0 else ""
                print(f"{r['n']:7d} {what:>9} {b[what]:9.3f} {u[what]:9.3f} "
                      f"{u[what] / b[what]:6.2f}{tail}")
            print(f"{'':7} sides {r['sides']}; Xi rel. diff {r['xi_rel_diff']:.1e}")
    for n in args.pipeline:
        r = _sub(["--_one", "pipeline", str(n), "--pipeline-kind", args.pipeline_kind])
        print(f"\npipeline: compute_moduli (relax + Schur), {r['kind']} ({r['n']} cells), "
              f"p0 = 3.6, r = 1; compile excluded (warm-up)")
        head = (f"{'model':>14} {'total s':>8} {'relax s':>8} {'ratio':>6} {'status':>8} "
                f"{'Newton':>6} {'T1':>4} {'G':>9} {'K':>9} {'C11':>9} {'C22':>9}")
        print(head)
        print("-" * len(head))
        base = r["builtin"]["total"]
        for label in ("builtin", "user", "builtin+aniso"):
            q = r[label]
            print(f"{label:>14} {q['total']:8.2f} {q['relax']:8.2f} {q['total'] / base:6.2f} "
                  f"{q['status']:>8} {str(q['newton']):>6} {q['n_t1']:4d} {q['G']:9.5f} "
                  f"{q['K']:9.5f} {q['C11']:9.5f} {q['C22']:9.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

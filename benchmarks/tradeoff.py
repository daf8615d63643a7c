"""Speed against accuracy: Schur complement (direct and iterative solvers, tolerances) against the
seed's finite-strain protocol (one-sided and central, several ε), measured side by side.

    python benchmarks/tradeoff.py [--sizes 100 1000 10000] [--repeat 3] [--png tradeoff.png]

Meshes: regular hexagonal (truth: the mean field), disordered (a hexagonal lattice with random
per-cell A0, Γ, P0, relaxed to its disordered ground state) and voronoi (periodic Voronoi
relaxed with T1 transitions to a true local minimum); truth for the last two: direct Schur at
the tightest tolerance. Regimes: incompatible (p0 = 3.0, r = 0.5) and compatible
(p0 = 3.9, r = 0.5; truth G = Y = 0, K = ν = 1). For each mesh the ground state is computed
once; every method then starts from it, so the times are those of the linear-response stage.

Reported per method: median wall time over ``--repeat`` runs, peak Python-side memory of one run
(tracemalloc: NumPy/SciPy arrays; memory inside MKL's PARDISO is not seen), and the error of
G, K, Y, ν — relative to |truth|, or to K where the truth is 0. The table is printed, the error–
time Pareto plot (log–log, one marker per method) written as PNG, and a short "which method when"
summary printed: for each accuracy level the fastest method reaching it and its speed-up over
the fastest finite-strain variant reaching it.
"""

import argparse
import statistics
import sys
import time
import tracemalloc

import numpy as np

import polymech as pm
from polymech import meanfield as mf
from polymech import linalg as solvers
from polymech.response import finite_strain_moduli

KEYS = ("G", "K", "Y", "nu")


def methods():
    out = []
    for b in solvers.available_backends():
        if b != "dense":
            out.append((f"schur/{b}", "schur", dict(solver=b)))
    for it in ("minres", "cg"):
        for tol in (1e-4, 1e-6, 1e-8, 1e-10):
            out.append((f"schur/{it} rtol={tol:g}", f"schur-{it}",
                        dict(solver=it, iterative_rtol=tol)))
    for scheme in ("one-sided", "central"):
        for eps in (1e-2, 1e-3, 1e-4):
            out.append((f"finite-strain/{scheme} eps={eps:g}", f"fs-{scheme}",
                        dict(eps=eps, scheme=scheme)))
    return out


def build(kind, n, p0, r):
    if kind == "voronoi":
        mesh = pm.generate.voronoi(n, seed=1)
        model = pm.Model.vertex_model(mesh, p0, r)
        ref = pm.compute_moduli(model, mesh, relax_options=pm.RelaxOptions(max_iter=1500))
        return ref.model, ref  # T1 transitions changed the topology: the final model
    side = max(2, int(round(np.sqrt(n) / 2)) * 2)
    mesh = pm.generate.hexagonal(side, side)
    if kind == "hexagonal":
        model = pm.Model.vertex_model(mesh, p0, r)
    else:
        rng = np.random.default_rng(1)
        C = mesh.n_cells
        model = pm.Model(mesh, [pm.AreaElasticity(1.0, rng.uniform(0.7, 1.3, C)),
                                pm.PerimeterElasticity(r * rng.uniform(0.7, 1.3, C),
                                                       p0 * rng.uniform(0.95, 1.05, C))])
    ref = pm.compute_moduli(model, mesh)
    return model, ref


def truth(kind, p0, r, model, ref):
    if kind == "hexagonal":
        m = mf.mean_field(p0, r)
        return {k: float(getattr(m, k)) for k in KEYS}
    best = pm.schur_moduli(model, ref.mesh, rtol=1e-15)
    return {k: getattr(best.relaxed, k) for k in KEYS}


def run_one(model, state, kind, opts, repeat):
    times, res = [], None
    for i in range(repeat):
        if i == 0:
            tracemalloc.start()
        t = time.perf_counter()
        if kind.startswith("schur"):
            res = pm.schur_moduli(model, state, **opts)
        else:
            res = finite_strain_moduli(model, state, **opts)
        times.append(time.perf_counter() - t)
        if i == 0:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    return statistics.median(times), peak, res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 1000, 10000])
    ap.add_argument("--kinds", nargs="*", default=["hexagonal", "disordered"])
    ap.add_argument("--regimes", nargs="*", default=["incompatible", "compatible"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--png", default="tradeoff.png")
    ap.add_argument("--methods", nargs="*", default=None,
                    help="only the methods whose label contains one of these strings "
                         "(e.g. for a 10^5-cell run of a few)")
    ap.add_argument("--replot", metavar="TABLE",
                    help="re-plot (and re-summarize) a table this script printed earlier")
    args = ap.parse_args()
    if args.replot:
        rows = read_table(args.replot)
        summary(rows)
        plot(rows, args.png)
        return
    regimes = {"incompatible": (3.0, 0.5), "compatible": (3.9, 0.5)}
    rows = []
    for kind in args.kinds:
        for regime in args.regimes:
            p0, r = regimes[regime]
            for n in args.sizes:
                model, ref = build(kind, n, p0, r)
                if ref.status != "ok":
                    print(f"skip {kind} {regime} {n}: ground state {ref.status}", file=sys.stderr)
                    continue
                tr = truth(kind, p0, r, model, ref)
                scale = abs(tr["K"])
                for label, family, opts in methods():
                    if args.methods and not any(m in label for m in args.methods):
                        continue
                    t, peak, res = run_one(model, ref.mesh, family, opts,
                                           args.repeat if n <= 10000 else 1)
                    errs = {}
                    for k in KEYS:
                        v = getattr(res.relaxed, k)
                        den = abs(tr[k]) if abs(tr[k]) > 1e-12 * scale else scale
                        errs[k] = abs(v - tr[k]) / den if np.isfinite(v) else np.inf
                    rows.append(dict(kind=kind, regime=regime, cells=ref.mesh.n_cells,
                                     method=label, family=family, time=t, peak=peak / 2**20,
                                     err=max(errs.values()), status=res.status, **errs))
                    print(f"  {kind} {regime} {ref.mesh.n_cells} {label}: {t:.3g}s "
                          f"err {rows[-1]['err']:.1e}", file=sys.stderr)
    head = (f"{'kind':>10} {'regime':>12} {'cells':>6} {'method':>32} {'time_s':>9} "
            f"{'peakMiB':>8} {'err_G':>8} {'err_K':>8} {'err_Y':>8} {'err_nu':>8} {'status':>8}")
    print(head)
    print("-" * len(head))
    for q in rows:
        print(f"{q['kind']:>10} {q['regime']:>12} {q['cells']:>6} {q['method']:>32} "
              f"{q['time']:9.4f} {q['peak']:8.1f} {q['G']:8.1e} {q['K']:8.1e} {q['Y']:8.1e} "
              f"{q['nu']:8.1e} {q['status']:>8}")
    summary(rows)
    plot(rows, args.png)


def read_table(path):
    """Rows back from the printed table (for --replot)."""
    rows = []
    for line in open(path):
        parts = line.split()
        if len(parts) not in (11, 12) or parts[0] not in ("hexagonal", "disordered", "voronoi"):
            continue
        kind, regime, cells = parts[0], parts[1], int(parts[2])
        method = " ".join(parts[3:len(parts) - 7])
        vals = parts[-7:]
        fam = ("schur" if method.startswith("schur/") and "rtol" not in method else
               "schur-" + method.split("/")[1].split()[0] if method.startswith("schur/") else
               "fs-" + method.split("/")[1].split()[0])
        t, peak, eg, ek, ey, en = (float(x) for x in vals[:6])
        rows.append(dict(kind=kind, regime=regime, cells=cells, method=method, family=fam,
                         time=t, peak=peak, G=eg, K=ek, Y=ey, nu=en, err=max(eg, ek, ey, en),
                         status=vals[-1]))
    return rows


def summary(rows):
    print("\nwhich method when (fastest method reaching each accuracy with status ok; speed-up "
          "over the fastest finite-strain variant reaching it, same mesh, same run):")
    groups = sorted({(q["kind"], q["regime"], q["cells"]) for q in rows})
    for g in groups:
        sel = [q for q in rows if (q["kind"], q["regime"], q["cells"]) == g]
        for acc in (1e-4, 1e-6, 1e-8):
            # a flagged result does not count, whatever its error
            ok = [q for q in sel if q["err"] <= acc and q["status"] == "ok"]
            if not ok:
                print(f"  {g[0]:>10} {g[1]:>12} {g[2]:>6}: nothing reaches {acc:g}")
                continue
            best = min(ok, key=lambda q: q["time"])
            fs = [q for q in ok if q["family"].startswith("fs")]
            line = (f"  {g[0]:>10} {g[1]:>12} {g[2]:>6} cells, error <= {acc:g}: "
                    f"{best['method']} ({best['time']:.3g} s)")
            if fs:
                f = min(fs, key=lambda q: q["time"])
                line += f"; best finite strain {f['method']} {f['time']:.3g} s = " \
                        f"{f['time'] / best['time']:.1f}x slower"
            else:
                line += "; no finite-strain variant reaches it"
            print(line)


def plot(rows, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot (pip install -e '.[bench]')", file=sys.stderr)
        return
    groups = sorted({(q["kind"], q["regime"]) for q in rows})
    fig, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 4.5), squeeze=False)
    markers = {"schur": "o", "schur-minres": "s", "schur-cg": "D", "fs-one-sided": "^",
               "fs-central": "v"}
    all_sizes = sorted({q["cells"] for q in rows})
    cmap = plt.get_cmap("viridis")
    colour = {n: cmap(i / max(1, len(all_sizes) - 1)) for i, n in enumerate(all_sizes)}
    for ax, g in zip(axes[0], groups):
        sel = [q for q in rows if (q["kind"], q["regime"]) == g]
        for fam, mk in markers.items():
            for n in all_sizes:
                pts = [(q["time"], max(q["err"], 1e-16)) for q in sel
                       if q["family"] == fam and q["cells"] == n]
                if pts:
                    x, y = zip(*pts)
                    ax.scatter(x, y, marker=mk, color=colour[n], s=28)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the linear-response stage [s]")
        ax.set_ylabel("max relative error of G, K, Y, ν")
        ax.set_title(f"{g[0]}, {g[1]}")
        ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker=mk, color="k", label=fam)
               for fam, mk in markers.items()]
    handles += [Line2D([], [], ls="", marker="o", color=colour[n], label=f"{n} cells")
                for n in all_sizes]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=130)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

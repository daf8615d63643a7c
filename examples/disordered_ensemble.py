"""The disordered rigidity transition: relaxed G, K, Y, ν of periodic Voronoi tissues against p0.

    python examples/disordered_ensemble.py [--cells 400] [--seeds 8] [--r 1.0]
                                           [--p0 3.0 3.1 ... 4.0] [--workers 2] [--out DIR]

For every seed and p0 a Voronoi tissue of ``--cells`` cells is relaxed (vertices, box, T1
transitions) to a true local minimum (no negative mode), and its moduli come from the Schur
complement. The script prints mean ± standard error per p0 next to the hexagonal mean field,
estimates where G vanishes (the linear zero crossing of the mean G, and the first p0 where every
seed has G below 1e-6 of its p0 = min value), writes ``ensemble.json`` and, when matplotlib is
installed, ``ensemble.png``.
"""

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import polymech as pm
from polymech import meanfield as mf

KEYS = ("G", "K", "Y", "nu")


def one(args):
    cells, seed, p0, r, max_iter = args
    mesh = pm.generate.voronoi(cells, seed=seed)
    res = pm.compute_moduli(pm.Model.vertex_model(mesh, p0, r), mesh,
                            relax_options=pm.RelaxOptions(max_iter=max_iter))
    return {"seed": seed, "p0": p0, "status": res.status, "n_t1": res.n_t1,
            "n_negative_modes": res.n_negative_modes, "n_zero_modes": res.n_zero_modes,
            "max_force": res.max_force, "energy": res.energy,
            "shape_index": float(np.mean(res.mesh.cell_perimeters()
                                         / np.sqrt(res.mesh.cell_areas()))),
            **{k: getattr(res.relaxed, k) for k in KEYS}}


def vanishing_point(p0s, G, floor):
    """Linear zero crossing of G(p0) extrapolated from the last two points above ``floor``
    (None when fewer than two points are above it or G does not decrease there)."""
    above = np.flatnonzero(G > floor)
    if len(above) < 2:
        return None
    i = above[-1]
    x0, x1, g0, g1 = p0s[i - 1], p0s[i], G[i - 1], G[i]
    if g1 >= g0:
        return None
    return float(x1 - g1 * (x1 - x0) / (g1 - g0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=400)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--r", type=float, default=1.0)
    ap.add_argument("--p0", type=float, nargs="*",
                    default=[round(x, 2) for x in np.arange(3.0, 4.01, 0.1)])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--max-iter", type=int, default=1500,
                    help="Newton iterations per relaxation (the fluid side needs many)")
    ap.add_argument("--out", default="out/disordered_ensemble")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args.cells, s, p0, args.r, args.max_iter) for p0 in args.p0
            for s in range(1, args.seeds + 1)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            rows = list(ex.map(one, jobs))
    else:
        rows = [one(j) for j in jobs]
    (out / "ensemble.json").write_text(json.dumps(rows, indent=1))
    ok = [q for q in rows if q["status"] == "ok"]
    print(f"{len(rows)} runs ({args.seeds} seeds x {len(args.p0)} p0, {args.cells} cells, "
          f"r = {args.r}); {len(ok)} ok, flagged: "
          f"{sorted({q['status'] for q in rows if q['status'] != 'ok'}) or 'none'}")
    head = (f"{'p0':>5} {'n':>2} " + " ".join(f"{k + ' (mean ± se)':>22}" for k in KEYS)
            + f" {'shape':>6} {'T1':>5} | {'G_hex':>8} {'K_hex':>8}")
    print(head)
    print("-" * len(head))
    stats = {}
    for p0 in args.p0:
        sel = [q for q in ok if q["p0"] == p0]
        if not sel:
            continue
        st = {}
        for k in KEYS:
            v = np.array([q[k] for q in sel])
            st[k] = (float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1
                     else 0.0)
        stats[p0] = st
        m = mf.mean_field(p0, args.r)
        shape = np.mean([q["shape_index"] for q in sel])
        t1 = np.mean([q["n_t1"] for q in sel])
        print(f"{p0:5.2f} {len(sel):2d} " + " ".join(
            f"{st[k][0]:12.5f} ± {st[k][1]:7.5f}" for k in KEYS)
            + f" {shape:6.3f} {t1:5.0f} | {float(m.G):8.5f} {float(m.K):8.5f}")
    p0s = np.array(sorted(stats))
    G = np.array([stats[p]["G"][0] for p in p0s])
    if len(G):
        floor = 1e-6 * max(G.max(), 1e-300)
        cross = vanishing_point(p0s, G, 1e-3 * G.max())
        zero = next((float(p) for p in p0s
                     if all(q["G"] < floor * 1e3 for q in ok if q["p0"] == p)), None)
        print(f"\nG vanishes (mean G extrapolated to 0 from the last points above 1e-3 of its "
              f"maximum): p0 ≈ {cross}; first p0 where every seed has G < 1e-3 max: {zero}")
        print(f"hexagonal mean field: p* = {mf.P_STAR:.4f}; published disordered vertex models: "
              "3.81 (Bi et al. 2015), ~3.9 (Merkel et al. 2019)")
    _plot(stats, args, out / "ensemble.png")
    return 0


def _plot(stats, args, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot", file=sys.stderr)
        return
    p0s = np.array(sorted(stats))
    fine = np.linspace(min(p0s), max(p0s), 400)
    m = mf.mean_field(fine, args.r)
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, k in zip(axes, KEYS):
        mean = [stats[p][k][0] for p in p0s]
        se = [stats[p][k][1] for p in p0s]
        ax.errorbar(p0s, mean, yerr=se, fmt="o", ms=4, capsize=2,
                    label=f"Voronoi {args.cells} cells, {args.seeds} seeds")
        ax.plot(fine, getattr(m, k), "-", lw=1, label="hexagonal mean field")
        ax.axvline(mf.P_STAR, color="gray", lw=0.6, ls=":")
        ax.set_xlabel("p0")
        ax.set_title(f"relaxed {k}  (r = {args.r})")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())

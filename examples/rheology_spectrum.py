"""How the viscoelastic spectrum G′(ω), G″(ω) changes from the solid (p0 = 3.5) through p* to
the compatible regime, on a hexagonal and a disordered (Voronoi) tissue.

    python examples/rheology_spectrum.py [--nx 8] [--cells 100] [--seed 1] [--r 1]
                                         [--p0 3.5 3.7 3.75 3.85 4.0] [--out DIR]

For every p0 both meshes are relaxed (vertices, box, T1), then C*(ω) comes from the fast route
(one factorization for all frequencies, error estimate below 1e-8) with unit vertex friction.
The script prints, per state: the static moduli (ω → 0: relaxed, ω → ∞: affine), the zero
modes and how many couple to the strain, the slowest relaxation rate, the low-frequency slope
of G″ (+1: a viscous liquid or a solid's Kelvin–Voigt-like tail, −1: zero modes coupled, a
fluid) and the crossover frequencies G′ = G″; it writes ``spectrum.png`` (log–log G′ solid,
G″ dashed, one panel per mesh), ``spectrum.json`` and one rheology results file per state.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import polymech as pm
from polymech import meanfield as mf
from polymech.io.rheology_file import write_rheology
from polymech.response.rheology_plot import plot_spectrum

P0S = [3.5, 3.7, 3.75, 3.85, 4.0]


def low_slope(res, name="G", decades=2):
    """Slope of log G″ against log ω over the lowest ``decades`` of the grid, below a tenth
    of the slowest relaxation rate: a sum of Maxwell modes g ωτ/(1 + ω²τ²) is ∝ ω only for
    ωτ ≪ 1 (a mode at rate 0.012 bends the slope over [1e-4, 1e-2] to 0.98)."""
    om = np.asarray(res.omega)
    top = om.min() * 10 ** decades
    rate = float(res.slowest_rate)
    if np.isfinite(rate) and rate > 0:
        top = min(top, 0.1 * rate)
    sel = om <= top
    loss = res.loss[name][sel]
    if (loss <= 0).any() or sel.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(om[sel]), np.log(loss), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=8, help="hexagonal lattice: nx × nx cells")
    ap.add_argument("--cells", type=int, default=100, help="Voronoi tissue: cells")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--r", type=float, default=1.0)
    ap.add_argument("--p0", type=float, nargs="*", default=P0S)
    ap.add_argument("--n-omega", type=int, default=61)
    ap.add_argument("--out", default="out/rheology_spectrum")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    omega = np.logspace(-4, 4, args.n_omega)
    meshes = {"hexagonal": pm.generate.hexagonal(args.nx, args.nx),
              "disordered": pm.generate.voronoi(args.cells, args.seed)}
    print(f"r = {args.r}; p* = {mf.P_STAR:.4f}; omega in [1e-4, 1e4] K A0/zeta, "
          f"{args.n_omega} points")
    slope = "G'' slope"
    head = (f"{'mesh':>10} {'p0':>5} {'status':>13} {'zero':>5} {'coupled':>7} "
            f"{'G_relaxed':>10} {'G_affine':>9} {'slowest':>9} {slope:>9} "
            f"{'basis':>5}  crossover")
    print(head)
    print("-" * len(head))
    rows, curves = [], {k: [] for k in meshes}
    for kind, mesh in meshes.items():
        for p0 in args.p0:
            res = pm.rheology(pm.Model.vertex_model(mesh, p0, args.r), mesh, omega, relax=True)
            write_rheology(out / f"{kind}_p0_{p0:g}.h5", res, command=" ".join(sys.argv))
            slowest = res.slowest_rate
            cross = res.crossover("G")
            row = {"mesh": kind, "p0": p0, "status": str(res.status), "message": res.message,
                   "n_cells": res.mesh.n_cells, "n_zero_modes": res.n_zero_modes,
                   "n_coupled_modes": res.n_coupled_modes, "G_relaxed": res.relaxed.G,
                   "G_affine": res.affine.G, "slowest_rate": slowest,
                   "low_frequency_loss_slope": low_slope(res), "crossover": cross,
                   "n_basis": res.n_basis, "max_error_estimate":
                   float(np.max(res.error_estimate))}
            rows.append(row)
            curves[kind].append((res, f"p0 = {p0:g}"))
            print(f"{kind:>10} {p0:5.2f} {str(res.status):>13} {res.n_zero_modes:5d} "
                  f"{res.n_coupled_modes:7d} {res.relaxed.G:10.3e} {res.affine.G:9.4f} "
                  f"{slowest:9.2e} {row['low_frequency_loss_slope']:9.3f} {res.n_basis:5d}  "
                  + (", ".join(f"{w:.3g}" for w in cross) or "-"))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for ax, (kind, items) in zip(axes, curves.items()):
        res = [r for r, _ in items]
        plot_spectrum(res, None, labels=[lab for _, lab in items], ax=ax,
                      title=f"{kind} ({res[0].mesh.n_cells} cells), r = {args.r:g}")
    fig.tight_layout()
    fig.savefig(out / "spectrum.png", dpi=120)
    plt.close(fig)
    (out / "spectrum.json").write_text(json.dumps(rows, indent=1, default=float))
    print(f"wrote {out}/spectrum.png, spectrum.json and {len(rows)} results files")
    return 0 if all(r["status"] in ("ok",) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

"""The seed paper's figures: simulation dots on the mean-field lines.

* :func:`fig3_data` / :func:`fig3` — Fig. 3(d–f): cell area, perimeter and edge tension of
  the ground state against p0 for several r.
* :func:`fig4_data` / :func:`fig4` — Fig. 4: G, K, Y, ν against p0 at r = 0.1, constrained
  (affine) and relaxed, with the shaded range of constrained values over the compatible
  ground states (φ-family lattices, both branches, and tilted hexagonal lattices).
* :func:`fig5_data` / :func:`fig5` — Fig. 5: maps of G, K, Y, ν over p0 × r (mean field), with
  simulated points drawn on them in the same colours.

The ``*_data`` functions compute (numpy only) and return plain dicts of arrays, including
the largest deviation of the dots from the mean field; the drawing functions need
matplotlib (the ``plot`` extra) and write a PNG.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from .. import meanfield as mf
from ..errors import PolymechError

log = logging.getLogger(__name__)

MODULI = ("G", "K", "Y", "nu")
LABELS = {"G": "shear modulus G", "K": "bulk modulus K", "Y": "Young's modulus Y",
          "nu": "Poisson ratio ν", "a": "cell area a", "p": "cell perimeter p",
          "tension": "edge tension"}
FIG3_R = (0.1, 1.0, 10.0)
FIG3_P0 = tuple(np.round(np.arange(0.5, 4.51, 0.5), 3))
FIG4_P0 = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.3, 3.5, 3.6, 3.7, 3.8, 3.9, 4.1, 4.3, 4.6)
FIG5_P0 = (1.0, 2.0, 3.0, 3.5, 4.0)
FIG5_R = (0.03, 0.1, 0.3, 1.0, 3.0)


def _hex(nx, ny):
    from ..generate import hexagonal

    return hexagonal(nx, ny)


def _rel_dev(got, ref):
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    ok = np.isfinite(ref) & np.isfinite(got)
    if not ok.any():
        return 0.0
    scale = np.where(ref[ok] != 0, np.abs(ref[ok]), 1.0)
    return float(np.max(np.abs(got[ok] - ref[ok]) / scale))


# ---------------------------------------------------------------------- Fig. 3(d-f)
def fig3_data(p0s=FIG3_P0, rs=FIG3_R, nx=2, ny=2, n_line=200) -> dict:
    """Ground-state area, perimeter and edge tension of a relaxed hexagonal mesh (dots) and
    of the mean field (lines) against p0, one curve per r.

    Returns
    -------
    dict with ``p0`` (n,), ``r`` (m,), ``a``, ``p``, ``tension`` (m, n) dots (NaN where the
    state is flagged), ``line_p0`` (L,), ``line`` {name: (m, L)}, ``max_rel_dev`` (float).
    """
    from ..io.cell_fields import edge_tensions
    from ..model import Model
    from ..relaxation import relax

    p0s, rs = np.asarray(p0s, dtype=float), np.asarray(rs, dtype=float)
    mesh = _hex(nx, ny)
    dots = {k: np.full((len(rs), len(p0s)), np.nan) for k in ("a", "p", "tension")}
    for i, r in enumerate(rs):
        for j, p0 in enumerate(p0s):
            model = Model.vertex_model(mesh, p0, r)
            rr = relax(model, mesh)
            if not rr.converged:
                log.info("fig3: p0 = %g, r = %g: %s (%s)", p0, r, rr.status, rr.message)
                continue
            s = rr.mesh
            dots["a"][i, j] = float(np.mean(s.cell_areas()))
            dots["p"][i, j] = float(np.mean(s.cell_perimeters()))
            dots["tension"][i, j] = float(np.mean(edge_tensions(rr.model, s)))
    lp = np.linspace(min(0.05, p0s.min()), max(4.6, p0s.max()), n_line)
    m = mf.mean_field(lp[None, :], rs[:, None])
    line = {"a": m.a, "p": m.p, "tension": m.tension}
    ref = mf.mean_field(p0s[None, :], rs[:, None])
    dev = max(_rel_dev(dots[k], getattr(ref, k)) for k in dots)
    return {"p0": p0s, "r": rs, **dots, "line_p0": lp, "line": line, "max_rel_dev": dev}


# ---------------------------------------------------------------------- Fig. 4
def _tilt_for_perimeter(p0, nx=2, ny=1):
    """Tilt T ≥ 0 of the unit-area hexagonal lattice whose cells have perimeter p0 (p0 ≥ p*;
    the perimeter grows monotonically with T): bisection to rounding."""
    from ..generate import tilted

    def f(T):
        return float(np.mean(tilted(nx, ny, T).cell_perimeters())) - p0

    lo, hi = 0.0, 0.5
    while f(hi) < 0:
        lo, hi = hi, 2 * hi
        if hi > 1e3:
            raise PolymechError(f"no tilted lattice with perimeter {p0}")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def phi_interval(p0):
    """The angles φ of the compatible φ-family at p0 > p*: f(φ) = (2 + cos φ)/sin φ ≤ p0²/8,
    an interval about 2π/3, nudged inside its ends (where both branches meet).

    f(φ) = c ⇔ c sin φ − cos φ = 2 ⇔ √(c² + 1) sin(φ − α) = 2 with α = atan2(1, c)."""
    c = p0 * p0 / 8.0
    if c <= np.sqrt(3.0):
        return mf.PHI_HEX, mf.PHI_HEX
    alpha = np.arctan2(1.0, c)
    beta = np.arcsin(2.0 / np.hypot(c, 1.0))
    lo, hi = alpha + beta, alpha + np.pi - beta
    pad = 1e-9 * (hi - lo)
    return float(lo + pad), float(hi - pad)


def compatible_meshes(p0, n_phi=24, nx=2, ny=1):
    """Compatible (zero-energy: a = 1, p = p0) ground states at p0 > p*: φ-family lattices
    at ``n_phi`` angles over :func:`phi_interval`, both branches, and the tilted hexagonal
    lattice. A list of meshes."""
    from ..generate import phi_lattice, tilted

    out = []
    lo, hi = phi_interval(p0)
    phis = np.linspace(lo, hi, n_phi)
    for branch in (1, -1):
        shp = mf.compatible_shape(p0, phis, branch)
        for phi, h, w in zip(phis, shp["h"], shp["w"]):
            if not (np.isfinite(h) and np.isfinite(w)):
                continue
            try:
                m = phi_lattice(nx, ny, phi, h, w)
            except PolymechError:
                continue
            out.append(m)
    out.append(tilted(nx, ny, _tilt_for_perimeter(p0, nx, ny)))
    return out


def constrained_range(p0, r, n_phi=24):
    """(min, max) of the affine G, K, Y, ν over :func:`compatible_meshes` at (p0, r):
    dict name → (lo, hi)."""
    from ..model import Model
    from ..response import affine_moduli

    vals = {k: [] for k in MODULI}
    for m in compatible_meshes(p0, n_phi):
        areas, per = m.cell_areas(), m.cell_perimeters()
        if not (np.allclose(areas, 1.0, atol=1e-9) and np.allclose(per, p0, atol=1e-9)):
            continue  # not a zero-energy state (a degenerate shape)
        am = affine_moduli(Model.vertex_model(m, p0, r), m)
        for k in MODULI:
            vals[k].append(getattr(am, k))
    return {k: (float(np.nanmin(v)), float(np.nanmax(v))) if v else (np.nan, np.nan)
            for k, v in vals.items()}


def fig4_data(mesh=None, p0s=FIG4_P0, r=0.1, n_line=300, n_phi=24, shade_p0=None,
              n_shade=12) -> dict:
    """G, K, Y, ν against p0 at rigidity ratio ``r``: relaxed and affine moduli of ``mesh``
    (default a 4 × 4 hexagonal lattice) relaxed at every p0 (dots), the mean field (lines)
    and the range of constrained values over the compatible ground states (shading, at
    ``n_shade`` values of p0 > p*, ``n_phi`` angles per branch: :func:`constrained_range`).

    Returns
    -------
    dict with ``p0`` (n,), ``relaxed`` / ``affine`` {name: (n,)} dots, ``status`` (n,),
    ``line_p0`` (L,), ``line_relaxed`` / ``line_affine`` {name: (L,)}, ``shade_p0`` (S,),
    ``shade`` {name: (S, 2)}, ``dev_relaxed`` and ``dev_affine`` (largest relative
    deviation of the dots from the mean field; absolute where the value is 0; affine only
    where the mean field is unique).
    """
    from ..model import Model
    from ..response import compute_moduli

    mesh = _hex(4, 4) if mesh is None else mesh
    p0s = np.asarray(p0s, dtype=float)
    rel = {k: np.full(len(p0s), np.nan) for k in MODULI}
    aff = {k: np.full(len(p0s), np.nan) for k in MODULI}
    status = []
    for j, p0 in enumerate(p0s):
        res = compute_moduli(Model.vertex_model(mesh, p0, r), mesh)
        status.append(str(res.status))
        if not res.ok:
            log.info("fig4: p0 = %g: %s (%s)", p0, res.status, res.message)
            continue
        for k in MODULI:
            rel[k][j] = getattr(res.relaxed, k)
            aff[k][j] = getattr(res.affine, k)
    lp = np.linspace(0.05, max(4.7, p0s.max()), n_line)
    m = mf.mean_field(lp, r)
    line_rel = {k: getattr(m, k) for k in MODULI}
    line_aff = {k: getattr(m, f"{k}_aff") for k in MODULI}
    ref = mf.mean_field(p0s, r)
    dev_rel = max(_rel_dev(rel[k], getattr(ref, k)) for k in MODULI)
    dev_aff = max(_rel_dev(aff[k], getattr(ref, f"{k}_aff")) for k in MODULI)
    if shade_p0 is None:
        shade_p0 = np.linspace(mf.P_STAR + 1e-3, max(4.7, p0s.max()), n_shade)
    shade_p0 = np.asarray(shade_p0, dtype=float)
    shade = {k: np.full((len(shade_p0), 2), np.nan) for k in MODULI}
    for i, p0 in enumerate(shade_p0):
        rng = constrained_range(p0, r, n_phi)
        for k in MODULI:
            shade[k][i] = rng[k]
    return {"p0": p0s, "r": float(r), "relaxed": rel, "affine": aff, "status": status,
            "line_p0": lp, "line_relaxed": line_rel, "line_affine": line_aff,
            "shade_p0": shade_p0, "shade": shade, "dev_relaxed": dev_rel,
            "dev_affine": dev_aff, "n_cells": int(mesh.n_cells)}


# ---------------------------------------------------------------------- Fig. 5
def fig5_data(p0s=FIG5_P0, rs=FIG5_R, nx=2, ny=2, n_grid=(160, 120)) -> dict:
    """Mean-field maps of G, K, Y, ν over p0 × r (log r), and simulated points.

    Returns
    -------
    dict with ``grid_p0`` (n,), ``grid_r`` (m,), ``maps`` {name: (m, n)}, ``p0`` / ``r`` of
    the points (k,), ``points`` {name: (k,)}, ``max_rel_dev``.
    """
    from ..model import Model
    from ..response import compute_moduli

    gp = np.linspace(0.05, 4.7, n_grid[0])
    gr = np.logspace(np.log10(min(rs) / 3), np.log10(max(rs) * 3), n_grid[1])
    m = mf.mean_field(gp[None, :], gr[:, None])
    maps = {k: getattr(m, k) for k in MODULI}
    P, R = np.meshgrid(np.asarray(p0s, float), np.asarray(rs, float))
    P, R = P.ravel(), R.ravel()
    mesh = _hex(nx, ny)
    pts = {k: np.full(len(P), np.nan) for k in MODULI}
    for i, (p0, r) in enumerate(zip(P, R)):
        res = compute_moduli(Model.vertex_model(mesh, p0, r), mesh)
        if res.ok:
            for k in MODULI:
                pts[k][i] = getattr(res.relaxed, k)
    ref = mf.mean_field(P, R)
    dev = max(_rel_dev(pts[k], getattr(ref, k)) for k in MODULI)
    return {"grid_p0": gp, "grid_r": gr, "maps": maps, "p0": P, "r": R, "points": pts,
            "max_rel_dev": dev}


# ---------------------------------------------------------------------- drawing
def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise PolymechError("figures need matplotlib: pip install 'polymech[plot]'") from None
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out):
    from ..io.results import atomic_path

    out = os.fspath(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=fig.dpi, bbox_inches="tight")
    return out


def fig3(data, out):
    """Draw :func:`fig3_data` (three panels) to ``out`` (PNG)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=110)
    colours = plt.cm.viridis(np.linspace(0, 0.85, len(data["r"])))
    for ax, key, tag in zip(axes, ("a", "p", "tension"), "def"):
        for i, (r, c) in enumerate(zip(data["r"], colours)):
            ax.plot(data["line_p0"], data["line"][key][i], color=c, lw=1.5)
            ax.plot(data["p0"], data[key][i], "o", color=c, ms=5, label=f"r = {r:g}")
        ax.axvline(mf.P_STAR, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("target shape index $p_0$")
        ax.set_ylabel(LABELS[key])
        ax.set_title(f"({tag})", loc="left")
    axes[0].legend(frameon=False)
    fig.suptitle("Ground state: dots relaxed hexagonal mesh, lines mean field "
                 f"(largest deviation {data['max_rel_dev']:.1e})", fontsize=10)
    fig.tight_layout()
    out = _save(fig, out)
    plt.close(fig)
    return out


def fig4(data, out):
    """Draw :func:`fig4_data` (four panels) to ``out`` (PNG)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), dpi=110)
    for ax, key, tag in zip(axes.ravel(), MODULI, "abcd"):
        ax.fill_between(data["shade_p0"], data["shade"][key][:, 0], data["shade"][key][:, 1],
                        color="tab:orange", alpha=0.25, lw=0,
                        label="constrained, compatible shapes")
        ax.plot(data["line_p0"], data["line_affine"][key], color="tab:orange", lw=1.5,
                label="constrained (mean field)")
        ax.plot(data["line_p0"], data["line_relaxed"][key], color="tab:blue", lw=1.5,
                label="relaxed (mean field)")
        ax.plot(data["p0"], data["affine"][key], "s", mfc="none", mec="tab:orange", ms=6,
                label="constrained (simulation)")
        ax.plot(data["p0"], data["relaxed"][key], "o", color="tab:blue", ms=4,
                label="relaxed (simulation)")
        ax.axvline(mf.P_STAR, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("target shape index $p_0$")
        ax.set_ylabel(LABELS[key])
        ax.set_title(f"({tag})", loc="left")
    axes[0, 0].legend(frameon=False, fontsize=8)
    fig.suptitle(f"Moduli at r = {data['r']:g} ({data['n_cells']}-cell hexagonal mesh): "
                 f"dots within {max(data['dev_relaxed'], data['dev_affine']):.1e} of the "
                 "mean field", fontsize=10)
    fig.tight_layout()
    out = _save(fig, out)
    plt.close(fig)
    return out


def fig5(data, out):
    """Draw :func:`fig5_data` (four maps) to ``out`` (PNG)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), dpi=110)
    for ax, key, tag in zip(axes.ravel(), MODULI, "abcd"):
        z = data["maps"][key]
        finite = z[np.isfinite(z)]
        lo, hi = (float(np.percentile(finite, 1)), float(np.percentile(finite, 99))) \
            if len(finite) else (0.0, 1.0)
        if key == "nu":
            lo, hi = -1.0, 1.0
        if key == "K":  # K grows like r p*²/4: a log scale
            from matplotlib.colors import LogNorm

            norm = LogNorm(vmin=max(float(finite.min()), 1e-3), vmax=float(finite.max()))
        else:
            from matplotlib.colors import Normalize

            norm = Normalize(vmin=lo, vmax=hi)
        im = ax.pcolormesh(data["grid_p0"], data["grid_r"], z, shading="auto",
                           cmap="coolwarm" if key == "nu" else "viridis", norm=norm)
        ax.scatter(data["p0"], data["r"], c=data["points"][key], cmap=im.cmap, norm=im.norm,
                   edgecolors="black", s=40, zorder=3)
        ax.axvline(mf.P_STAR, color="white", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xlabel("target shape index $p_0$")
        ax.set_ylabel("rigidity ratio r")
        ax.set_title(f"({tag}) {LABELS[key]}", loc="left")
        fig.colorbar(im, ax=ax)
    fig.suptitle("Relaxed moduli over p0 × r: map mean field, circles simulation "
                 f"(largest deviation {data['max_rel_dev']:.1e})", fontsize=10)
    fig.tight_layout()
    out = _save(fig, out)
    plt.close(fig)
    return out

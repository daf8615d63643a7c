"""Cross-checks between the two routes to the moduli: the Schur complement against ±ε finite
strain, with the one-sided values that reveal a non-analytic (kinked) response."""

from __future__ import annotations

from ..status import Status
from ..tolerances import ANALYTIC_TOL, CHECK_EPS
from .finite_strain import finite_strain_moduli
from .schur import schur_moduli
from .types import json_number


def cross_check(model, res, eps=CHECK_EPS, analytic_tol=ANALYTIC_TOL) -> dict:
    """Recompute ``res`` by the other method and report the relative disagreement per modulus.

    A Schur result is checked against ±ε finite strain (central difference, error O(ε²));
    a finite-strain result against the Schur complement. The two one-sided values (+ε and −ε)
    are reported too: where they differ by more than ``analytic_tol`` of the stiffness scale
    (an analytic response gives O(ε)), the energy has a kink, not a curvature, and
    ``non_analytic`` lists the moduli concerned.
    """
    fs = finite_strain_moduli(model, res.mesh, eps=eps, scheme="central")
    other = schur_moduli(model, res.mesh) if res.method != "schur" else fs
    out = {"method": other.method, "status": other.status, "eps": eps,
           "one_sided": fs.meta["one_sided"]}
    for name in ("affine", "relaxed"):
        a, b = getattr(res, name), getattr(other, name)
        d = {}
        for k in ("G", "K", "Y", "nu", "G_xy"):
            x, y = getattr(a, k), getattr(b, k)
            # relative, with a floor of 1e-3 of K for moduli that vanish (G, Y compatible)
            floor = 1e-3 * max(abs(a.K), abs(b.K)) if k != "nu" else 1e-3
            scale = max(abs(x), abs(y), floor, 1e-300)
            d[k] = {"value": json_number(y), "rel_diff": json_number(abs(x - y) / scale)}
        out[name] = d
    out["max_rel_diff"] = max(v["rel_diff"] or 0.0 for n in ("affine", "relaxed")
                              for v in out[n].values())
    plus, minus = fs.meta["one_sided"]["+"], fs.meta["one_sided"]["-"]
    scale = max(abs(fs.affine.K), abs(fs.relaxed.K), 1e-300)
    out["non_analytic"] = [k for k in plus if abs(plus[k] - minus[k]) > analytic_tol * (
        scale if k != "nu" else 1.0)]
    return out


def apply_check(res, chk):
    """Store a :func:`cross_check` in ``res`` and flag a non-analytic response ``singular``."""
    res.check = chk
    if chk["non_analytic"] and res.status == Status.OK:
        p, m = chk["one_sided"]["+"], chk["one_sided"]["-"]
        vals = ", ".join(f"{k}: {p[k]:.4g} (+eps) vs {m[k]:.4g} (-eps)"
                         for k in chk["non_analytic"])
        res.status = Status.SINGULAR
        res.message = (f"non-analytic response: the one-sided finite-strain moduli differ ("
                       f"{vals}; eps = {chk['eps']:g}): zero modes relax the strain for one sign "
                       "only, the energy has a kink, not a curvature")

r"""The seed paper's mean-field theory (§III–IV), as pure functions vectorized over p0 and r.

One cell of the regular hexagonal lattice with energy :math:`e = \tfrac12(a-1)^2 +
\tfrac12 r(p-p_0)^2`, :math:`p_* = \sqrt{8\sqrt3}` (the perimeter of the unit-area regular
hexagon).

*Incompatible regime* (p0 < p*): regular hexagons, :math:`a = p^2/p_*^2`, p the positive root
of the cubic

.. math::  p^3 + \frac{r p_*^4 - 2p_*^2}{2}\,p - \frac{r p_*^4}{2}\,p_0 = 0,

tension :math:`2r(p-p_0)`, and relaxed moduli

.. math::

    G = \frac{r(p-p_0)p}{4a},\quad K = a + \frac{r p p_0}{4a},\quad Y = \frac{4KG}{K+G},\quad
    \nu = \frac{K-G}{K+G};

affine moduli :math:`G_{\mathrm{aff}} = \tfrac32 G`, :math:`K_{\mathrm{aff}} = K`.

*Compatible regime* (p0 > p*): a = 1, p = p0, zero energy; relaxed G = Y = 0, K = ν = 1;
affine :math:`K_{\mathrm{aff}} = 1 + r p_0^2/4` and, for the φ-family ground state
(:func:`compatible_shape`), :math:`G_{\mathrm{aff}} = r\,(l_1 + 2 l_2\cos 2\varphi)^2`, whose
range over the family is :func:`affine_shear_range`.

*Collapse*: no positive local minimum of e(p), or K ≤ 0 (a size-disproportionation
instability; :math:`K = a\,e''(a)`). For p0 > 0 neither happens; at p0 = 0 it happens for
r > 2/p*².

The expansions (:func:`low_r`, :func:`high_r`) use the seed's formulas with the corrections of
CONVENTIONS.md §1 (the high-r 1/r term of G).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

P_STAR = float(np.sqrt(8.0 * np.sqrt(3.0)))
PHI_HEX = 2.0 * np.pi / 3.0


def p_star(n=6):
    """Isoperimetric shape index of the regular n-gon of unit area, sqrt(4 n tan(π/n))."""
    n = np.asarray(n, dtype=float)
    return np.sqrt(4.0 * n * np.tan(np.pi / n))


def _cell_energy(p, p0, r):
    return 0.5 * (p * p / P_STAR**2 - 1.0) ** 2 + 0.5 * r * (p - p0) ** 2


def perimeter(p0, r):
    """Ground-state perimeter of the regular hexagon (incompatible branch), and a flag.

    Returns
    -------
    p : ndarray
        The positive root of the cubic that is the lowest local minimum of e(p); NaN where
        none exists (collapse).
    metastable : ndarray of bool
        The collapsed state p = 0 has lower energy than that minimum.
    delta : ndarray
        p − p0, computed without cancellation (it is O(1/r) at large r).
    """
    p0, r = np.broadcast_arrays(np.asarray(p0, dtype=float), np.asarray(r, dtype=float))
    shape = p0.shape
    p0f, rf = p0.ravel(), r.ravel()
    ps2, ps4 = P_STAR**2, P_STAR**4
    b = 0.5 * (rf * ps4 - 2.0 * ps2)
    c = -0.5 * rf * ps4 * p0f
    comp = np.zeros((len(p0f), 3, 3))
    comp[:, 0, 1] = -b
    comp[:, 0, 2] = -c
    comp[:, 1, 0] = 1.0
    comp[:, 2, 1] = 1.0
    roots = np.linalg.eigvals(comp)  # (n, 3)
    real = np.abs(roots.imag) <= 1e-9 * (1.0 + np.abs(roots.real))
    x = np.where(real, roots.real, np.nan)
    for _ in range(3):  # Newton polish
        f = x**3 + b[:, None] * x + c[:, None]
        fp = 3.0 * x * x + b[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where(fp != 0, f / fp, 0.0)
        x = x - step
    # the excess δ = p − p0 from the same cubic written in δ (no cancellation at large r):
    # δ³ + 3p0 δ² + (3p0² + b) δ + p0 (p0² − p*²) = 0
    q = p0f[:, None]
    d = x - q
    for _ in range(2):
        f = d**3 + 3 * q * d * d + (3 * q * q + b[:, None]) * d + q * (q * q - ps2)
        fp = 3 * d * d + 6 * q * d + 3 * q * q + b[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            d = d - np.where(fp != 0, f / fp, 0.0)
    x = q + d
    curv = 6.0 * x * x / ps4 - 2.0 / ps2 + rf[:, None]
    ok = (x > 0) & (curv > 0)
    en = np.where(ok, _cell_energy(x, p0f[:, None], rf[:, None]), np.inf)
    best = np.argmin(en, axis=1)
    idx = np.arange(len(x))
    has = np.isfinite(en[idx, best])
    p = np.where(has, x[idx, best], np.nan)
    delta = np.where(has, d[idx, best], np.nan)
    e0 = 0.5 + 0.5 * rf * p0f**2
    meta = has & (e0 < en[idx, best])
    return p.reshape(shape), meta.reshape(shape), delta.reshape(shape)


@dataclass
class MeanField:
    """Mean-field state and moduli (arrays broadcast over p0 and r).

    Attributes
    ----------
    regime : ndarray of str
        ``incompatible``, ``compatible``, ``critical`` (p0 = p*) or ``collapsed``.
    p, a, tension : ndarray
    G, K, Y, nu : ndarray
        Relaxed (non-affine) moduli.
    G_aff, K_aff, Y_aff, nu_aff : ndarray
        Affine moduli where unique (G_aff, Y_aff, nu_aff are NaN in the compatible regime,
        where they depend on the ground state: see :func:`affine_shear_range`).
    metastable : ndarray of bool
    """

    p0: np.ndarray
    r: np.ndarray
    regime: np.ndarray
    p: np.ndarray
    a: np.ndarray
    tension: np.ndarray
    G: np.ndarray
    K: np.ndarray
    Y: np.ndarray
    nu: np.ndarray
    G_aff: np.ndarray
    K_aff: np.ndarray
    Y_aff: np.ndarray
    nu_aff: np.ndarray
    metastable: np.ndarray

    def point(self, i=()):
        """Scalars of one point as a dict."""
        return {k: (getattr(self, k)[i].item() if hasattr(getattr(self, k)[i], "item")
                    else getattr(self, k)[i])
                for k in ("p0", "r", "regime", "p", "a", "tension", "G", "K", "Y", "nu",
                          "G_aff", "K_aff", "Y_aff", "nu_aff", "metastable")}


def _isotropic(K, G):
    with np.errstate(invalid="ignore", divide="ignore"):
        Y = np.where(K + G != 0, 4.0 * K * G / (K + G), np.nan)
        nu = np.where(K + G != 0, (K - G) / (K + G), np.nan)
    return Y, nu


def mean_field(p0, r) -> MeanField:
    """The full mean-field state and moduli at (p0, r) (broadcast arrays)."""
    p0, r = np.broadcast_arrays(np.asarray(p0, dtype=float), np.asarray(r, dtype=float))
    p_inc, meta, delta = perimeter(p0, r)
    a_inc = p_inc**2 / P_STAR**2
    with np.errstate(invalid="ignore", divide="ignore"):
        G_inc = r * delta * p_inc / (4.0 * a_inc)
        K_inc = a_inc + r * p_inc * p0 / (4.0 * a_inc)
    comp = p0 > P_STAR
    crit = p0 == P_STAR
    coll = ~comp & ~crit & (~np.isfinite(p_inc) | ~(K_inc > 0))
    regime = np.where(comp, "compatible", np.where(crit, "critical",
                                                   np.where(coll, "collapsed", "incompatible")))
    nan = np.full(p0.shape, np.nan)
    p = np.where(comp, p0, np.where(crit, P_STAR, np.where(coll, nan, p_inc)))
    a = np.where(comp | crit, 1.0, np.where(coll, nan, a_inc))
    tension = np.where(comp | crit, 0.0, np.where(coll, nan, 2.0 * r * delta))
    G = np.where(comp | crit, 0.0, np.where(coll, nan, G_inc))
    K = np.where(comp, 1.0, np.where(crit, 1.0 + 0.25 * r * P_STAR**2, np.where(coll, nan,
                                                                                K_inc)))
    Y, nu = _isotropic(K, G)
    G_aff = np.where(comp, nan, 1.5 * G)
    K_aff = np.where(comp | crit, 1.0 + 0.25 * r * p0**2, K)
    Y_aff, nu_aff = _isotropic(K_aff, G_aff)
    return MeanField(p0, r, regime, p, a, tension, G, K, Y, nu, G_aff, K_aff, Y_aff, nu_aff,
                     meta & ~comp)


def relaxed_moduli(p0, r) -> dict:
    """Relaxed G, K, Y, ν (dict of arrays)."""
    mf = mean_field(p0, r)
    return {"G": mf.G, "K": mf.K, "Y": mf.Y, "nu": mf.nu}


def affine_moduli(p0, r) -> dict:
    """Affine ("constrained") G, K, Y, ν where unique (G, Y, ν NaN when compatible)."""
    mf = mean_field(p0, r)
    return {"G": mf.G_aff, "K": mf.K_aff, "Y": mf.Y_aff, "nu": mf.nu_aff}


def is_collapsed(p0, r):
    """True where the hexagonal ground state collapses."""
    return mean_field(p0, r).regime == "collapsed"


# ---------------------------------------------------------------------- compatible family
def f_phi(phi):
    """f(φ) = (2 + cos φ)/sin φ, minimal (√3) at φ = 2π/3."""
    phi = np.asarray(phi, dtype=float)
    return (2.0 + np.cos(phi)) / np.sin(phi)


def compatible_shape(p0, phi, branch=1):
    """The φ-family compatible ground state (a = 1, p = p0).

    Parameters
    ----------
    p0 : float or array
    phi : float or array
        Needs p0² ≥ 8 f(φ).
    branch : {+1, −1}
        +1: h = (p0 + √(p0² − 8f))/(2f) (tall, narrow); −1: the other root (short, wide).

    Returns
    -------
    dict with h, w, l1, l2 (NaN where no such shape exists).
    """
    p0 = np.asarray(p0, dtype=float)
    f = f_phi(phi)
    with np.errstate(invalid="ignore"):
        disc = np.sqrt(p0 * p0 - 8.0 * f)
    s = 1.0 if branch >= 0 else -1.0
    h = (p0 + s * disc) / (2.0 * f)
    w = (p0 - s * disc) / 4.0
    l1 = w + 0.5 * h / np.tan(phi)
    l2 = 0.5 * h / np.sin(phi)
    bad = ~(l1 > 0) | ~(l2 > 0)
    out = {"h": h, "w": w, "l1": l1, "l2": l2}
    return {k: np.where(bad, np.nan, v) for k, v in out.items()}


def compatible_affine_shear(p0, r, phi, branch=1):
    """Affine shear modulus of the φ-family ground state, r (l1 + 2 l2 cos 2φ)²."""
    s = compatible_shape(p0, phi, branch)
    return np.asarray(r, dtype=float) * (s["l1"] + 2.0 * s["l2"] * np.cos(2.0 * np.asarray(
        phi, dtype=float))) ** 2


def affine_shear_range(p0, r, n=4001):
    """(min, max) of the affine shear modulus over the φ family and both branches (p0 ≥ p*)."""
    p0 = float(p0)
    if p0 < P_STAR:
        return (np.nan, np.nan)
    phi = np.linspace(1e-6, np.pi - 1e-6, n)
    vals = np.concatenate([compatible_affine_shear(p0, r, phi, +1),
                           compatible_affine_shear(p0, r, phi, -1),
                           np.atleast_1d(compatible_affine_shear(p0, r, PHI_HEX, 1))])
    vals = vals[np.isfinite(vals)]
    return (float(vals.min()), float(vals.max())) if len(vals) else (np.nan, np.nan)


# ---------------------------------------------------------------------- expansions
def low_r(p0, r) -> dict:
    """First-order expansions for r ≪ 1/p*² (incompatible regime); errors are O(r²)."""
    p0, r = np.broadcast_arrays(np.asarray(p0, dtype=float), np.asarray(r, dtype=float))
    ps = P_STAR
    return {
        "p": ps - ps**2 * (ps - p0) * r / 4.0,
        "a": 1.0 - ps * (ps - p0) * r / 2.0,
        "tension": 2.0 * r * (ps - p0),
        "G": 0.25 * ps * (ps - p0) * r,
        "K": 1.0 + 0.25 * ps * (3.0 * p0 - 2.0 * ps) * r,
        "Y": ps * (ps - p0) * r,
        "nu": 1.0 + 0.5 * ps * (p0 - ps) * r,
    }


def high_r(p0, r) -> dict:
    """Expansions for r ≫ 1/p*² (incompatible regime, p0 > 0).

    Orders of the neglected terms: p, a, G, ν: O(1/r²); tension, K, Y: O(1/r).
    G carries the corrected 1/r term −2 p0² (p*² − p0²)/(p*⁶ r) (CONVENTIONS.md §1).
    """
    p0, r = np.broadcast_arrays(np.asarray(p0, dtype=float), np.asarray(r, dtype=float))
    ps2 = P_STAR**2
    q = 1.0 - p0**2 / ps2
    return {
        "p": p0 + 2.0 * p0 / ps2 * q / r,
        "a": p0**2 / ps2 + 4.0 * p0**2 / ps2**2 * q / r,
        "tension": 4.0 * p0 / ps2 * q,
        "G": 0.5 * q - 2.0 * p0**2 * (ps2 - p0**2) / (P_STAR**6 * r),
        "K": 0.25 * ps2 * r + (1.5 * p0**2 / ps2 - 0.5),
        "Y": 2.0 * (ps2 - p0**2) / ps2,
        "nu": 1.0 - 4.0 * (ps2 - p0**2) / (ps2**2 * r),
    }


#: Poisson ratio at p0 = 0 turns negative above this r (4/(3 p*²) ≈ 0.0962)
NEGATIVE_POISSON_R = 4.0 / (3.0 * P_STAR**2)
#: at p0 = 0 the hexagon collapses above this r (2/p*² ≈ 0.144)
COLLAPSE_R_AT_P0_ZERO = 2.0 / P_STAR**2
#: high-r tension maximum sits at p0 = p*/√3 ≈ 2.149
TENSION_MAX_P0 = P_STAR / np.sqrt(3.0)

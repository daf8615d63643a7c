"""A small gallery of user-defined energy terms (docs/user_terms.md).

Each is one function of one cell (``xy`` (k, 2), its corners counter-clockwise) or one edge
(``a``, ``b`` (2,), its ends), written against the array namespace ``xp`` polymech passes in;
polymech differentiates them exactly. Use them from Python::

    from polymech.energy.user_files import load_function
    term = pm.CellTerm(load_function("examples/terms/gallery.py", "shape_index_penalty"),
                       beta=0.5, q0=3.6)

or from the command line::

    polymech moduli mesh.vtu --p0 3.6 --r 1 \
        --edge-term examples/terms/gallery.py:anisotropic_tension --param lam=0.1 \
        --param alpha=0.5
"""


def _area(xp, xy):
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1))


def _perimeter(xp, xy):
    d = xp.roll(xy, -1, axis=0) - xy
    return xp.sum(xp.sqrt(xp.sum(d * d, axis=1)))


def anisotropic_tension(xp, a, b, lam, alpha=0.5):
    """Planar-polarised line tension Λ L (1 + α cos 2θ), θ the edge's angle to x: edges
    along x pull harder than edges along y (α > 0). Breaks isotropy: C11 ≠ C22."""
    d = b - a
    L = xp.sqrt(xp.sum(d * d))
    return lam * (L + alpha * (d[0] ** 2 - d[1] ** 2) / L)


def shape_index_penalty(xp, xy, beta, q0):
    """β/2 (q − q0)², q = P/√A the cell's shape index: scale free, so it leaves a uniform
    dilation alone (no direct effect on K at a regular lattice); a shear raises q of a
    regular polygon at second order, so it stiffens G when q0 is below the cells' q and
    softens it when q0 is above."""
    q = _perimeter(xp, xy) / xp.sqrt(_area(xp, xy))
    return 0.5 * beta * (q - q0) ** 2


def elongation_penalty(xp, xy, kappa):
    """κ/2 |Q|², Q = the traceless part of the corners' gyration tensor over its trace:
    zero for any regular polygon and under dilation, quadratic in shear — raises G and
    leaves K of a regular lattice unchanged."""
    r = xy - xp.mean(xy, axis=0)
    gxx = xp.mean(r[:, 0] * r[:, 0])
    gyy = xp.mean(r[:, 1] * r[:, 1])
    gxy = xp.mean(r[:, 0] * r[:, 1])
    return 0.5 * kappa * ((gxx - gyy) ** 2 + 4.0 * gxy ** 2) / (gxx + gyy) ** 2

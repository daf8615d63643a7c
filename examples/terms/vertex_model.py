"""The built-in vertex-model terms written as user terms (CONVENTIONS.md §8): area and perimeter
elasticity of one cell, and a line tension of one edge. They reproduce
:class:`polymech.AreaElasticity`, :class:`polymech.PerimeterElasticity` and
:class:`polymech.LineTension` to rounding (``tests/test_user_terms.py``)."""


def area_elasticity(xp, xy, K, A0):
    """K/2 (A - A0)^2, A by the shoelace formula."""
    x, y = xy[:, 0], xy[:, 1]
    A = 0.5 * xp.sum(x * xp.roll(y, -1) - y * xp.roll(x, -1))
    return 0.5 * K * (A - A0) ** 2


def perimeter_elasticity(xp, xy, Gamma, P0):
    """Gamma/2 (P - P0)^2."""
    d = xp.roll(xy, -1, axis=0) - xy
    P = xp.sum(xp.sqrt(xp.sum(d * d, axis=1)))
    return 0.5 * Gamma * (P - P0) ** 2


def line_tension(xp, a, b, Lambda):
    """Lambda L."""
    d = b - a
    return Lambda * xp.sqrt(xp.sum(d * d))

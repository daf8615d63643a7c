"""Options of :func:`polymech.relax`: one dataclass, every default named in
:mod:`polymech.tolerances`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .. import tolerances as tol


@dataclass
class RelaxOptions:
    """What :func:`~polymech.relaxation.relax` does and when it stops.

    Attributes
    ----------
    box : bool or (bool, bool, bool)
        Relax the box shape (strain DOFs, no rotation) as well as the vertices; three flags
        relax only some Voigt modes (e.g. ``(False, True, False)``: the box height alone, the
        seed's uniaxial protocol).
    force_tol, stress_tol : float
        Convergence: max vertex force |∂E/∂x_v| and max |σ| component of the relaxed box
        modes (model units). Raised to the rounding floor where the model's stiffnesses make
        them unreachable (reported).
    step_tol : float
        Convergence also needs the last Newton step below this × the mean edge length.
    max_iter : int
        Newton iterations (accepted or not). Near the rigidity transition of a disordered
        tissue (p0 ≈ 3.9) Newton needs several hundred (580 at 10³ cells, measured).
    first_order : {"auto", "fire", "none"}
        The first-order phase far from equilibrium: FIRE with T1/T2 checks every
        ``check_interval`` steps, handing over to Newton once the topology has settled.
        ``"auto"`` runs it when the start's max force exceeds 1 % of the model's force scale
        (a Voronoi start does, a generated hexagonal lattice does not).
    fire_max_iter : int
        Budget of the first FIRE phase (steps).
    check_interval : int
        FIRE steps between topology checks.
    solver : str
        Factorization backend for the Newton systems (:mod:`polymech.linalg`).
    escape_saddles : bool
        Check stationary points for negative modes and leave along them.
    max_escapes : int
    max_curvature_steps : int
        Negative-curvature line searches taken when an indefinite Hessian keeps forcing the
        damping up (Newton then creeps); they do not count as saddle escapes.
    zero_tol : float
        Eigenvalues below ``zero_tol`` × the eigenvalue scale count as zero.
    collapse_area : float
        A cell whose area falls below this × the mean cell area is collapsed (status
        ``collapsed``) unless a T2 removes it.
    polish_steps : int
        Extra Newton steps once the tolerances are met, while each gains a factor 10.
    chord : {"auto", "on", "off"}
        Chord steps in the Newton phase: after a Newton step whose quadratic model was exact,
        the next gradients are solved with its factorization (one solve, no assembly, no
        factorization) while each step contracts the residual 4× (``CHORD_RATE``).
        ``"auto"``: on from ``CHORD_MIN_VERTICES`` vertices (10⁴-cell Voronoi, 6 seeds:
        the same minima, a quarter fewer factorizations).
    t1 : bool
        Swap edges shorter than ``t1_threshold`` × the current mean edge length (T1
        transitions) and keep relaxing (the batch done at Newton's convergence also takes the
        swappable edges below 1.3 × that, ``driver.DEFER_WIDEN``); ``False`` freezes the
        topology (a vanished edge is then reported, status ``singular``; one the iteration
        budget stopped on its way to zero is named in the ``not_converged`` message).
    t1_threshold, t1_new_length : float
        The swap threshold, and the new edge's length in units of the threshold.
    max_t1 : int, optional
        Stop (``not_converged``) after this many swaps (default 10 per cell).
    t2 : bool
        Remove collapsing triangles by T2 transitions. On by default: a triangle that shrinks
        to nothing is cell extrusion, the standard vertex-model event, and without it the
        relaxation of a disordered tissue cannot finish; every removal is counted, its cell
        id reported. With ``False`` such a state ends ``collapsed``, naming the cell.
    split_vertices : bool
        With ``t1``: split a vertex of four or more edges (also on an open boundary; a mesh
        from another tool, a rosette) where a split lowers the energy — whenever Newton
        converges (at force balance, where a split's energy change is its own), before the
        stability check (:func:`~polymech.relaxation.topology.resolve_vertices`); ``False``
        keeps them as they are (no T1 takes an edge at them).
    t2_area : float
        T2 threshold: triangle area below this × the mean cell area (or an edge below the T1
        threshold while the area is below a tenth of the mean).
    progress : callable, optional
        Called with a dict (phase, iteration, energy, max_force, max_stress, n_t1, n_t2,
        n_cells, elapsed, final) after every iteration and once with ``final=True``.
    """

    box: object = True
    force_tol: float = tol.FORCE_TOL
    stress_tol: float = tol.STRESS_TOL
    step_tol: float = tol.STEP_TOL
    max_iter: int = 1000
    first_order: str = "auto"
    fire_max_iter: int = 20000
    check_interval: int = 10
    solver: str = "auto"
    escape_saddles: bool = True
    max_escapes: int = 10
    max_curvature_steps: int = 100
    zero_tol: float = tol.ZERO_TOL
    collapse_area: float = tol.COLLAPSE_AREA
    polish_steps: int = 3
    chord: str = "auto"
    t1: bool = True
    t1_threshold: float = tol.T1_THRESHOLD
    t1_new_length: float = tol.T1_NEW_LENGTH
    max_t1: int | None = None
    t2: bool = True
    split_vertices: bool = True
    t2_area: float = tol.T2_AREA
    progress: Callable | None = None

    def __post_init__(self):
        from ..errors import ParameterError
        from ..linalg import check_solver_name

        for name in ("force_tol", "stress_tol", "step_tol", "zero_tol", "collapse_area",
                     "t1_threshold", "t1_new_length", "t2_area"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v < float("inf")):
                raise ParameterError(f"RelaxOptions.{name} must be a positive number, got {v!r}")
        if self.t1_threshold >= 0.5:
            raise ParameterError(f"RelaxOptions.t1_threshold must be < 0.5 (a fraction of the "
                                 f"mean edge), got {self.t1_threshold}")
        for name in ("max_iter", "fire_max_iter", "check_interval", "max_escapes"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ParameterError(f"RelaxOptions.{name} must be an integer >= 0, got {v!r}")
        if self.chord not in ("auto", "on", "off"):
            raise ParameterError(f"RelaxOptions.chord must be 'auto', 'on' or 'off', got "
                                 f"{self.chord!r}")
        if self.first_order not in ("auto", "fire", "none"):
            raise ParameterError(f"RelaxOptions.first_order must be 'auto', 'fire' or 'none', "
                                 f"got {self.first_order!r}")
        check_solver_name(self.solver)

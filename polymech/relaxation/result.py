"""What :func:`polymech.relax` returns: the final state and every diagnostic of the run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..status import Status


@dataclass
class RelaxResult:
    """Outcome of :func:`~polymech.relaxation.relax`.

    Attributes
    ----------
    mesh : PolygonMesh
        Final state (its topology is new after T1 / T2 transitions).
    model : Model
        The model of the final topology.
    energy, max_force : float
    stress : ndarray (3,) or None
        Voigt (σxx, σyy, σxy) = (1/A) ∂E/∂e; None for open meshes.
    status : Status
        ``ok``, ``collapsed``, ``unstable``, ``not_converged`` or ``singular``.
    message : str
    converged : bool
        ``status == ok``.
    n_iter : int
        Newton iterations.
    n_fire : int
        FIRE steps.
    escapes : list of dict
        One per saddle left: eigenvalue and energy drop.
    n_negative_modes : int or None
        Of the (box-augmented) Hessian at the final state: negative modes of the vertex
        Hessian plus negative eigenvalues of the box Schur complement.
    n_negative_start : int or None
        Of the start state: > 0 means relaxation began on an unstable state (e.g. the regular
        hexagonal lattice for p0 > p*, a saddle) and had to leave it.
    n_t1, n_t2 : int
    t1_events, t2_events : list of dict
    twofold_events : list of dict
        Dissolved two-fold vertices: vertex (id at the time), cells (start ids, −1 the
        outside), position, length of its shorter edge.
    split_events : list of dict
        Split higher-order vertices: vertex and new_vertex (ids at the time), cells (its ring,
        start ids), pair (the cells sharing the new edge), length, slope (dE/dℓ of the new
        edge's length at ℓ = 0, < 0).
    kept_vertices : list of tuple
        The rings (start cell ids) of the higher-order vertices no split lowered, at the last
        test.
    t2_cells : ndarray
        Ids (in the start mesh) of the cells removed by T2.
    cell_ids : ndarray (C_final,)
        Id in the start mesh of every final cell.
    vertex_ids : ndarray (V_final,)
        Id in the start mesh of every final vertex (T2s and dissolved two-fold vertices remove
        vertices, a T2 keeping the first of its triangle's three; a split adds one, with the
        split vertex's id).
    collapsed_cells : ndarray
    min_edge : float
        Shortest edge of the final state.
    force_tol, stress_tol : float
        The tolerances used (raised to the rounding floor where needed).
    history : list of (phase, energy, max_force, max_stress)
    timings : dict
        Seconds per stage (fire, assembly, factorization, solve, line_search, topology, eigen,
        chord, total); fire and chord are phases whose evaluations and solves are also counted
        under assembly and solve.
    counters : dict
        Numeric factorizations, symbolic analyses, energy+gradient and Hessian assemblies,
        FIRE steps, Newton iterations (chord steps included: ``chord_steps`` kept,
        ``chord_refused`` discarded, present when non-zero); ``local_retreats``: Newton steps
        shortened at the few cells they would invert or fold; ``fallbacks_<reason>`` (present
        when non-zero): returns
        from Newton to FIRE after a big T1/T2 batch (``big_batch``), a batch met far from the
        basin (``far_batch``), the deferred batch near convergence raising the max force above
        FIRE's hand-over force (``kicked_batch``), slow progress far from the basin (``slow``)
        or a stall (``stalled``).
    linear : object or None
        The final stability check (:class:`polymech.relaxation.stability.Stability`): the
        factorization of the pinned Hessian and the solves H⁺Ξ, which the Schur moduli of the
        same state reuse instead of factorizing again.
    solver : str
    """

    mesh: object
    model: object
    energy: float
    max_force: float
    stress: np.ndarray | None
    status: Status = Status.OK
    message: str = ""
    n_iter: int = 0
    n_fire: int = 0
    escapes: list = field(default_factory=list)
    n_negative_modes: int | None = None
    n_negative_start: int | None = None
    n_t1: int = 0
    n_t2: int = 0
    t1_events: list = field(default_factory=list)
    t2_events: list = field(default_factory=list)
    twofold_events: list = field(default_factory=list)
    split_events: list = field(default_factory=list)
    kept_vertices: list = field(default_factory=list)
    t2_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cell_ids: np.ndarray | None = None
    vertex_ids: np.ndarray | None = None
    collapsed_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    min_edge: float = float("nan")
    force_tol: float = float("nan")
    stress_tol: float = float("nan")
    history: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    counters: dict = field(default_factory=dict)
    linear: object = None
    solver: str = ""

    @property
    def converged(self) -> bool:
        """True when the status is ok."""
        return self.status == Status.OK

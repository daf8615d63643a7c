r"""The relaxation's unknowns: vertex displacements and a symmetric box strain.

Corners move as :math:`\mathbf y = (I+e)\mathbf X + \mathbf u_{v}` (no rotation), the box as
a_i → a_i (I+e)ᵀ. Every linear system of the relaxation has the Hessian's sparsity pattern —
the Newton systems H + μ h̄ I, the final stability check's pinned Hessian (vertex 0 fixed, see
:mod:`polymech.linalg.constrained`) and the moduli's — so one symbolic analysis per topology
serves them all.

A Newton step solves the box-augmented system by its Schur complement:

.. math::

    A\,[p, Q] = [g, \Xi_b],\quad
    S = D_{bb} + \mu d̄ I - \Xi_b^{\mathsf T} Q,\quad
    \delta e = -S^{-1}(g_e - \Xi_b^{\mathsf T} p),\quad
    \delta u = -(p + Q\,\delta e),

with the damped vertex Hessian A = H + μ h̄ I; so only the vertex Hessian is factorized (no
augmented matrix is assembled), and the damped augmented matrix is positive definite exactly
when A is (inertia) and S is (3 × 3 or smaller).
"""

from __future__ import annotations

import numpy as np

from ..box import deformation_gradient
from ..errors import ParameterError
from ..geometry import gather
from ..linalg import constrain
from ..linalg.sparse import sym_matvec


class Step:
    """A step: vertex displacements ``du`` (V, 2) and box strain ``de`` (3,) (Voigt)."""

    __slots__ = ("du", "de")

    def __init__(self, du, de):
        self.du, self.de = du, de

    def __mul__(self, a):
        return Step(self.du * a, self.de * a)

    __rmul__ = __mul__

    def size(self, L_ref) -> float:
        """Largest vertex displacement, or box strain × L_ref."""
        return max(float(np.abs(self.du).max()) if self.du.size else 0.0,
                   float(np.abs(self.de).max()) * L_ref)


def box_flags(box) -> tuple:
    """Three Voigt flags from ``RelaxOptions.box``."""
    if isinstance(box, (bool, np.bool_)):
        return (bool(box),) * 3
    flags = tuple(bool(b) for b in box)
    if len(flags) != 3:
        raise ParameterError("box must be a bool or three flags (relax e_xx, e_yy, gamma_xy)")
    return flags


class State:
    """Mesh, model and relaxed box modes of one topology.

    Parameters
    ----------
    model : Model
        Bound to ``mesh``'s topology.
    mesh : PolygonMesh
    box : bool or (bool, bool, bool)
    cell_ids : int array (C,), optional
        Id in the start mesh of every cell (T2 removes cells).
    vertex_ids : int array (V,), optional
        Id in the start mesh of every vertex (T2 and dissolved two-fold vertices remove
        vertices; T1 keeps them).
    """

    def __init__(self, model, mesh, box, cell_ids=None, vertex_ids=None):
        self.model = model
        self.mesh = mesh
        flags = box_flags(box)
        self.box = box
        self.modes = np.flatnonzero(flags) if mesh.periodic else np.zeros(0, dtype=int)
        self.relax_box = len(self.modes) > 0
        self.nv = mesh.n_vertices
        self.fixed = np.array([0, 1])  # vertex 0 pinned
        self.cell_ids = np.arange(mesh.n_cells) if cell_ids is None else cell_ids
        self.vertex_ids = np.arange(mesh.n_vertices) if vertex_ids is None else vertex_ids

    @property
    def assembler(self):
        """The model's assembler."""
        return self.model.assembler

    def corners(self):
        """Unwrapped corner positions of the current mesh, (nnz, 2)."""
        return self.mesh.corner_positions()

    def zero_step(self) -> Step:
        """A step that moves nothing."""
        return Step(np.zeros((self.nv, 2)), np.zeros(3))

    def dcorners(self, step: Step):
        """Corner displacements (nnz, 2) of a step."""
        du = gather(step.du, self.mesh.indices)
        if not step.de.any():
            return du
        Fm = deformation_gradient(step.de) - np.eye(2)
        return self.corners() @ Fm.T + du

    def apply(self, step: Step):
        """The mesh after ``step`` (same topology)."""
        F = deformation_gradient(step.de)
        m = self.mesh
        box = m.box @ F.T if (m.periodic and step.de.any()) else m.box
        return m.with_geometry(m.vertices @ F.T + step.du if step.de.any()
                               else m.vertices + step.du, box)

    def moved(self, mesh) -> "State":
        """The same topology at another geometry."""
        st = State.__new__(State)
        st.__dict__.update(self.__dict__)
        st.mesh = mesh
        return st

    # ------------------------------------------------------------------ linear algebra
    def constrained(self, H, diag):
        """The pinned vertex Hessian (same pattern as H)."""
        return constrain(H, self.fixed, diag)

    def box_step(self, de_modes) -> np.ndarray:
        """The Voigt box strain (3,) of the relaxed modes' components ``de_modes``."""
        de = np.zeros(3)
        de[self.modes] = de_modes
        return de

    def quadratic(self, ev, step: Step) -> float:
        """gᵀz + ½ zᵀ A z for the full (box-augmented) Hessian A at ``ev``."""
        du = step.du.ravel()
        de = step.de[self.modes]
        g = ev.gradient.ravel()
        q = g @ du + 0.5 * du @ sym_matvec(ev.hessian_upper, du)
        if self.relax_box:
            xi = ev.xi[:, self.modes]
            D = ev.d2E_de2[np.ix_(self.modes, self.modes)]
            q += ev.dE_de[self.modes] @ de + du @ (xi @ de) + 0.5 * de @ D @ de
        return float(q)

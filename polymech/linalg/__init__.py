"""Linear algebra: factorization backends behind one interface, inertia and zero-mode
counting, the spectral null filter and pseudo-inverse solves, Krylov + AMG."""

from .backends import (BACKENDS, ITERATIVE, SOLVER_NAMES, Factorization, Factorizer,
                       available_backends, check_solver_name, resolve_backend)
from .constrained import PinnedSolve, constrain, eigenvalue_scale, pinned_solve
from .krylov import iterative_solve
from .modes import ModeCount, count_modes, lowest_eigenvalues, lowest_mode, null_filter
from .pinv import SolveReport, pinv_solve, refine
from .sparse import (SymmetricUpper, add_diagonal, diag_scale, diagonal_positions,
                     full_from_upper, scaled, sym_matvec, upper)

__all__ = ["BACKENDS", "ITERATIVE", "SOLVER_NAMES", "Factorization", "Factorizer",
           "available_backends", "check_solver_name", "resolve_backend", "iterative_solve",
           "ModeCount", "count_modes", "lowest_eigenvalues", "lowest_mode", "null_filter",
           "SolveReport", "pinv_solve", "refine", "add_diagonal", "diag_scale",
           "diagonal_positions", "scaled", "upper", "full_from_upper", "sym_matvec", "SymmetricUpper",
           "PinnedSolve", "constrain",
           "eigenvalue_scale", "pinned_solve"]

"""The linear-response side: result types, the Schur complement, the finite-strain protocol,
cross-checks and the whole relax-then-moduli pipeline. Imports nothing above it."""

from .check import apply_check, cross_check
from .finite_strain import PROTOCOLS, finite_strain_moduli
from .pipeline import compute_moduli
from .schur import affine_moduli, protocol_fields, schur_moduli
from .types import Moduli, ModuliResult

__all__ = ["Moduli", "ModuliResult", "affine_moduli", "schur_moduli", "protocol_fields",
           "finite_strain_moduli", "PROTOCOLS", "cross_check", "apply_check", "compute_moduli"]

"""Ground states: the relaxation of vertices, box and topology as composed phases — FIRE far
from equilibrium, Newton at a fixed topology, T1/T2 batches between them, a stability check
whose factorization the moduli reuse."""

from .driver import relax
from .options import RelaxOptions
from .result import RelaxResult

__all__ = ["relax", "RelaxOptions", "RelaxResult"]

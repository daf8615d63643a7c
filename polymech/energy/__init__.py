"""Energy terms: each a small object with local energy, gradient and Hessian; a model sums the
terms it declares and nothing else."""

from .area import AreaElasticity
from .base import EnergyTerm, Local
from .perimeter import PerimeterElasticity
from .tension import LineTension
from .user import CellTerm, EdgeTerm

__all__ = ["AreaElasticity", "PerimeterElasticity", "LineTension", "EnergyTerm", "Local",
           "CellTerm", "EdgeTerm"]

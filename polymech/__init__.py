"""polymech — mechanics of polygon meshes: the 2D cellular vertex model.

Data flow: mesh → model (energy terms) → relaxed state → linear response → result → files.

>>> import polymech as pm
>>> mesh = pm.generate.hexagonal(8, 8)
>>> model = pm.Model.vertex_model(mesh, p0=3.0, r=0.1)
>>> res = pm.compute_moduli(model, mesh)
>>> round(res.relaxed.G, 5), round(res.relaxed.K, 5), round(res.affine.G, 5)
(0.0516, 1.1916, 0.0774)
"""

from ._version import __version__
from . import generate, meanfield
from .energy import AreaElasticity, CellTerm, EdgeTerm, LineTension, PerimeterElasticity
from .errors import MeshError, ParameterError, PolymechError
from .io import read_mesh, read_results, write_mesh, write_results
from .io.export import export_vtk
from .mesh import PolygonMesh
from .model import Model
from .relaxation import RelaxOptions, RelaxResult, relax
from .response import (Moduli, ModuliResult, affine_moduli, compute_moduli,
                       finite_strain_moduli, schur_moduli)
from .response.rheology import RheologyResult, rheology
from .status import Status

__all__ = [
    "__version__", "PolygonMesh", "Model", "AreaElasticity", "PerimeterElasticity",
    "LineTension", "relax", "RelaxOptions", "RelaxResult", "compute_moduli", "schur_moduli",
    "affine_moduli", "finite_strain_moduli", "Moduli", "ModuliResult", "Status", "read_mesh",
    "write_mesh", "read_results", "write_results", "generate", "meanfield", "PolymechError",
    "MeshError", "ParameterError", "CellTerm", "EdgeTerm",
    "export_vtk", "rheology", "RheologyResult",
]

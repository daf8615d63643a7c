"""polymech — mechanics of polygon meshes: the 2D cellular vertex model.

Data flow: mesh → model (energy terms) → relaxed state → linear response → result → files.

>>> import polymech as pm
>>> mesh = pm.generate.hexagonal(8, 8)
>>> model = pm.Model.vertex_model(mesh, p0=3.0, r=0.1)
>>> res = pm.compute_moduli(model, mesh)
>>> round(res.relaxed.G, 5), round(res.relaxed.K, 5), round(res.affine.G, 5)
(0.0516, 1.1916, 0.0774)
"""

__version__ = "0.1.0"

from . import generate, meanfield
from .energy import AreaElasticity, LineTension, PerimeterElasticity
from .errors import MeshError, ParameterError, PolymechError
from .mesh import PolygonMesh
from .model import Model
from .moduli import Moduli, ModuliResult, affine_moduli, compute_moduli, schur_moduli
from .relax import RelaxOptions, RelaxResult, relax
from .io import read_mesh, read_results, write_mesh, write_results

__all__ = [
    "PolygonMesh", "Model", "AreaElasticity", "PerimeterElasticity", "LineTension",
    "relax", "RelaxOptions", "RelaxResult", "compute_moduli", "schur_moduli",
    "affine_moduli", "Moduli", "ModuliResult", "read_mesh", "write_mesh", "read_results",
    "write_results", "generate", "meanfield", "PolymechError", "MeshError", "ParameterError",
]

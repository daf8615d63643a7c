"""Files: meshes in (meshio / VTK formats) and out, and the HDF5 results schema."""

from .mesh_io import read_mesh, write_mesh
from .results import read_results, write_results

__all__ = ["read_mesh", "write_mesh", "read_results", "write_results"]

"""Files: meshes in (VTK, meshio formats, tyssue, label images, results files) and out, and the
HDF5 results schema."""

from .mesh_io import MESH_OUT_EXT, check_mesh_output, read_mesh, write_mesh
from .paths import check_output
from .results import read_results, write_results

__all__ = ["read_mesh", "write_mesh", "check_mesh_output", "check_output", "MESH_OUT_EXT",
           "read_results", "write_results"]

"""Mesh generators: one per file."""

from .hexagonal import HEX_SIDE, hexagonal
from .phi import phi_lattice
from .tilted import tilted
from .voronoi import voronoi

__all__ = ["hexagonal", "tilted", "phi_lattice", "voronoi", "HEX_SIDE"]

"""Polygon meshes: the immutable record, its cached topology, construction from polygon soups,
validation, and topology changes (T1, T2) that keep images, orientation and CSR valid."""

from .build import corner_images, wrap01
from .polygon import PARAMETER_NAMES, PolygonMesh
from .topology import Bucket, Edges, Topology
from .validate import validate

from_polygons = PolygonMesh.from_polygons
from_corners = PolygonMesh.from_corners

__all__ = ["PolygonMesh", "Topology", "Bucket", "Edges", "PARAMETER_NAMES", "from_polygons",
           "from_corners", "corner_images", "wrap01", "validate"]

"""polymech — mechanics of polygon meshes: the 2D cellular vertex model."""

__version__ = "0.1.0"

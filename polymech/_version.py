"""The package version (a module of its own so that writers can import it without the root)."""

__version__ = "0.2.0"

"""Output paths checked before any work is done, so a long run never fails at the end."""

from __future__ import annotations

import os

from ..errors import PolymechError


def check_output(path, suffixes, what, inputs=()):
    """Refuse an output path before any work: wrong suffix, a directory, the input file
    itself, a folder that does not exist or is not writable. Returns the path."""
    if path is None:
        return None
    ext = os.path.splitext(path)[1].lower()
    if ext not in suffixes:
        raise PolymechError(f"{path}: {what} must end in {' or '.join(suffixes)}"
                            + (f" (got '{ext}')" if ext else " (no suffix)"))
    if os.path.isdir(path):
        raise PolymechError(f"{path}: is a directory")
    for src in inputs:
        if src and os.path.exists(src) and os.path.exists(path) and os.path.samefile(src, path):
            raise PolymechError(f"{path}: is the input file; refusing to overwrite it")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise PolymechError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise PolymechError(f"{path}: not writable")
    return path

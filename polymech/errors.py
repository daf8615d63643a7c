"""The one exception family polymech raises for bad input.

Every problem a user can cause (a malformed mesh, a bad parameter, an unreadable file) raises a
:class:`PolymechError` (or a subclass) whose message is one line naming the problem. The command
line turns it into exit code 2 and that line on stderr. Physical outcomes that are not errors (a
collapsed cell, a saddle, a failed convergence) are *statuses* on results, never exceptions.
"""

from __future__ import annotations


class PolymechError(ValueError):
    """Bad input: the message names the problem in one line."""


class MeshError(PolymechError):
    """A mesh that is not a valid polygon tiling; the message names cell / vertex ids."""


class ParameterError(PolymechError):
    """An energy or solver parameter outside its domain."""


class NonFiniteEnergy(ParameterError):
    """A term whose energy or derivatives are not finite at the state asked (e.g. log A at an
    inverted cell); a relaxation that meets it at a trial it would refuse anyway refuses it."""


class SolverError(PolymechError):
    """A linear-algebra request that cannot be honoured (e.g. a superseded factorization)."""


class SceneError(PolymechError):
    """A scene file that is not valid; the message names the section and key."""

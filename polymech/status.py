"""The one enumeration of result statuses (CONVENTIONS.md §5).

Every result polymech returns carries a :class:`Status` and a one-line message saying why. A
status is not an error: the result is still written and printed (the CLI exits 3 for any status
but ``ok``). :class:`Status` is a ``str`` enum, so ``Status.OK == "ok"`` and JSON / HDF5 writers
store the plain word.
"""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """Outcome of a relaxation or a linear-response computation."""

    #: converged to a force-balanced, stable state; the moduli are elastic constants
    OK = "ok"
    #: a cell's area went to zero (and no T2 transition could remove it)
    COLLAPSED = "collapsed"
    #: the state has negative Hessian modes (a saddle), or the relaxed stiffness is not positive
    UNSTABLE = "unstable"
    #: the relaxation or a solve did not reach its tolerance
    NOT_CONVERGED = "not_converged"
    #: no linear response at this resolution (zero modes couple to the strain, a vanishing edge,
    #: a one-sided response, an iterative solver on a floppy state)
    SINGULAR = "singular"
    #: the run was interrupted (Ctrl-C); nothing half-written was kept
    INTERRUPTED = "interrupted"

    def __str__(self) -> str:  # print the word, not "Status.OK"
        return self.value

    @property
    def ok(self) -> bool:
        """True for Status.OK."""
        return self is Status.OK


#: the order in which statuses override each other when stages are combined (worst last)
SEVERITY = (Status.OK, Status.SINGULAR, Status.NOT_CONVERGED, Status.UNSTABLE,
            Status.COLLAPSED, Status.INTERRUPTED)

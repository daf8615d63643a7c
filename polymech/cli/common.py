"""What every verb shares: the one-line-error parser, number parsers, output-path checks made
before any work, and JSON printing."""

from __future__ import annotations

import argparse
import json
import shlex
import sys

import numpy as np

from ..io.paths import check_output  # noqa: F401  (re-exported for the verbs)

EXIT_OK, EXIT_USAGE, EXIT_FLAGGED = 0, 2, 3
#: exit code after a closed stdout (e.g. piped into ``head``), as standard tools do (128 + 13)
EXIT_PIPE = 141
#: parameters whose squares overflow cannot enter the energy (E ~ Γ P², K A²)
MAX_MAGNITUDE = 1e150


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message):
        """Exit 2 with one line on stderr."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def number(name, *, low=None, high=None, low_open=False, high_open=False,
           magnitude=MAX_MAGNITUDE):
    """An argparse type: a finite float within [low, high] (open ends on request) and of
    magnitude at most ``magnitude``."""
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {s!r}")
        if abs(v) > magnitude:
            raise argparse.ArgumentTypeError(
                f"{name} = {s} is too large (|value| <= {magnitude:g}: its square would "
                "overflow in the energy)")
        if low is not None and (v < low or (low_open and v == low)):
            raise argparse.ArgumentTypeError(f"{name} must be {'>' if low_open else '>='} "
                                             f"{low:g}, got {s}")
        if high is not None and (v > high or (high_open and v == high)):
            raise argparse.ArgumentTypeError(f"{name} must be {'<' if high_open else '<='} "
                                             f"{high:g}, got {s}")
        return v
    return conv


def integer(name, low=1, high=None):
    """An argparse type: an integer within [low, high]."""
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"{name} must be >= {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"{name} must be <= {high}, got {v}")
        return v
    return conv


def box_argument(p):
    """``--box A1X A1Y A2X A2Y``: a periodic box for files without one."""
    p.add_argument("--box", type=number("--box"), nargs=4, metavar=("A1X", "A1Y", "A2X", "A2Y"),
                   help="periodic box (rows = lattice vectors) for files without one")


def command_line(argv) -> str:
    """The command as typed, for results files."""
    args = argv if argv is not None else sys.argv[1:]
    return "polymech " + " ".join(shlex.quote(a) for a in args)


def print_json(obj):
    """One JSON object on stdout (no NaN: JSON has none)."""
    print(json.dumps(obj, allow_nan=False))


def fmt(x, spec=".6g", missing="n/a"):
    """A number for text output; ``missing`` for None / non-finite."""
    if x is None:
        return missing
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return format(int(x), spec if spec.endswith("d") else "d")
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    return format(xf, spec) if np.isfinite(xf) else missing

"""The ``polymech`` command line (CONVENTIONS.md §5): one module per verb — parse, call the
API, print.

Exit codes: 0 ok; 2 bad input or usage (one line on stderr, no traceback); 3 a flagged state
(the result is still written and printed); 130 interrupted (Ctrl-C; nothing half-written is
left); 141 stdout closed early (e.g. piped into ``head``). ``--json`` prints exactly one JSON
object on stdout; progress and logs go to stderr. Python warnings are routed into the log
(shown with ``-v``), so stderr carries only polymech's own lines.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys

from .._version import __version__
from ..errors import PolymechError
from .common import EXIT_PIPE, EXIT_USAGE, Parser

#: verb → module of this package (each has ``add_parser(subparsers)`` and ``run(args, argv)``)
VERBS = {
    "generate": "generate",
    "moduli": "moduli",
    "meanfield": "meanfield",
    "check": "check",
    "export": "export",
    "render": "render",
    "info": "info",
    "plot": "plot",
    "run": "run",
    "rheology": "rheology",
}

EXIT_INTERRUPTED = 130


def build_parser() -> Parser:
    """The argument parser of every verb."""
    p = Parser(prog="polymech", description="Vertex-model mechanics of polygon meshes.")
    p.add_argument("--version", action="version", version=f"polymech {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging on stderr")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser, metavar="VERB")
    for verb, mod in VERBS.items():
        importlib.import_module(f".{mod}", __name__).add_parser(sub)
    return p


def main(argv=None) -> int:
    """Run the command line ``argv`` (default sys.argv[1:]); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * args.verbose
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="polymech %(levelname)s: %(message)s")
    logging.captureWarnings(True)
    if args.verbose == 0:
        logging.getLogger("py.warnings").setLevel(logging.ERROR)
    run = importlib.import_module(f".{VERBS[args.verb]}", __name__).run
    try:
        return run(args, argv)
    except PolymechError as exc:
        print(f"polymech: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_PIPE
    except KeyboardInterrupt:
        print("polymech: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        where = exc.filename or getattr(args, "output", None) or getattr(args, "mesh", "")
        print(f"polymech: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE


def _silence_stdout():
    """After EPIPE: point stdout at /dev/null so the interpreter's final flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # pragma: no cover
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""Progress lines on stderr for long relaxations: quiet for the first seconds, then one line
every few seconds (rewritten in place on a terminal, appended otherwise)."""

from __future__ import annotations

import os
import sys
import time


class RelaxProgress:
    """A ``progress`` callback for :func:`polymech.relax` (see :class:`RelaxOptions`).

    Parameters
    ----------
    stream : file
        Default stderr.
    delay, every : float
        Seconds before the first line (default 3, or ``POLYMECH_PROGRESS_DELAY``), and between
        lines.
    """

    def __init__(self, stream=None, delay=None, every=2.0):
        self.stream = stream or sys.stderr
        if delay is None:  # POLYMECH_PROGRESS_DELAY (seconds) overrides the default 3
            delay = float(os.environ.get("POLYMECH_PROGRESS_DELAY", "3"))
        self.delay, self.every = delay, every
        self.t0 = time.perf_counter()
        self.last = None
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.shown = False

    def __call__(self, info: dict):
        now = time.perf_counter()
        if now - self.t0 < self.delay or (self.last is not None and now - self.last < self.every):
            if not info.get("final"):
                return
            if not self.shown:
                return
        self.last = now
        line = (f"polymech: relax {info.get('phase', ''):>6} it {info.get('iteration', 0):5d}  "
                f"E {info.get('energy', float('nan')):.10g}  max force "
                f"{info.get('max_force', float('nan')):.2e}  T1 {info.get('n_t1', 0)}  "
                f"T2 {info.get('n_t2', 0)}  {now - self.t0:7.1f} s")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if info.get("final") else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self.shown = True

"""Forked worker pools whose children leave interrupts to the parent.

The CLI turns SIGTERM into ``KeyboardInterrupt`` so that long runs unwind and keep their
finished work.  Forked children inherit that handler, and ``Pool.terminate`` (run when a
``with Pool(...)`` block exits, also after a normal finish) sends them SIGTERM: each would print
a traceback.  :func:`fork_pool`'s children take SIGTERM's default action (exit quietly) and
ignore SIGINT (Ctrl-C reaches the whole process group; the parent unwinds and terminates them).
"""

from __future__ import annotations

import multiprocessing.pool
import signal


def _quiet_child() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def fork_pool(processes: int) -> multiprocessing.pool.Pool:
    """A ``fork`` pool of ``processes`` workers (they share the parent's memory copy-on-write;
    POSIX only) that exit quietly when terminated."""
    import multiprocessing as mp

    return mp.get_context("fork").Pool(processes, initializer=_quiet_child)

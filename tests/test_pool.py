"""Forked worker pools (dyncrb._pool)."""

from __future__ import annotations

import signal
import sys

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="fork pools are POSIX only")


def _handlers(_: int) -> tuple[object, object]:
    return signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)


def _raise_interrupt(_sig: int, _frame: object) -> None:
    raise KeyboardInterrupt


def test_fork_pool_children_leave_interrupts_to_the_parent():
    """The CLI's SIGTERM-as-KeyboardInterrupt handler is not inherited: terminated workers
    exit quietly (they printed a traceback each, now and then, when a pool closed)."""
    from dyncrb._pool import fork_pool

    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        with fork_pool(2) as pool:
            got = pool.map(_handlers, range(4))
    finally:
        signal.signal(signal.SIGTERM, old)
    assert got == [(signal.SIG_DFL, signal.SIG_IGN)] * 4
    assert signal.getsignal(signal.SIGTERM) is old  # the parent's own handlers are its own

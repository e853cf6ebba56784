"""Minimal stage-progress reporting to stderr (silenced with ``enabled=False``)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager


class Stages:
    """Prints ``[k/n] label ... 1.23 s`` for each stage of a long job and records the timings."""

    def __init__(self, n_stages: int, *, enabled: bool = True) -> None:
        self.n = n_stages
        self.k = 0
        self.enabled = enabled
        self.timings_s: dict[str, float] = {}

    @contextmanager
    def stage(self, label: str) -> Iterator[None]:
        """Time one stage."""
        self.k += 1
        if self.enabled:
            print(f"[{self.k}/{self.n}] {label} ...", end="", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        yield
        dt = time.perf_counter() - t0
        self.timings_s[label] = dt
        if self.enabled:
            print(f" {dt:.2f} s", file=sys.stderr, flush=True)


def note(message: str, *, enabled: bool = True) -> None:
    """Print one progress message to stderr."""
    if enabled:
        print(message, file=sys.stderr, flush=True)

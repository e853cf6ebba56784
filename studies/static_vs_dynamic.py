"""Static vs dynamic bounds for Starlink Phase 1 (the study of issue 3).

Question: how much do the orbital dynamics buy over the paper's instantaneous bound, how
optimistic is the paper's "neighbours known" assumption compared with the exact joint bound,
and what stays unobservable without ground stations?

This script is the same as ``dyncrb study static-vs-dynamic``; it writes
``results/static_vs_dynamic/summary.json`` and the figures.

Run: ``python studies/static_vs_dynamic.py [--quick] [--orbits 1] [--q 0 1e-8 1e-6]``
"""

from __future__ import annotations

# %%
import sys

from dyncrb.cli import main

# %%
if __name__ == "__main__":
    args = sys.argv[1:]
    if "--out" not in args:
        args = ["--out", "results/static_vs_dynamic", *args]
    sys.exit(main(["study", "static-vs-dynamic", *args]))

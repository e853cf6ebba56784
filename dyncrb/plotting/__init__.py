"""Plotting for dyncrb (matplotlib is imported only inside this subpackage).

Plot functions take a matplotlib axes first, draw on it and return the artists they created;
inputs are SI (m, s, rad) and converted to display units (km, deg) at drawing time. See
:mod:`dyncrb.plotting.paper` for the figures of Turner & Rajan.
"""

from __future__ import annotations

from dyncrb.plotting import paper
from dyncrb.plotting.paper import *  # the public API of paper (its __all__), re-exported

__all__ = list(paper.__all__)

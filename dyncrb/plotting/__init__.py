"""Plotting for dyncrb (matplotlib is imported only inside this subpackage).

Plot functions take a matplotlib axes first, draw on it and return the artists they created;
inputs are SI (m, s, rad) and converted to display units (km, deg) at drawing time. See
:mod:`dyncrb.plotting.paper` for the figures of Turner & Rajan.
"""

from __future__ import annotations

from dyncrb.plotting.constellation import (
    plot_bound_map,
    plot_bounds_per_shell,
    plot_shells_raan_u,
    render_constellation_figures,
)
from dyncrb.plotting.dynamic import (
    plot_bounds_vs_time,
    plot_eigen_spectrum,
    plot_ratio_vs_time,
    render_static_vs_dynamic_figures,
)
from dyncrb.plotting.paper import (
    plot_ground_track,
    plot_network_3d,
    plot_rcrb_boxplots,
    plot_rcrb_time,
    plot_rcrb_vs_longitude,
    plot_station_map,
    render_paper_figures,
)

__all__ = [
    "plot_bound_map",
    "plot_bounds_per_shell",
    "plot_bounds_vs_time",
    "plot_eigen_spectrum",
    "plot_ground_track",
    "plot_network_3d",
    "plot_ratio_vs_time",
    "plot_rcrb_boxplots",
    "plot_rcrb_time",
    "plot_rcrb_vs_longitude",
    "plot_shells_raan_u",
    "plot_station_map",
    "render_constellation_figures",
    "render_paper_figures",
    "render_static_vs_dynamic_figures",
]

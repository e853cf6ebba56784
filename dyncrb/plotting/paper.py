"""Figures of Turner & Rajan, "Performance Bounds for Cooperative Localisation in the Starlink
Network".

Every plot function takes a matplotlib axes first, draws on it, and returns the artists it
created (a dict keyed by role). Inputs are in SI units (metres, seconds, radians); the
conversion to display units (km, deg) happens here, at drawing time. Nothing here uses pyplot:
:func:`render_paper_figures` builds :class:`matplotlib.figure.Figure` objects directly, so it
works headless and leaves no figure registered anywhere.

=================================  ========================================================
function                           paper figure
=================================  ========================================================
:func:`plot_network_3d`            Fig. 1 (network, one satellite's links highlighted)
:func:`plot_station_map`           Fig. 2 (ground stations and 40 deg coverage circles)
:func:`plot_rcrb_time`             Figs. 3 and 6 (RCRB over one orbit, anchored/anchorless)
:func:`plot_ground_track`          Fig. 4 upper (ground track of s01001 and the stations)
:func:`plot_rcrb_vs_longitude`     Fig. 4 lower (RCRB of s01001 against its longitude)
:func:`plot_rcrb_boxplots`         Fig. 7 (box plots of six satellites)
=================================  ========================================================

Map panels draw a light land fill and coastlines when the optional package
``global-land-mask`` is installed, and lat/lon gridlines only otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._progress import note
from dyncrb._typing import BoolArray, FloatArray, IntArray
from dyncrb.constants import R_EARTH_MEAN_M
from dyncrb.plotting._geo import break_at_wrap, circle_polygons, draw_land, wrap_lon_deg

_M_PER_KM = 1e3

#: Colours, after the paper: grey for the highlighted satellite, red for the constellation
#: extremes, black (time plots) or red (longitude plot) dashes for the constellation mean.
_C_HIGHLIGHT = "0.45"
_C_EXTREME = "tab:red"
_C_STATION = "tab:blue"
_C_TRACK = "tab:purple"
_C_IN_VIEW = "tab:orange"


def _finite_stats(rcrb_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """Per-epoch mean, min and max over the finite entries of an RCRB table.

    Parameters
    ----------
    rcrb_m : array_like, shape (n_times, n_sats)
        RCRB [m]; inf (singular FIM) and NaN entries are ignored.

    Returns
    -------
    mean_m, min_m, max_m : ndarray, shape (n_times,)
        Statistics of the finite entries [m]; NaN at an epoch with no finite entry.
    n_finite : ndarray of int, shape (n_times,)
        Number of finite entries per epoch.
    """
    x = np.asarray(rcrb_m, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"rcrb_m must have shape (n_times, n_sats), got {x.shape}")
    ok = np.isfinite(x)
    n = ok.sum(axis=1)
    some = n > 0
    total = np.where(ok, x, 0.0).sum(axis=1)
    mean = np.full(x.shape[0], np.nan)
    mean[some] = total[some] / n[some]
    lo = np.where(ok, x, np.inf).min(axis=1, initial=np.inf)
    hi = np.where(ok, x, -np.inf).max(axis=1, initial=-np.inf)
    lo[~some] = np.nan
    hi[~some] = np.nan
    return mean, lo, hi, n


def _finite_or_nan(x: Any) -> FloatArray:
    """Float copy of ``x`` with non-finite entries replaced by NaN (drawn as gaps)."""
    a = np.array(x, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def _set_title(ax: Any, title: str | None, default: str) -> None:
    """Set the axes title: ``default`` when ``title`` is None, and no title when it is ""."""
    if title is None:
        title = default
    if title:
        ax.set_title(title)


def _title_and_legend(ax: Any, title: str | None, default: str, **legend_kw: Any) -> Any:
    """Set the axes title as :func:`_set_title` does and draw the legend; return the legend."""
    _set_title(ax, title, default)
    return ax.legend(framealpha=0.9, **legend_kw)


def _lat_lon_deg(lat_rad: FloatArray, lon_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Latitudes and longitudes [rad] as 1-D arrays of equal shape in degrees (lon not wrapped)."""
    lat = np.degrees(np.asarray(lat_rad, dtype=float))
    lon = np.degrees(np.asarray(lon_rad, dtype=float))
    if lat.shape != lon.shape or lat.ndim != 1:
        raise ValueError(f"lat_rad {lat.shape} and lon_rad {lon.shape} must be equal 1-D shapes")
    return lat, lon


def _setup_lon_axis(ax: Any) -> None:
    """Limits, ticks and label of a longitude x axis in degrees."""
    ax.set_xlim(-180.0, 180.0)
    ax.set_xticks(np.arange(-180.0, 181.0, 60.0))
    ax.set_xlabel("Longitude [deg]")


def _setup_map_axes(ax: Any, *, coastlines: bool) -> dict[str, Any]:
    """Land (optional), limits, ticks, gridlines and labels of a lon/lat map in degrees.

    Returns the start of a map plot's artists dict: ``{"land": [...]}`` when land was drawn,
    else empty.
    """
    land = draw_land(ax) if coastlines else []
    _setup_lon_axis(ax)
    ax.set_ylim(-90.0, 90.0)
    ax.set_yticks(np.arange(-90.0, 91.0, 30.0))
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, color="0.8", linewidth=0.5, linestyle=":")
    ax.set_axisbelow(True)
    ax.set_ylabel("Latitude [deg]")
    return {"land": land} if land else {}


def _plot_wrapped(ax: Any, lon_deg: FloatArray, y: FloatArray, **plot_kw: Any) -> Any:
    """Plot ``y`` against longitude [deg] as one line broken at the +-180 deg meridian."""
    x, y_broken = break_at_wrap(lon_deg, y)
    (line,) = ax.plot(x, y_broken, **plot_kw)
    return line


def _coverage_collection(
    ax: Any,
    lat_deg: FloatArray,
    lon_deg: FloatArray,
    radius_m: float,
    earth_radius_m: float,
) -> Any:
    """Add station coverage circles (one PolyCollection) to a lon/lat map."""
    from matplotlib.collections import PolyCollection

    radius_deg = np.degrees(radius_m / earth_radius_m)
    polys = circle_polygons(lat_deg, lon_deg, float(radius_deg))
    coll = PolyCollection(
        polys,
        facecolors=(0.12, 0.47, 0.71, 0.18),
        edgecolors=(0.12, 0.47, 0.71, 0.8),
        linewidths=0.6,
        zorder=2,
        label=f"coverage ({radius_m / _M_PER_KM:.0f} km radius)",
    )
    ax.add_collection(coll, autolim=False)
    return coll


def _draw_stations(
    ax: Any,
    lat_deg: FloatArray,
    lon_deg: FloatArray,
    coverage_radius_m: float | None,
    earth_radius_m: float,
    label: str,
) -> dict[str, Any]:
    """Ground stations on a lon/lat map (wrapped lon [deg]) as triangles, with their coverage.

    Returns ``{"stations": Line2D}``, with ``"coverage"`` (PolyCollection) first when
    ``coverage_radius_m`` is given and there are stations.
    """
    out: dict[str, Any] = {}
    if coverage_radius_m is not None and lat_deg.size:
        out["coverage"] = _coverage_collection(
            ax, lat_deg, lon_deg, coverage_radius_m, earth_radius_m
        )
    (out["stations"],) = ax.plot(
        lon_deg, lat_deg, linestyle="none", marker="^", markersize=4, color=_C_STATION,
        markeredgecolor="navy", markeredgewidth=0.4, zorder=4, label=label,
    )
    return out


def plot_rcrb_time(
    ax: Any,
    t_s: FloatArray,
    rcrb_m: FloatArray,
    *,
    highlight_m: FloatArray | None = None,
    highlight_label: str = "s01001",
    title: str | None = None,
) -> dict[str, Any]:
    """RCRB of the constellation over time: mean, min-max band and one satellite (Figs. 3, 6).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    t_s : array_like, shape (n_times,)
        Epochs [s] (shown in seconds, as in the paper).
    rcrb_m : array_like, shape (n_times, n_sats)
        RCRB of every satellite [m]. Non-finite entries (inf for a singular FIM) are excluded
        from the per-epoch mean, minimum and maximum; an epoch with no finite entry is a gap.
    highlight_m : array_like, shape (n_times,), optional
        RCRB of one satellite [m], drawn in grey; non-finite values are gaps.
    highlight_label : str
        Legend label of the highlighted satellite.
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        ``"mean"``, ``"min"``, ``"max"`` (Line2D), ``"band"`` (PolyCollection), ``"legend"``,
        and ``"highlight"`` (Line2D) when ``highlight_m`` is given.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(rcrb_m, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise ValueError(f"rcrb_m shape {x.shape} does not match t_s shape {t.shape}")
    mean, lo, hi, _ = _finite_stats(x)
    out: dict[str, Any] = {}
    out["band"] = ax.fill_between(
        t, lo, hi, color=_C_EXTREME, alpha=0.15, linewidth=0, label="_constellation range"
    )
    (out["max"],) = ax.plot(
        t, hi, color=_C_EXTREME, linewidth=1.0, label="constellation min / max"
    )
    (out["min"],) = ax.plot(t, lo, color=_C_EXTREME, linewidth=1.0, label="_constellation min")
    if highlight_m is not None:
        h = _finite_or_nan(highlight_m)
        if h.shape != t.shape:
            raise ValueError(f"highlight_m shape {h.shape} does not match t_s shape {t.shape}")
        (out["highlight"],) = ax.plot(
            t, h, color=_C_HIGHLIGHT, linewidth=1.2, label=highlight_label
        )
    (out["mean"],) = ax.plot(
        t, mean, color="black", linestyle="--", linewidth=1.5, label="constellation mean"
    )
    if t.size > 1:
        ax.set_xlim(t[0], t[-1])
    drawn = hi if highlight_m is None else np.concatenate([hi, _finite_or_nan(highlight_m)])
    top = float(drawn[np.isfinite(drawn)].max(initial=0.0))
    if top > 0.0:
        ax.set_ylim(0.0, 1.25 * top)  # headroom for the legend
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("RCRB [m]")
    ax.grid(True, color="0.85", linewidth=0.5)
    out["legend"] = _title_and_legend(ax, title, "Instantaneous RCRB of the constellation",
                                      loc="upper center", ncol=3, fontsize="small")
    return out


def plot_rcrb_boxplots(ax: Any, data: Mapping[str, FloatArray], *,
                       title: str | None = None) -> dict[str, Any]:
    """Box plots of the RCRB of a few satellites over the orbit (Fig. 7).

    Boxes span the inter-quartile range, the median is a thick orange line and the whiskers
    reach the minimum and maximum (``whis=(0, 100)``), as in the paper.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    data : mapping of str to array_like, each shape (n,)
        Satellite label -> RCRB samples [m]; non-finite samples are dropped.
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        The dict of :meth:`matplotlib.axes.Axes.boxplot` (``"boxes"``, ``"medians"``,
        ``"whiskers"``, ``"caps"``, ...).
    """
    labels = list(data)
    samples = [np.asarray(data[k], dtype=float).ravel() for k in labels]
    samples = [s[np.isfinite(s)] for s in samples]
    positions = np.arange(1, len(labels) + 1)
    out = ax.boxplot(
        samples,
        positions=positions,
        whis=(0.0, 100.0),
        widths=0.5,
        patch_artist=True,
        boxprops={"facecolor": "#dce6f2", "edgecolor": "0.2"},
        medianprops={"color": "tab:orange", "linewidth": 2.0},
        whiskerprops={"color": "0.2"},
        capprops={"color": "0.2"},
        showfliers=False,
    )
    ax.set_xticks(positions)
    ax.set_xticklabels(labels)
    ax.set_xlabel("Satellite")
    ax.set_ylabel("RCRB [m]")
    ax.grid(True, axis="y", color="0.85", linewidth=0.5)
    _set_title(ax, title, "RCRB over one orbit (whiskers: min/max)")
    return out


def plot_ground_track(
    ax: Any,
    lat_rad: FloatArray,
    lon_rad: FloatArray,
    *,
    station_lat_rad: FloatArray | None = None,
    station_lon_rad: FloatArray | None = None,
    coverage_radius_m: float | None = None,
    label: str = "s01001",
    highlight_mask: BoolArray | None = None,
    highlight_label: str = "in view of a ground station",
    earth_radius_m: float = R_EARTH_MEAN_M,
    coastlines: bool = True,
    title: str | None = None,
) -> dict[str, Any]:
    """Ground track of one satellite on a lon/lat map, with ground stations (Fig. 4 upper).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    lat_rad, lon_rad : array_like, shape (n_times,)
        Sub-satellite latitude and Earth-fixed longitude [rad]. The track is broken where it
        crosses the +-180 deg meridian.
    station_lat_rad, station_lon_rad : array_like, shape (n_gs,), optional
        Ground station latitudes and longitudes [rad], drawn as triangles.
    coverage_radius_m : float, optional
        Ground radius of each station's coverage circle [m] (arc length on a sphere of radius
        ``earth_radius_m``); drawn as small circles when given with the stations.
    label : str
        Legend label of the track.
    highlight_mask : array_like of bool, shape (n_times,), optional
        Epochs drawn in another colour (e.g. a ground station in view).
    highlight_label : str
        Legend label of the highlighted epochs.
    earth_radius_m : float
        Sphere radius converting ``coverage_radius_m`` to a central angle [m].
    coastlines : bool
        Draw land and coastlines when the optional ``global-land-mask`` data is installed.
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        ``"track"`` (Line2D), ``"start"`` (Line2D marker at the first epoch), ``"legend"``, and
        when applicable ``"highlight"`` (Line2D), ``"stations"`` (Line2D), ``"coverage"``
        (PolyCollection), ``"land"`` (list of artists).
    """
    lat, lon = _lat_lon_deg(lat_rad, lon_rad)
    out = _setup_map_axes(ax, coastlines=coastlines)
    if station_lat_rad is not None and station_lon_rad is not None:
        s_lat = np.degrees(np.asarray(station_lat_rad, dtype=float))
        s_lon = wrap_lon_deg(np.degrees(np.asarray(station_lon_rad, dtype=float)))
        out.update(_draw_stations(ax, s_lat, s_lon, coverage_radius_m, earth_radius_m,
                                  "ground station"))
    out["track"] = _plot_wrapped(ax, lon, lat, color=_C_TRACK, linewidth=1.2, zorder=3,
                                 label=label)
    if highlight_mask is not None:
        mask = np.asarray(highlight_mask, dtype=bool)
        if mask.shape != lat.shape:
            raise ValueError(f"highlight_mask shape {mask.shape} does not match {lat.shape}")
        out["highlight"] = _plot_wrapped(
            ax, lon, np.where(mask, lat, np.nan), color=_C_IN_VIEW, linewidth=2.5, marker="o",
            markersize=2.5, zorder=3.5, label=highlight_label,
        )
    if lat.size:
        (out["start"],) = ax.plot(
            wrap_lon_deg(lon[:1]), lat[:1], linestyle="none", marker="o", markersize=6,
            markerfacecolor="white", markeredgecolor=_C_TRACK, zorder=5, label="t = 0",
        )
    out["legend"] = _title_and_legend(ax, title, f"Ground track of {label}", loc="lower left",
                                      fontsize="x-small")
    return out


def plot_rcrb_vs_longitude(
    ax: Any,
    lon_rad: FloatArray,
    rcrb_m: FloatArray,
    *,
    mean_m: FloatArray | None = None,
    min_m: FloatArray | None = None,
    max_m: FloatArray | None = None,
    label: str = "s01001",
    title: str | None = None,
) -> dict[str, Any]:
    """RCRB of one satellite against its longitude, with the constellation statistics (Fig. 4).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    lon_rad : array_like, shape (n_times,)
        Earth-fixed longitude of the satellite's sub-satellite point [rad]; lines are broken
        where it crosses +-180 deg.
    rcrb_m : array_like, shape (n_times,)
        RCRB of the satellite [m]; non-finite values are gaps.
    mean_m : array_like, shape (n_times,), optional
        Constellation mean RCRB at the same epochs [m] (dashed red).
    min_m, max_m : array_like, shape (n_times,), optional
        Constellation minimum and maximum at the same epochs [m]; the band between them is
        shaded red when both are given.
    label : str
        Legend label of the satellite.
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        ``"rcrb"`` (Line2D), ``"legend"``, and when given ``"mean"`` (Line2D) and ``"band"``
        (PolyCollection).
    """
    lon = np.degrees(np.asarray(lon_rad, dtype=float))
    r = _finite_or_nan(rcrb_m)
    if r.shape != lon.shape or r.ndim != 1:
        raise ValueError(f"rcrb_m {r.shape} and lon_rad {lon.shape} must be equal 1-D shapes")

    def _series(v: FloatArray | None, name: str) -> FloatArray | None:
        if v is None:
            return None
        a = _finite_or_nan(v)
        if a.shape != lon.shape:
            raise ValueError(f"{name} shape {a.shape} does not match lon_rad {lon.shape}")
        return a

    mean, lo, hi = _series(mean_m, "mean_m"), _series(min_m, "min_m"), _series(max_m, "max_m")
    out: dict[str, Any] = {}
    if lo is not None and hi is not None:
        xb, lob, hib = break_at_wrap(lon, lo, hi)
        out["band"] = ax.fill_between(
            xb, lob, hib, color=_C_EXTREME, alpha=0.18, linewidth=0,
            label="constellation min–max",
        )
    if mean is not None:
        out["mean"] = _plot_wrapped(
            ax, lon, mean, color=_C_EXTREME, linestyle="--", linewidth=1.3,
            label="constellation mean",
        )
    out["rcrb"] = _plot_wrapped(ax, lon, r, color=_C_HIGHLIGHT, linewidth=1.2, label=label)
    _setup_lon_axis(ax)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("RCRB [m]")
    ax.grid(True, color="0.85", linewidth=0.5)
    out["legend"] = _title_and_legend(ax, title, f"RCRB of {label} against longitude",
                                      loc="upper right", fontsize="small")
    return out


def plot_station_map(
    ax: Any,
    lat_rad: FloatArray,
    lon_rad: FloatArray,
    *,
    coverage_radius_m: float | None = None,
    names: Sequence[str] | None = None,
    earth_radius_m: float = R_EARTH_MEAN_M,
    coastlines: bool = True,
    title: str | None = None,
) -> dict[str, Any]:
    """Map of the ground stations and their coverage circles (Fig. 2).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    lat_rad, lon_rad : array_like, shape (n_gs,)
        Station latitudes and longitudes [rad].
    coverage_radius_m : float, optional
        Ground radius of each coverage circle [m] (arc length on a sphere of radius
        ``earth_radius_m``), e.g. the 40 deg elevation mask radius.
    names : sequence of str, shape (n_gs,), optional
        Station names, written next to the markers in a small font.
    earth_radius_m : float
        Sphere radius converting ``coverage_radius_m`` to a central angle [m].
    coastlines : bool
        Draw land and coastlines when the optional ``global-land-mask`` data is installed.
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        ``"stations"`` (Line2D), ``"legend"``, and when applicable ``"coverage"``
        (PolyCollection), ``"names"`` (list of Text), ``"land"`` (list of artists).
    """
    lat, lon = _lat_lon_deg(lat_rad, lon_rad)
    lon = wrap_lon_deg(lon)
    out = _setup_map_axes(ax, coastlines=coastlines)
    out.update(_draw_stations(ax, lat, lon, coverage_radius_m, earth_radius_m,
                              f"ground station ({lat.size})"))
    if names is not None:
        if len(names) != lat.size:
            raise ValueError(f"{len(names)} names for {lat.size} stations")
        out["names"] = [
            ax.annotate(
                str(n), (x, y), xytext=(2, 2), textcoords="offset points", fontsize=4,
                color="0.2", zorder=5, annotation_clip=True,
            )
            for n, x, y in zip(names, lon, lat, strict=True)
        ]
    out["legend"] = _title_and_legend(ax, title, "Ground stations and coverage",
                                      loc="lower left", fontsize="x-small")
    return out


def plot_network_3d(
    ax: Any,
    r_m: FloatArray,
    links: IntArray,
    *,
    highlight: int | None = None,
    earth_radius_m: float | None = R_EARTH_MEAN_M,
    title: str | None = None,
) -> dict[str, Any]:
    """3-D view of the satellites and their inter-satellite links (Fig. 1).

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
        3-D axes to draw on (``fig.add_subplot(projection="3d")``).
    r_m : array_like, shape (n_sats, 3)
        Satellite positions [m] (shown in km).
    links : array_like of int, shape (n_links, 2)
        Index pairs into ``r_m``, drawn as one :class:`Line3DCollection`.
    highlight : int, optional
        Index of one satellite, drawn in red with its links in red.
    earth_radius_m : float or None
        Radius of the Earth wireframe sphere [m]; None draws no sphere and fits the limits to
        the satellites only (for a close-up of a few satellites).
    title : str, optional
        Axes title; a default is used when None, and no title when "".

    Returns
    -------
    dict
        ``"satellites"`` (Path3DCollection), ``"links"`` (Line3DCollection, when there are
        links), and when applicable ``"earth"`` (Line3DCollection), ``"highlight"``
        (Path3DCollection) and ``"highlight_links"`` (Line3DCollection).
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    r = np.asarray(r_m, dtype=float) / _M_PER_KM
    if r.ndim != 2 or r.shape[1] != 3:
        raise ValueError(f"r_m must have shape (n_sats, 3), got {r.shape}")
    lk = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    if lk.size and (lk.min() < 0 or lk.max() >= r.shape[0]):
        raise ValueError("links index outside r_m")
    out: dict[str, Any] = {}

    if earth_radius_m is not None:
        re_km = earth_radius_m / _M_PER_KM
        u = np.linspace(0.0, 2.0 * np.pi, 37)
        v = np.linspace(-np.pi / 2, np.pi / 2, 19)
        xs = re_km * np.outer(np.cos(v), np.cos(u))
        ys = re_km * np.outer(np.cos(v), np.sin(u))
        zs = re_km * np.outer(np.sin(v), np.ones_like(u))
        out["earth"] = ax.plot_wireframe(
            xs, ys, zs, rstride=1, cstride=1, color="0.6", linewidth=0.3, alpha=0.7
        )

    is_hl = np.zeros(lk.shape[0], dtype=bool)
    if highlight is not None:
        if not 0 <= highlight < r.shape[0]:
            raise ValueError(f"highlight index {highlight} outside 0..{r.shape[0] - 1}")
        is_hl = (lk == highlight).any(axis=1)
    segs = r[lk]  # (n_links, 2, 3)
    if np.any(~is_hl):
        lc = Line3DCollection(
            segs[~is_hl], colors=[(0.2, 0.45, 0.8, 0.55)], linewidths=0.4, label="link"
        )
        ax.add_collection3d(lc)
        out["links"] = lc
    out["satellites"] = ax.scatter(
        r[:, 0], r[:, 1], r[:, 2], s=1.5, color="0.15", depthshade=False, label="satellite"
    )
    if highlight is not None:
        if np.any(is_hl):
            hl = Line3DCollection(
                segs[is_hl], colors=[_C_EXTREME], linewidths=2.0, label="links of highlight"
            )
            ax.add_collection3d(hl)
            out["highlight_links"] = hl
        p = r[highlight]
        out["highlight"] = ax.scatter(
            [p[0]], [p[1]], [p[2]], s=40, color=_C_EXTREME, edgecolor="black",
            depthshade=False, label="highlighted satellite",
        )

    if earth_radius_m is not None:
        half = max(earth_radius_m / _M_PER_KM, float(np.abs(r).max(initial=0.0)))
        centre = np.zeros(3)
    elif r.size:
        lo, hi = r.min(axis=0), r.max(axis=0)
        centre = (lo + hi) / 2
        half = max(float((hi - lo).max()) / 2 * 1.05, 1.0)
    else:
        centre, half = np.zeros(3), 1.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [km]")
    ax.set_ylabel("y [km]")
    ax.set_zlabel("z [km]")
    ax.tick_params(labelsize="x-small")
    _set_title(ax, title, f"{r.shape[0]} satellites, {lk.shape[0]} links")
    return out


def _neighbourhood(links: IntArray, centre: int, hops: int) -> IntArray:
    """Sorted indices of the nodes within ``hops`` links of ``centre`` (centre included)."""
    lk = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    nodes = np.array([centre], dtype=np.int64)
    for _ in range(hops):
        touch = np.isin(lk, nodes).any(axis=1)
        nodes = np.union1d(nodes, lk[touch].ravel())
    return nodes


def render_paper_figures(result: Any, out_dir: str | Path, *, dpi: int = 120,
                         progress: bool = False) -> list[Path]:
    """Render the paper's figures of one result as PNG files.

    Parameters
    ----------
    result : object
        Duck-typed result with the attributes (SI units, numpy arrays unless stated):
        ``t_s`` (n_times,) [s]; ``sat_ids`` tuple of str (n_sats,); ``r_m``
        (n_times, n_sats, 3) [m]; ``links`` (n_links, 2) int; ``rcrb_anchorless_m`` and
        ``rcrb_anchored_m`` (n_times, n_sats) [m], may contain inf; ``subsat_lat_rad`` and
        ``subsat_lon_rad`` (n_times, n_sats) [rad]; ``gs_visible_count`` (n_times, n_sats) int;
        ``station_lat_rad`` and ``station_lon_rad`` (n_gs,) [rad]; ``station_names`` tuple of
        str; ``gs_coverage_radius_m`` float [m]; ``highlight_id`` str (must be in
        ``sat_ids``); ``box_ids`` tuple of str (ids not in ``sat_ids`` are left out).
    out_dir : str or Path
        Output folder, created if missing.
    dpi : int
        Resolution of the PNG files.
    progress : bool
        Print one line per figure to stderr (``[k/6] fig... .png 1.23 s``).

    Returns
    -------
    list of Path
        ``fig1_network_3d.png``, ``fig2_station_map.png``, ``fig3_rcrb_anchored.png``,
        ``fig4_ground_track.png``, ``fig6_rcrb_anchorless.png``, ``fig7_boxplots.png`` in
        ``out_dir``, in that order.
    """
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ids = list(result.sat_ids)
    hid = str(result.highlight_id)
    if hid not in ids:
        raise ValueError(f"highlight_id {hid!r} not among sat_ids")
    h = ids.index(hid)
    t = np.asarray(result.t_s, dtype=float)
    rcrb_anch = np.asarray(result.rcrb_anchored_m, dtype=float)
    rcrb_free = np.asarray(result.rcrb_anchorless_m, dtype=float)
    st_lat = np.asarray(result.station_lat_rad, dtype=float)
    st_lon = np.asarray(result.station_lon_rad, dtype=float)
    cov = float(result.gs_coverage_radius_m)
    n_gs = st_lat.size
    paths: list[Path] = []
    clock = [time.perf_counter()]

    def _save(fig: Any, name: str) -> None:
        path = out / name
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
        paths.append(path)
        now = time.perf_counter()
        note(f"  [{len(paths)}/6] {name} {now - clock[0]:.2f} s", enabled=progress)
        clock[0] = now

    # Fig. 1: network at t = 0, full view and close-up of the highlighted satellite.
    r0 = np.asarray(result.r_m, dtype=float)[0]
    links = np.asarray(result.links, dtype=np.int64).reshape(-1, 2)
    fig = Figure(figsize=(12.0, 6.0))
    ax_a = fig.add_subplot(1, 2, 1, projection="3d")
    plot_network_3d(ax_a, r0, links, highlight=h,
                    title=f"(a) Full network at t = {t[0]:.0f} s ({len(ids)} satellites)")
    p = r0[h]
    elev_h = float(np.degrees(np.arctan2(p[2], np.hypot(p[0], p[1]))))
    azim_h = float(np.degrees(np.arctan2(p[1], p[0])))
    ax_a.view_init(elev=elev_h + 15.0, azim=azim_h + 25.0)  # highlight faces the viewer
    ax_b = fig.add_subplot(1, 2, 2, projection="3d")
    sub = _neighbourhood(links, h, hops=2)
    keep = np.isin(links, sub).all(axis=1)
    remap = np.full(len(ids), -1, dtype=np.int64)
    remap[sub] = np.arange(sub.size)
    plot_network_3d(ax_b, r0[sub], remap[links[keep]], highlight=int(remap[h]),
                    earth_radius_m=None,
                    title=f"(b) Links of {hid} (red) and its 2-hop neighbourhood")
    ax_b.view_init(elev=elev_h + 20.0, azim=azim_h + 20.0)  # from outside, slightly oblique
    _save(fig, "fig1_network_3d.png")

    # Fig. 2: station map.
    fig = Figure(figsize=(11.0, 6.0))
    plot_station_map(fig.add_subplot(), st_lat, st_lon, coverage_radius_m=cov,
                     title=f"{n_gs} ground stations and their coverage areas")
    _save(fig, "fig2_station_map.png")

    # Fig. 3: anchored RCRB over time.
    fig = Figure(figsize=(10.0, 5.0))
    plot_rcrb_time(fig.add_subplot(), t, rcrb_anch, highlight_m=rcrb_anch[:, h],
                   highlight_label=hid,
                   title=f"RCRB with {n_gs} ground stations (anchored)")
    _save(fig, "fig3_rcrb_anchored.png")

    # Fig. 4: ground track and RCRB against longitude.
    lat_h = np.asarray(result.subsat_lat_rad, dtype=float)[:, h]
    lon_h = np.asarray(result.subsat_lon_rad, dtype=float)[:, h]
    in_view = np.asarray(result.gs_visible_count)[:, h] > 0
    mean, lo, hi, _ = _finite_stats(rcrb_anch)
    fig = Figure(figsize=(11.0, 10.0))
    ax_top, ax_bottom = fig.subplots(2, 1, height_ratios=(1.15, 1.0))
    plot_ground_track(ax_top, lat_h, lon_h, station_lat_rad=st_lat, station_lon_rad=st_lon,
                      coverage_radius_m=cov, label=hid, highlight_mask=in_view)
    plot_rcrb_vs_longitude(ax_bottom, lon_h, rcrb_anch[:, h], mean_m=mean, min_m=lo,
                           max_m=hi, label=hid,
                           title=f"Anchored RCRB of {hid} against its longitude")
    _save(fig, "fig4_ground_track.png")

    # Fig. 6: anchorless RCRB over time.
    fig = Figure(figsize=(10.0, 5.0))
    plot_rcrb_time(fig.add_subplot(), t, rcrb_free, highlight_m=rcrb_free[:, h],
                   highlight_label=hid, title="RCRB without ground stations (anchorless)")
    _save(fig, "fig6_rcrb_anchorless.png")

    # Fig. 7: box plots, anchored and anchorless.
    box = {b: ids.index(b) for b in result.box_ids if b in ids}  # ids absent are skipped
    fig = Figure(figsize=(9.0, 9.0))
    ax_top, ax_bottom = fig.subplots(2, 1, sharey=True)
    plot_rcrb_boxplots(ax_top, {b: rcrb_anch[:, i] for b, i in box.items()},
                       title=f"(a) Anchored ({n_gs} ground stations)")
    plot_rcrb_boxplots(ax_bottom, {b: rcrb_free[:, i] for b, i in box.items()},
                       title="(b) Anchorless (relative navigation)")
    fig.subplots_adjust(hspace=0.35)
    _save(fig, "fig7_boxplots.png")
    return paths


__all__ = [
    "plot_ground_track",
    "plot_network_3d",
    "plot_rcrb_boxplots",
    "plot_rcrb_time",
    "plot_rcrb_vs_longitude",
    "plot_station_map",
    "render_paper_figures",
]

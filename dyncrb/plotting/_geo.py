"""Geometry helpers for longitude/latitude maps (private to :mod:`dyncrb.plotting`).

All functions here work in **degrees**: they are display-side helpers, called by the plotting
functions after the conversion from the SI (radian) inputs.

* :func:`wrap_lon_deg` and :func:`break_at_wrap` cut a longitude series where it jumps across
  the +-180 deg meridian, so that a line plot draws no horizontal stroke across the map.
* :func:`small_circle_deg` and :func:`circle_polygons` build spherical small circles (ground
  station coverage areas) as lon/lat polygons, with copies shifted by +-360 deg where a circle
  straddles the map edge and closed over the pole where a circle contains one.
* :func:`land_grid` and :func:`draw_land` draw a light land fill and coastline when the optional
  PyPI package ``global-land-mask`` (MIT, ~1.8 MB wheel, data shipped inside the wheel) is
  installed; without it they draw nothing.
"""

from __future__ import annotations

import functools
import importlib.util
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._typing import BoolArray, FloatArray

_LAND_PACKAGE = "global_land_mask"
_LAND_FILE = "globe_combined_mask_compressed.npz"


def wrap_lon_deg(lon_deg: FloatArray) -> FloatArray:
    """Wrap longitudes into [-180, 180) deg.

    Parameters
    ----------
    lon_deg : array_like, shape (n,)
        Longitudes [deg], any range.

    Returns
    -------
    ndarray, shape (n,)
        The same longitudes in [-180, 180) [deg].
    """
    lon = np.asarray(lon_deg, dtype=float)
    return (lon + 180.0) % 360.0 - 180.0


def break_at_wrap(
    lon_deg: FloatArray, *ys: FloatArray
) -> tuple[FloatArray, ...]:
    """Cut a longitude series at the +-180 deg meridian for line plotting.

    Wherever two consecutive longitudes differ by more than 180 deg, the series is taken to have
    crossed the map edge: a point on the edge (``+-180``) is interpolated on each side, with a
    NaN between them, so that matplotlib draws the track up to the edge and resumes on the other
    side without a horizontal stroke across the map.

    Parameters
    ----------
    lon_deg : array_like, shape (n,)
        Longitudes [deg]; wrapped into [-180, 180) first.
    *ys : array_like, shape (n,)
        Companion series (latitude, RCRB, ...) interpolated linearly at the edge crossings.

    Returns
    -------
    tuple of ndarray
        ``(lon, *ys)``, each of shape ``(n + 3 * n_crossings,)``, float, with NaN separators.
    """
    lon = wrap_lon_deg(lon_deg)
    cols = [np.asarray(y, dtype=float) for y in ys]
    for y in cols:
        if y.shape != lon.shape:
            raise ValueError(f"series of shape {y.shape} does not match longitude {lon.shape}")
    if lon.size < 2:
        return (lon, *cols)
    d = np.diff(lon)
    jumps = np.flatnonzero(np.abs(d) > 180.0)
    if jumps.size == 0:
        return (lon, *cols)
    x_parts: list[FloatArray] = []
    y_parts: list[list[FloatArray]] = [[] for _ in cols]
    start = 0
    for j in jumps:
        x0 = lon[j]
        x1u = lon[j + 1] - 360.0 * np.sign(d[j])  # next point, unwrapped next to x0
        edge = 180.0 if x1u > x0 else -180.0
        f = (edge - x0) / (x1u - x0)
        x_parts.append(np.concatenate([lon[start : j + 1], [edge, np.nan, -edge]]))
        for y, parts in zip(cols, y_parts, strict=True):
            y_edge = y[j] + f * (y[j + 1] - y[j])
            parts.append(np.concatenate([y[start : j + 1], [y_edge, np.nan, y_edge]]))
        start = j + 1
    x_parts.append(lon[start:])
    for y, parts in zip(cols, y_parts, strict=True):
        parts.append(y[start:])
    return (np.concatenate(x_parts), *(np.concatenate(p) for p in y_parts))


def small_circle_deg(
    lat0_deg: float, lon0_deg: float, radius_deg: float, n: int = 121
) -> tuple[FloatArray, FloatArray]:
    """Vertices of a spherical small circle, as a continuous (unwrapped) lon/lat ring.

    Parameters
    ----------
    lat0_deg, lon0_deg : float
        Centre [deg].
    radius_deg : float
        Angular radius (central angle) [deg], in (0, 180).
    n : int
        Number of vertices.

    Returns
    -------
    lat_deg, lon_deg : ndarray, shape (n,) or (n + 2,)
        Ring vertices [deg]. Longitudes are unwrapped (continuous, may leave [-180, 180]). If the
        circle contains a pole, the ring is closed along that pole (two extra vertices at
        latitude +-90 deg), so that it fills the polar cap correctly on a lon/lat map.
    """
    phi1 = np.radians(lat0_deg)
    lam1 = np.radians(lon0_deg)
    delta = np.radians(radius_deg)
    theta = np.linspace(0.0, 2.0 * np.pi, n)
    sin_phi2 = np.sin(phi1) * np.cos(delta) + np.cos(phi1) * np.sin(delta) * np.cos(theta)
    phi2 = np.arcsin(np.clip(sin_phi2, -1.0, 1.0))
    lam2 = lam1 + np.arctan2(
        np.sin(theta) * np.sin(delta) * np.cos(phi1),
        np.cos(delta) - np.sin(phi1) * sin_phi2,
    )
    lat = np.degrees(phi2)
    lon = np.degrees(np.unwrap(lam2))
    if abs(lon[-1] - lon[0]) > 180.0:  # ring winds once around the pole
        pole = 90.0 if lat0_deg >= 0.0 else -90.0
        lat = np.concatenate([lat, [pole, pole]])
        lon = np.concatenate([lon, [lon[-1], lon[0]]])
    return lat, lon


def circle_polygons(
    lat0_deg: FloatArray, lon0_deg: FloatArray, radius_deg: float, n: int = 121
) -> list[FloatArray]:
    """Small circles as lon/lat polygons for a :class:`~matplotlib.collections.PolyCollection`.

    Each circle is returned once, plus copies shifted by +-360 deg where it extends past the
    +-180 deg map edge, so that an axes clipped to [-180, 180] shows both halves.

    Parameters
    ----------
    lat0_deg, lon0_deg : array_like, shape (m,)
        Circle centres [deg].
    radius_deg : float
        Angular radius [deg].
    n : int
        Vertices per circle.

    Returns
    -------
    list of ndarray, each shape (k, 2)
        Polygons as ``(lon, lat)`` vertex arrays [deg].
    """
    polys: list[FloatArray] = []
    for la, lo in zip(np.atleast_1d(lat0_deg), np.atleast_1d(lon0_deg), strict=True):
        lat, lon = small_circle_deg(float(la), float(wrap_lon_deg(lo)), radius_deg, n)
        for shift in (-360.0, 0.0, 360.0):
            x = lon + shift
            if x.min() < 180.0 and x.max() > -180.0:
                polys.append(np.column_stack([x, lat]))
    return polys


def _land_file() -> Path | None:
    """Path of the land mask shipped by ``global-land-mask``, without importing that package.

    Importing ``global_land_mask`` decompresses its full 1 km mask (about 1 GB of memory and a
    few seconds); only the location of its data file is looked up here.
    """
    try:
        spec = importlib.util.find_spec(_LAND_PACKAGE)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for location in spec.submodule_search_locations:
        path = Path(location) / _LAND_FILE
        if path.is_file():
            return path
    return None


@functools.lru_cache(maxsize=4)
def land_grid(step: int = 30) -> tuple[FloatArray, FloatArray, BoolArray] | None:
    """A coarse global land mask, or None when no land data is installed.

    The 1/120 deg mask of ``global-land-mask`` is streamed row by row out of its compressed
    file and subsampled every ``step`` samples (``step=30`` gives 0.25 deg, ~30 MB of peak
    memory, well under a second). The result is cached.

    Parameters
    ----------
    step : int
        Subsampling factor of the 1/120 deg source grid.

    Returns
    -------
    (lat_deg, lon_deg, land) or None
        ``lat_deg`` shape (n_lat,) descending from 90 deg; ``lon_deg`` shape (n_lon,) from -180
        to 180 deg inclusive (the first column repeated at +180 to close the map); ``land``
        bool, shape (n_lat, n_lon), True on land (lakes count as land).
    """
    path = _land_file()
    if path is None:
        return None
    try:
        with zipfile.ZipFile(path) as zf, zf.open("mask.npy") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            if fortran or len(shape) != 2 or dtype.itemsize != 1:
                return None
            n_rows, n_cols = shape
            rows = []
            for i in range(0, n_rows, step):
                block = fh.read(n_cols * min(step, n_rows - i))
                if len(block) < n_cols:
                    return None
                rows.append(np.frombuffer(block, dtype=np.uint8, count=n_cols)[::step])
        with np.load(path) as npz:
            lat = np.asarray(npz["lat"], dtype=float)[::step]
            lon = np.asarray(npz["lon"], dtype=float)[::step]
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None
    ocean = np.array(rows, dtype=bool)
    if ocean.shape != (lat.size, lon.size):
        return None
    land = ~ocean
    land = np.concatenate([land, land[:, :1]], axis=1)
    lon = np.concatenate([lon, [lon[0] + 360.0]])
    return lat, lon, land


def draw_land(ax: Any, *, zorder: float = 0.0) -> list[Any]:
    """Draw a light land fill and coastlines on a lon/lat (deg) axes, if land data is installed.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose x is longitude [deg] and y latitude [deg].
    zorder : float
        Drawing order of the fill (coastlines go just above it).

    Returns
    -------
    list of Artist
        ``[image, contour_set]``, or an empty list when ``global-land-mask`` is not installed.
    """
    grid = land_grid()
    if grid is None:
        return []
    from matplotlib.colors import ListedColormap

    lat, lon, land = grid
    dlon = lon[1] - lon[0]
    dlat = abs(lat[1] - lat[0])
    fill = np.ma.masked_where(~land, np.ones(land.shape))
    image = ax.imshow(
        fill,
        extent=(lon[0] - dlon / 2, lon[-1] + dlon / 2, lat[-1] - dlat / 2, lat[0] + dlat / 2),
        origin="upper",
        cmap=ListedColormap(["#e9e6dc"]),
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
        aspect="auto",
        zorder=zorder,
    )
    coast = ax.contour(
        lon, lat, land.astype(float), levels=[0.5], colors="0.45", linewidths=0.4,
        zorder=zorder + 0.1,
    )
    return [image, coast]


__all__ = [
    "break_at_wrap",
    "circle_polygons",
    "draw_land",
    "land_grid",
    "small_circle_deg",
    "wrap_lon_deg",
]

"""Writing trajectories (the paper's published data set) to CSV, NPZ or NetCDF.

Columns / variables: ``time_s, sat_id, x_km, y_km, z_km, vx_km_s, vy_km_s, vz_km_s`` in the
propagation frame (see :mod:`dyncrb.propagation.frames`), then the osculating elements
``a_km, e, inc_deg, raan_deg, argp_deg, nu_deg, u_deg``.  A CSV starts with ``#`` comment
lines (writer and version, scenario, epoch, frame, model, units; :func:`csv_preamble`) before
its column header: read it with ``comment="#"`` (pandas) or skip them.  Catalogue satellites also carry
their names (a ``name`` column after ``sat_id`` in CSV, a ``name`` array or variable otherwise).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dyncrb._validation import ParameterError
from dyncrb.constants import GM_EARTH_M3_S2
from dyncrb.propagation.elements import rv_to_elements
from dyncrb.propagation.trajectory import Trajectory

STATE_COLUMNS = ("x_km", "y_km", "z_km", "vx_km_s", "vy_km_s", "vz_km_s")
ELEMENT_COLUMNS = ("a_km", "e", "inc_deg", "raan_deg", "argp_deg", "nu_deg", "u_deg")
FORMATS = (".csv", ".npz", ".nc")


def trajectory_table(traj: Trajectory, *, gm_m3_s2: float = GM_EARTH_M3_S2) -> np.ndarray:
    """States and elements in output units, shape (n_times, n_sats, 13)."""
    r, v = traj.r_m, traj.v_m_s
    out = np.empty((*r.shape[:-1], 13))
    # blocks of epochs of about 2^16 states: the element formulas' two dozen temporaries
    # stay small (about 200 MB less peak memory for one orbit of 1584 satellites)
    step = max(1, (1 << 16) // max(1, r.shape[1]))
    for k in range(0, r.shape[0], step):
        blk = slice(k, k + step)
        o = out[blk]
        el = rv_to_elements(r[blk], v[blk], gm_m3_s2)
        np.divide(r[blk], 1e3, out=o[..., 0:3])
        np.divide(v[blk], 1e3, out=o[..., 3:6])
        np.divide(el["a_m"], 1e3, out=o[..., 6])
        o[..., 7] = el["e"]
        for col, key in enumerate(("inc_rad", "raan_rad", "argp_rad", "nu_rad", "u_rad"),
                                  start=8):
            np.degrees(el[key], out=o[..., col])
    return out


def write_trajectory(
    path: str | Path, traj: Trajectory, sat_ids: Sequence[str], *, attrs: dict | None = None,
    progress: bool = False, names: Sequence[str] | None = None,
) -> Path:
    """Write a trajectory to ``path``; the suffix picks the format (.csv, .npz or .nc).

    The file is written to ``path.partial`` and renamed when complete, so an interrupted run
    never leaves a truncated file under the final name.

    Parameters
    ----------
    path : str or Path
    traj : Trajectory
        States [m, m/s]; written in km and km/s.
    sat_ids : sequence of str
        One id per satellite (``s01001`` for Walker shells, the catalogue number for a
        catalogue satellite).
    attrs : dict, optional
        File attributes (scenario, epoch, frame, model ...).
    progress : bool
        Show a progress bar while writing CSV.
    names : sequence of str, optional
        Satellite names (catalogue sources), written beside the ids.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError(
            f"output suffix {path.suffix!r} is not one of {', '.join(FORMATS)}"
        )
    if len(sat_ids) != traj.n_sats:
        raise ParameterError(f"sat_ids has {len(sat_ids)} ids for {traj.n_sats} satellites")
    if names is not None and len(names) != traj.n_sats:
        raise ParameterError(f"names has {len(names)} entries for {traj.n_sats} satellites")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    table = trajectory_table(traj)
    cols = STATE_COLUMNS + ELEMENT_COLUMNS
    ids = np.asarray(sat_ids)
    if suffix == ".npz":
        extra = {} if names is None else {"name": np.asarray(names)}
        with tmp.open("wb") as fh:
            # uncompressed: zlib took 3.5 s of a 6 s run for one orbit of 1584 satellites
            np.savez(fh, t_s=traj.t_s, sat_id=ids, columns=np.asarray(cols),
                                data=table, **extra,
                                **{k: str(v) for k, v in (attrs or {}).items()})
    elif suffix == ".nc":
        _write_netcdf(tmp, traj, ids, table, cols, attrs=attrs, names=names)
    else:
        _write_csv(tmp, traj, ids, table, cols, progress=progress, names=names, attrs=attrs)
    os.replace(tmp, path)
    return path


UNITS = {"x_km": "km", "y_km": "km", "z_km": "km", "vx_km_s": "km s-1", "vy_km_s": "km s-1",
         "vz_km_s": "km s-1", "a_km": "km", "e": "1", "inc_deg": "degree",
         "raan_deg": "degree", "argp_deg": "degree", "nu_deg": "degree", "u_deg": "degree"}
LONG_NAMES = {"x_km": "position x", "y_km": "position y", "z_km": "position z",
              "vx_km_s": "velocity x", "vy_km_s": "velocity y", "vz_km_s": "velocity z",
              "a_km": "osculating semi-major axis", "e": "osculating eccentricity",
              "inc_deg": "inclination", "raan_deg": "right ascension of the ascending node",
              "argp_deg": "argument of perigee", "nu_deg": "true anomaly",
              "u_deg": "argument of latitude"}


def _write_netcdf(tmp: Path, traj: Trajectory, ids: np.ndarray, table: np.ndarray,
                  cols: tuple[str, ...], *, attrs: dict | None,
                  names: Sequence[str] | None) -> None:
    """NetCDF4 through xarray, CF-1.8: ``time`` (seconds since the epoch) and ``sat_id``
    coordinates, every variable with ``units`` and ``long_name``, the frame and scenario as
    global attributes."""
    import xarray as xr

    from dyncrb import __version__

    a = {k: str(v) for k, v in (attrs or {}).items()}
    frame = a.get("frame", "")
    coords: dict = {
        "time": ("time", np.asarray(traj.t_s, dtype=float),
                 {"standard_name": "time", "long_name": "time after the epoch",
                  "units": f"seconds since {a['epoch']}" if "epoch" in a else "s",
                  "calendar": "standard"}),
        "sat_id": ("sat", ids.astype(str), {"long_name": "satellite id"}),
    }
    if names is not None:
        coords["name"] = ("sat", np.asarray(names, dtype=str), {"long_name": "satellite name"})
    data = {c: (("time", "sat"), table[:, :, k],
                {"units": UNITS[c], "long_name": LONG_NAMES[c]
                 + (f" in the {frame} frame" if frame and k < 6 else "")})
            for k, c in enumerate(cols)}
    ds = xr.Dataset(data, coords=coords,
                    attrs={"Conventions": "CF-1.8", "title": "dyncrb trajectory",
                           "source": f"dyncrb {__version__}", **a})
    ds.to_netcdf(tmp, format="NETCDF4", engine="netcdf4")


def csv_preamble(attrs: dict | None) -> str:
    """The commented lines before a CSV's column header: the writer and version, the file's
    attributes (scenario, epoch, frame, model ...) and the units."""
    from dyncrb import __version__

    lines = [f"# dyncrb {__version__} trajectory"]
    lines += [f"# {k}: {' '.join(str(v).split())}" for k, v in (attrs or {}).items()]
    lines.append("# units: time_s [s after the epoch], x/y/z [km], vx/vy/vz [km/s], a [km], "
                 "e [1], angles [deg]; osculating elements with GM = 398600.4418 km^3/s^2")
    return "\n".join(lines) + "\n"


def _write_csv(tmp: Path, traj: Trajectory, ids: np.ndarray, table: np.ndarray,
               cols: tuple[str, ...], *, progress: bool,
               names: Sequence[str] | None = None, attrs: dict | None = None) -> None:
    fmt = ["%.10g"] * len(cols)
    fmt[0:3] = ["%.6f"] * 3
    fmt[3:6] = ["%.9f"] * 3
    lead = 2 if names is None else 3
    row_fmt = "%.1f," + "%s," * (lead - 1) + ",".join(fmt) + "\n"
    head = "time_s,sat_id," if names is None else "time_s,sat_id,name,"
    if names is not None:  # a name never holds the separator
        names = [str(n).replace(",", " ") for n in names]
    it = range(traj.n_times)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="writing CSV", unit="epoch", leave=False)
    with tmp.open("w", encoding="utf-8", newline="") as fh:
        fh.write(csv_preamble(attrs))
        fh.write(head + ",".join(cols) + "\n")
        for k in it:  # one vectorised block of n_sats rows per epoch
            t = np.full(traj.n_sats, traj.t_s[k])
            block = np.empty((traj.n_sats, len(cols) + lead), dtype=object)
            block[:, 0] = t
            block[:, 1] = ids
            if names is not None:
                block[:, 2] = names
            block[:, lead:] = table[k]
            fh.write("".join(row_fmt % tuple(r) for r in block))


__all__ = ["ELEMENT_COLUMNS", "FORMATS", "STATE_COLUMNS", "csv_preamble", "trajectory_table",
           "write_trajectory"]

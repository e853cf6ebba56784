"""Scenario files: TOML in human units, validated into frozen dataclasses in SI units.

A scenario describes the constellation (one or more Walker shells), the epoch and time grid,
the propagation model, the link constraints, the measurement parameters and the ground-station
list with its elevation mask.  ``models/starlink_phase1.toml`` is the built-in default; see it
for every key.  Unknown keys, wrong types and out-of-range values raise
:class:`~dyncrb._validation.ParameterError` naming the key (``[shells][0].phasing``), the value
and the allowed range.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from dyncrb._typing import FloatArray
from dyncrb._validation import ParameterError, check_int, check_range
from dyncrb.constellation.ground import GroundStations, load_ground_stations
from dyncrb.constellation.walker import Constellation, WalkerShell
from dyncrb.topology.links import LinkConstraints
from dyncrb.topology.visibility import GROUND_VISIBILITY_MODES

DEFAULT_SCENARIO = "starlink_phase1.toml"
MODELS = ("numerical", "analytic")
INITS = ("osculating", "mean")
TOPOLOGIES = ("plus_grid",)
CONVENTIONS = ("total", "per_axis")


def models_dir() -> Path:
    """Folder holding the built-in scenario data (``models/`` of the source tree, or the copy
    installed as ``dyncrb._models``)."""
    src = Path(__file__).resolve().parent.parent / "models"
    if (src / DEFAULT_SCENARIO).is_file():
        return src
    return Path(str(resources.files("dyncrb") / "_models"))


def default_scenario_path() -> Path:
    """Path of the built-in Starlink Phase 1 scenario."""
    return models_dir() / DEFAULT_SCENARIO


@dataclass(frozen=True, slots=True)
class TimeGrid:
    """Epoch and uniform time grid.

    Attributes
    ----------
    epoch : str
        ISO-8601 epoch in ``scale``.
    scale : str
        astropy time scale of ``epoch``.
    duration_s, step_s : float
        The grid is ``t = k * step_s`` for ``k = 0 .. round(duration_s / step_s) - 1``.
    """

    epoch: str
    scale: str
    duration_s: float
    step_s: float

    def __post_init__(self) -> None:
        check_range("[time].step_s", self.step_s, low=0.0, low_inclusive=False, unit="s")
        check_range("[time].duration_s", self.duration_s, low=self.step_s, high=400 * 86400.0,
                    unit="s")

    @property
    def t_s(self) -> FloatArray:
        """Epochs [s after the epoch], shape (n_times,)."""
        n = round(self.duration_s / self.step_s)
        return np.arange(n) * self.step_s

    def astropy_epoch(self) -> Any:
        """The epoch as ``astropy.time.Time`` (checked against the bundled IERS range)."""
        from dyncrb.propagation.frames import parse_epoch

        return parse_epoch(self.epoch, self.scale)


@dataclass(frozen=True, slots=True)
class PropagationConfig:
    """Propagation model (``numerical`` | ``analytic``), initialisation and tolerance."""

    model: str = "numerical"
    init: str = "osculating"
    rtol: float = 1e-11


@dataclass(frozen=True, slots=True)
class MeasurementConfig:
    """ToA measurement parameters.

    Attributes
    ----------
    gamma_per_m2 : float
        ``1 / sigma^2`` of an inter-satellite range [1/m^2].
    gamma_gs_per_m2 : float
        Same for a ground-station range.
    rcrb_convention : str
        ``"total"`` (sqrt(tr F^-1)) or ``"per_axis"`` (sqrt(tr F^-1 / 3)).
    """

    gamma_per_m2: float
    gamma_gs_per_m2: float
    rcrb_convention: str = "total"

    @property
    def sigma_m(self) -> float:
        """Inter-satellite range standard deviation [m]."""
        return 1.0 / math.sqrt(self.gamma_per_m2)

    @property
    def sigma_gs_m(self) -> float:
        """Station range standard deviation [m]."""
        return 1.0 / math.sqrt(self.gamma_gs_per_m2)


@dataclass(frozen=True, slots=True)
class GroundConfig:
    """Ground stations and their visibility rule."""

    stations: GroundStations
    path: str
    elevation_mask_rad: float
    visibility: str = "elevation"
    earth_radius_m: float = 6371e3


@dataclass(frozen=True, slots=True)
class Scenario:
    """A validated scenario in SI units."""

    name: str
    description: str
    time: TimeGrid
    shells: tuple[WalkerShell, ...]
    propagation: PropagationConfig
    topology: str
    links: LinkConstraints
    measurement: MeasurementConfig
    ground: GroundConfig
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def constellation(self) -> Constellation:
        """The constellation of all shells."""
        return Constellation(self.shells)

    @property
    def t_s(self) -> FloatArray:
        """Epochs [s], shape (n_times,)."""
        return self.time.t_s

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def with_time(self, *, duration_s: float | None = None, step_s: float | None = None
                  ) -> Scenario:
        """A copy with another time grid."""
        t = dataclasses.replace(
            self.time,
            duration_s=self.time.duration_s if duration_s is None else duration_s,
            step_s=self.time.step_s if step_s is None else step_s,
        )
        return dataclasses.replace(self, time=t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (human units, as in the TOML file)."""
        d = dict(self.raw)
        d["source"] = self.source
        d["time"] = {**d.get("time", {}), "duration_s": self.time.duration_s,
                     "step_s": self.time.step_s, "n_epochs": int(self.t_s.size)}
        return _jsonable(d)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


class _Table:
    """Reads one TOML table, tracking which keys were used so leftovers can be reported."""

    def __init__(self, data: Any, where: str, *, required: bool = True) -> None:
        if data is None and not required:
            data = {}
        if not isinstance(data, dict):
            raise ParameterError(f"{where} must be a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        self.used: set[str] = set()

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                near = difflib.get_close_matches(key, [str(k) for k in self.data], n=3,
                                                 cutoff=0.8)
                hint = f"; found unknown key(s) {', '.join(near)} (a typo?)" if near else ""
                raise ParameterError(f"{self.where}.{key} is missing (required){hint}")
            return default
        v = self.data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(v, bool) and bool not in kinds:
            raise ParameterError(f"{self.where}.{key} = {v!r} must be {_kind(kinds)}")
        if not isinstance(v, kinds):
            raise ParameterError(f"{self.where}.{key} = {v!r} must be {_kind(kinds)}")
        return v

    def choice(self, key: str, allowed: tuple[str, ...], default: str) -> str:
        v = self.get(key, str, default)
        if v not in allowed:
            raise ParameterError(
                f"{self.where}.{key} = {v!r} is not one of {', '.join(map(repr, allowed))}"
            )
        return v

    def finish(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ParameterError(
                f"{self.where} has unknown key(s) {', '.join(extra)}; "
                f"allowed: {', '.join(sorted(self.used))}"
            )


def _kind(kinds: tuple[type, ...]) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true/false",
             list: "a list", dict: "a table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _shell(data: Any, where: str) -> WalkerShell:
    t = _Table(data, where)
    n_planes = check_int(f"{where}.n_planes", t.get("n_planes", int), low=1, high=999)
    spp = check_int(f"{where}.sats_per_plane", t.get("sats_per_plane", int), low=1, high=999)
    phasing = check_int(f"{where}.phasing", t.get("phasing", int), low=0, high=n_planes - 1)
    alt = check_range(f"{where}.altitude_km", t.get("altitude_km", float), low=0.0,
                      low_inclusive=False, high=1e6, unit="km")
    inc = check_range(f"{where}.inclination_deg", t.get("inclination_deg", float), low=0.0,
                      high=180.0, unit="deg")
    raan0 = check_range(f"{where}.raan0_deg", t.get("raan0_deg", float, 0.0), low=-360.0,
                        high=360.0, unit="deg")
    u0 = check_range(f"{where}.u0_deg", t.get("u0_deg", float, 0.0), low=-360.0, high=360.0,
                     unit="deg")
    rref = t.get("radius_ref_km", float, 6378.137)
    name = t.get("name", str, "shell")
    t.finish()
    return WalkerShell(
        n_planes=n_planes, sats_per_plane=spp, phasing=phasing, altitude_m=alt * 1e3,
        inclination_rad=math.radians(inc), raan0_rad=math.radians(raan0),
        u0_rad=math.radians(u0), radius_ref_m=rref * 1e3, name=name,
    )


def scenario_from_dict(data: dict[str, Any], base_dir: Path | None = None,
                       source: str = "") -> Scenario:
    """Validate a parsed TOML document (see :func:`load_scenario`)."""
    base_dir = Path.cwd() if base_dir is None else base_dir
    top = _Table(data, "scenario file")
    meta = _Table(top.get("scenario", dict, {}), "[scenario]", required=False)
    name = meta.get("name", str, "scenario")
    description = meta.get("description", str, "")
    meta.finish()

    tt = _Table(top.get("time", dict), "[time]")
    epoch = tt.get("epoch", str)
    scale = tt.choice("scale", ("utc", "tt", "tai", "tdb", "ut1"), "utc")
    step = check_range("[time].step_s", tt.get("step_s", float), low=0.0,
                       low_inclusive=False, unit="s")
    duration = check_range("[time].duration_s", tt.get("duration_s", float), low=step,
                           high=400 * 86400.0, unit="s")
    tt.finish()
    time = TimeGrid(epoch=epoch, scale=scale, duration_s=duration, step_s=step)
    time.astropy_epoch()  # validates the epoch now, with a clear error

    shells_raw = top.get("shells", list)
    if not shells_raw:
        raise ParameterError("[[shells]] is empty; define at least one shell")
    shells = tuple(_shell(s, f"[shells][{k}]") for k, s in enumerate(shells_raw))

    pt = _Table(top.get("propagation", dict, {}), "[propagation]", required=False)
    prop = PropagationConfig(
        model=pt.choice("model", MODELS, "numerical"),
        init=pt.choice("init", INITS, "osculating"),
        rtol=check_range("[propagation].rtol", pt.get("rtol", float, 1e-11), low=1e-14,
                         high=1e-3),
    )
    pt.finish()

    lt = _Table(top.get("links", dict, {}), "[links]", required=False)
    topology = lt.choice("topology", TOPOLOGIES, "plus_grid")
    heads = check_int("[links].max_heads", lt.get("max_heads", int, 4), low=0, high=64)
    graze = check_range("[links].grazing_height_km", lt.get("grazing_height_km", float, 80.0),
                        low=0.0, high=min(sh.altitude_m for sh in shells) / 1e3, unit="km")
    max_range = check_range("[links].max_range_km", lt.get("max_range_km", float, math.inf),
                            low=0.0, low_inclusive=False, high=math.inf, unit="km")
    re_km = check_range("[links].earth_radius_km", lt.get("earth_radius_km", float, 6378.137),
                        low=1.0, high=1e5, unit="km")
    lt.finish()
    links = LinkConstraints(max_heads=heads, grazing_height_m=graze * 1e3,
                            max_range_m=max_range * 1e3, earth_radius_m=re_km * 1e3)

    mt = _Table(top.get("measurement", dict), "[measurement]")
    has_gamma = "gamma_per_km2" in mt.data
    has_sigma = "range_sigma_m" in mt.data
    if has_gamma == has_sigma:
        raise ParameterError(
            "[measurement] needs exactly one of gamma_per_km2 (> 0) or range_sigma_m (> 0)"
        )
    if has_gamma:
        gamma_km = check_range("[measurement].gamma_per_km2", mt.get("gamma_per_km2", float),
                               low=0.0, low_inclusive=False, unit="1/km^2")
        gamma = gamma_km * 1e-6
    else:
        sig = check_range("[measurement].range_sigma_m", mt.get("range_sigma_m", float),
                          low=0.0, low_inclusive=False, unit="m")
        gamma = 1.0 / (sig * sig)
    gamma_gs = gamma
    if "gamma_gs_per_km2" in mt.data:
        gamma_gs = 1e-6 * check_range(
            "[measurement].gamma_gs_per_km2", mt.get("gamma_gs_per_km2", float), low=0.0,
            low_inclusive=False, unit="1/km^2")
    mt.used.update({"gamma_per_km2", "range_sigma_m", "gamma_gs_per_km2"})
    meas = MeasurementConfig(gamma_per_m2=gamma, gamma_gs_per_m2=gamma_gs,
                             rcrb_convention=mt.choice("rcrb_convention", CONVENTIONS,
                                                       "total"))
    mt.finish()

    gt = _Table(top.get("ground", dict, {}), "[ground]", required=False)
    st_path = gt.get("stations", str, "")
    mask = check_range("[ground].elevation_mask_deg", gt.get("elevation_mask_deg", float, 40.0),
                       low=0.0, high=90.0, high_inclusive=False, unit="deg")
    vis = gt.choice("visibility", GROUND_VISIBILITY_MODES, "elevation")
    gre = check_range("[ground].earth_radius_km", gt.get("earth_radius_km", float, 6371.0),
                      low=1.0, high=1e5, unit="km")
    gt.finish()
    if st_path:
        p = Path(st_path)
        p = p if p.is_absolute() else base_dir / p
        stations = load_ground_stations(p)
        st_path = str(p)
    else:
        stations = GroundStations.empty()
    ground = GroundConfig(stations=stations, path=st_path,
                          elevation_mask_rad=math.radians(mask), visibility=vis,
                          earth_radius_m=gre * 1e3)
    top.finish()
    return Scenario(name=name, description=description, time=time, shells=shells,
                    propagation=prop, topology=topology, links=links, measurement=meas,
                    ground=ground, source=source, raw=data)


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios (``models/*.toml``), e.g. ``"walker_12x10"``."""
    return sorted(q.stem for q in models_dir().glob("*.toml"))


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario TOML file (default: the built-in Starlink Phase 1).

    ``path`` may also be the name of a built-in scenario (:func:`builtin_scenarios`).

    Raises
    ------
    ParameterError
        Missing file, TOML syntax error (with line), unknown key or bad value.
    """
    p = default_scenario_path() if path is None else Path(path)
    if not p.is_file() and p.suffix == "" and p.parent == Path():
        p = models_dir() / f"{p.name}.toml"  # a built-in scenario by name
    if not p.is_file():
        names = ", ".join(builtin_scenarios())
        raise ParameterError(f"scenario file {str(path)!r} does not exist (built-in scenarios "
                             f"by name: {names})")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: invalid TOML: {exc}") from None
    return scenario_from_dict(data, base_dir=p.resolve().parent, source=str(p))


__all__ = [
    "GroundConfig",
    "MeasurementConfig",
    "PropagationConfig",
    "Scenario",
    "TimeGrid",
    "builtin_scenarios",
    "default_scenario_path",
    "load_scenario",
    "models_dir",
    "scenario_from_dict",
]

"""Constellation geometry: Walker shells, satellite ids, real catalogues, shell identification
and ground stations."""

from dyncrb.constellation.catalogue import (
    Catalogue,
    MeanElements,
    load_catalogue,
    load_omm,
    load_tle,
)
from dyncrb.constellation.ground import GroundStations, geodetic_to_ecef, load_ground_stations
from dyncrb.constellation.identify import (
    ShellAssignment,
    ShellFit,
    Unassigned,
    identify_shells,
)
from dyncrb.constellation.synthetic import STRAY_KINDS, SyntheticTruth, walker_tle
from dyncrb.constellation.walker import Constellation, WalkerShell, format_sat_id

__all__ = [
    "STRAY_KINDS",
    "Catalogue",
    "Constellation",
    "GroundStations",
    "MeanElements",
    "ShellAssignment",
    "ShellFit",
    "SyntheticTruth",
    "Unassigned",
    "WalkerShell",
    "format_sat_id",
    "geodetic_to_ecef",
    "identify_shells",
    "load_catalogue",
    "load_ground_stations",
    "load_omm",
    "load_tle",
    "walker_tle",
]

"""Constellation geometry: Walker shells, satellite ids, real catalogues and ground stations."""

from dyncrb.constellation.catalogue import (
    Catalogue,
    MeanElements,
    load_catalogue,
    load_omm,
    load_tle,
)
from dyncrb.constellation.ground import GroundStations, geodetic_to_ecef, load_ground_stations
from dyncrb.constellation.walker import Constellation, WalkerShell, format_sat_id

__all__ = [
    "Catalogue",
    "Constellation",
    "GroundStations",
    "MeanElements",
    "WalkerShell",
    "format_sat_id",
    "geodetic_to_ecef",
    "load_catalogue",
    "load_ground_stations",
    "load_omm",
    "load_tle",
]

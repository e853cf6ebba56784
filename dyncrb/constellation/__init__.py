"""Constellation geometry: Walker shells, satellite ids and ground stations."""

from dyncrb.constellation.ground import GroundStations, geodetic_to_ecef, load_ground_stations
from dyncrb.constellation.walker import Constellation, WalkerShell, format_sat_id

__all__ = [
    "Constellation",
    "GroundStations",
    "WalkerShell",
    "format_sat_id",
    "geodetic_to_ecef",
    "load_ground_stations",
]

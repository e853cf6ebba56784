"""dyncrb: dynamic performance bounds and estimators for cooperative localisation of satellite
mega-constellations.

The public API is re-exported here; see the README and docs/user_guide.md for a tour.  Units
are SI (m, s, rad) everywhere inside the library; scenario files and the CLI use human units
(km, deg) and say so.

The names are imported lazily (PEP 562): ``import dyncrb`` costs milliseconds, and a command
such as ``dyncrb simulate`` does not pay for SciPy's statistics or the Monte Carlo harness it
never uses.  ``from dyncrb import X`` and ``dyncrb.X`` work as with eager imports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> the module that defines it
_EXPORTS: dict[str, str] = {
    "ParameterError": "dyncrb._validation",
    "RCRB_CONVENTIONS": "dyncrb.bounds",
    "InstantaneousBound": "dyncrb.bounds",
    "crb_neighbours_known": "dyncrb.bounds",
    "identifiability": "dyncrb.bounds",
    "joint_fim": "dyncrb.bounds",
    "per_satellite_fim": "dyncrb.bounds",
    "range_jacobian": "dyncrb.bounds",
    "rcrb_from_trace": "dyncrb.bounds",
    "Constellation": "dyncrb.constellation",
    "GroundStations": "dyncrb.constellation",
    "WalkerShell": "dyncrb.constellation",
    "load_ground_stations": "dyncrb.constellation",
    "Measurements": "dyncrb.measurement",
    "RangeModel": "dyncrb.measurement",
    "range_geometry": "dyncrb.measurement",
    "simulate_truth": "dyncrb.measurement.simulate",
    "trial_generators": "dyncrb.measurement.simulate",
    "MonteCarloConfig": "dyncrb.montecarlo",
    "run_montecarlo": "dyncrb.montecarlo",
    "Trajectory": "dyncrb.propagation",
    "initial_states": "dyncrb.propagation",
    "propagate_numerical": "dyncrb.propagation",
    "propagate_secular": "dyncrb.propagation",
    "rv_to_elements": "dyncrb.propagation",
    "PaperResult": "dyncrb.reproduction",
    "paper_summary": "dyncrb.reproduction",
    "run_paper": "dyncrb.reproduction",
    "Scenario": "dyncrb.scenario",
    "default_scenario_path": "dyncrb.scenario",
    "load_scenario": "dyncrb.scenario",
    "propagate_scenario": "dyncrb.simulation",
    "LinkConstraints": "dyncrb.topology",
    "link_mask": "dyncrb.topology",
    "plus_grid_links": "dyncrb.topology",
}

__all__ = [
    "RCRB_CONVENTIONS",
    "Constellation",
    "GroundStations",
    "InstantaneousBound",
    "LinkConstraints",
    "Measurements",
    "MonteCarloConfig",
    "PaperResult",
    "ParameterError",
    "RangeModel",
    "Scenario",
    "Trajectory",
    "WalkerShell",
    "__version__",
    "crb_neighbours_known",
    "default_scenario_path",
    "identifiability",
    "initial_states",
    "joint_fim",
    "link_mask",
    "load_ground_stations",
    "load_scenario",
    "paper_summary",
    "per_satellite_fim",
    "plus_grid_links",
    "propagate_numerical",
    "propagate_scenario",
    "propagate_secular",
    "range_geometry",
    "range_jacobian",
    "rcrb_from_trace",
    "run_montecarlo",
    "run_paper",
    "rv_to_elements",
    "simulate_truth",
    "trial_generators",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dyncrb' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


if TYPE_CHECKING:  # static analysers and IDEs see the eager imports
    from dyncrb._validation import ParameterError
    from dyncrb.bounds import (
        RCRB_CONVENTIONS,
        InstantaneousBound,
        crb_neighbours_known,
        identifiability,
        joint_fim,
        per_satellite_fim,
        range_jacobian,
        rcrb_from_trace,
    )
    from dyncrb.constellation import (
        Constellation,
        GroundStations,
        WalkerShell,
        load_ground_stations,
    )
    from dyncrb.measurement import Measurements, RangeModel, range_geometry
    from dyncrb.measurement.simulate import simulate_truth, trial_generators
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo
    from dyncrb.propagation import (
        Trajectory,
        initial_states,
        propagate_numerical,
        propagate_secular,
        rv_to_elements,
    )
    from dyncrb.reproduction import PaperResult, paper_summary, run_paper
    from dyncrb.scenario import Scenario, default_scenario_path, load_scenario
    from dyncrb.simulation import propagate_scenario
    from dyncrb.topology import LinkConstraints, link_mask, plus_grid_links

"""jaxflight: a batched, differentiable, element-based fixed-wing flight simulator in JAX.

The flight model is the one of Bourg, "Physics for Game Developers", ch. 15.
Units are SI; frames: body x forward, y port, z up; world flat, z up.

Subpackages (read the tree to read the architecture):

* ``core``: state, tables, aircraft, element aerodynamics, rigid-body dynamics,
  integrators and the one stepping layer every feature flies with;
* ``environment``: wind (steady, 1-cosine gust, Dryden turbulence); the atmosphere is
  ``core.atmosphere``, status codes ``core.status``;
* ``control``: the controller protocol and its implementations (PID autopilot);
* ``analysis``: trim (the one solver), linearisation and modes;
* ``identification``: flight records, manoeuvres, parameter fitting;
* ``montecarlo``: scenarios, dispersions, chunked / sharded runs, statistics;
* ``envs``: Brax environments (imports brax; not imported here);
* ``io``: aircraft files (one field checker), trajectory tables and plots;
* ``export``: recorded flights to Tacview and FlightGear; ``viewer``: the browser viewer
  (optional extra; not imported here); ``cli``: the command.
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _package_version

from jaxflight import montecarlo
from jaxflight.analysis.linearization import Linearization, Mode, format_modes, linearize, modes
from jaxflight.analysis.trim_cache import LevelTrim, level_trim
from jaxflight.analysis.trimming import (
    LIMIT_NAMES,
    TRIM_CONVERGED,
    TRIM_INFEASIBLE,
    TRIM_MAX_ITERATIONS,
    TRIM_NONFINITE,
    TRIM_STATUS_NAMES,
    TrimResult,
    minimum_airspeed,
    trim,
    trim_residual,
)
from jaxflight.control import autopilot
from jaxflight.core import status
from jaxflight.core.aero import body_loads, propeller_thrust, thrust_force
from jaxflight.core.aircraft import CONTROL_AXES, Aircraft, mass_properties
from jaxflight.core.api import Loads, loads, propeller_state, rollout, step
from jaxflight.core.atmosphere import ISA, ConstantAtmosphere
from jaxflight.core.compilation import configure_xla
from jaxflight.core.dispersion import Dispersion, DispersionSpec, apply_dispersion, sample_dispersion
from jaxflight.core.propulsion import PropellerData, PropellerState
from jaxflight.core.state import (
    STATUS_INVALID_DT,
    STATUS_NAMES,
    STATUS_NONFINITE,
    STATUS_NONFINITE_INPUT,
    STATUS_OK,
    Controls,
    State,
    euler_from_quaternion,
    initial_state,
    quaternion_from_euler,
)
from jaxflight.core.stepping import Flight, advance, fly
from jaxflight.core.tables import CoefficientTable, piecewise_linear
from jaxflight.environment import wind
from jaxflight.identification.fitting import FitResult, fit
from jaxflight.identification.manoeuvres import doublet, identification_set, manoeuvre, three_two_one_one
from jaxflight.identification.records import FlightRecord, RecordFileError, load_records, save_records
from jaxflight.io.aircraft_file import AircraftFileError, aircraft_from_dict, bourg, load_aircraft
from jaxflight.io.aircraft_writer import write_aircraft

try:  # the version is typed once, in pyproject.toml
    __version__ = _package_version("jaxflight")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "configure_xla",
    # core model
    "Aircraft", "CONTROL_AXES", "CoefficientTable", "Controls", "Dispersion", "Flight", "Loads", "State", "advance",
    "DispersionSpec", "apply_dispersion", "body_loads", "fly", "sample_dispersion",
    "euler_from_quaternion", "initial_state", "loads", "mass_properties", "piecewise_linear",
    "PropellerData", "PropellerState", "propeller_state", "propeller_thrust", "quaternion_from_euler", "rollout", "step", "thrust_force",
    "STATUS_INVALID_DT", "STATUS_NAMES", "STATUS_NONFINITE", "STATUS_NONFINITE_INPUT", "STATUS_OK", "status",
    # environment and control
    "ConstantAtmosphere", "ISA", "autopilot", "wind",
    # aircraft files
    "AircraftFileError", "aircraft_from_dict", "bourg", "load_aircraft", "write_aircraft",
    # analysis
    "LIMIT_NAMES", "LevelTrim", "Linearization", "level_trim", "Mode", "TRIM_CONVERGED", "TRIM_INFEASIBLE", "TRIM_MAX_ITERATIONS",
    "TRIM_NONFINITE", "TRIM_STATUS_NAMES", "TrimResult", "format_modes", "linearize", "minimum_airspeed", "modes",
    "trim", "trim_residual",
    # identification
    "FitResult", "FlightRecord", "RecordFileError", "doublet", "fit", "identification_set", "load_records",
    "manoeuvre", "save_records", "three_two_one_one",
    # Monte Carlo
    "montecarlo",
    # XLA:CPU compile-time setting for notebooks and scripts (call before any computation)
]

"""jaxflight: a batched, differentiable, element-based fixed-wing flight simulator in JAX.

The flight model is the one of Bourg, "Physics for Game Developers", ch. 15.
Units are SI; frames: body x forward, y port, z up; world flat, z up.
"""

from .aero import body_loads, thrust_force
from .aircraft import CONTROL_AXES, Aircraft, mass_properties
from .atmosphere import ISA, ConstantAtmosphere, ConstantDensity
from .io import AircraftFileError, aircraft_from_dict, bourg, load_aircraft
from .sim import Loads, loads, rollout, step
from .state import (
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
from .tables import CoefficientTable, piecewise_linear
from . import fit  # the module is callable: jaxflight.fit(aircraft, records, free=...)  # noqa: E402
from .fit import FitResult  # noqa: E402
from .io_write import write_aircraft  # noqa: E402
from .manoeuvres import doublet, identification_set, manoeuvre, three_two_one_one  # noqa: E402
from .records import FlightRecord, RecordFileError, load_records, save_records  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "Aircraft", "AircraftFileError", "CONTROL_AXES", "CoefficientTable", "ConstantAtmosphere", "ConstantDensity",
    "Controls", "ISA", "Loads", "STATUS_INVALID_DT", "STATUS_NAMES", "STATUS_NONFINITE", "STATUS_NONFINITE_INPUT",
    "STATUS_OK", "State", "aircraft_from_dict", "body_loads", "bourg", "euler_from_quaternion", "initial_state",
    "load_aircraft", "loads", "mass_properties", "piecewise_linear", "quaternion_from_euler", "rollout", "step",
    "thrust_force",
    # parameter fitting (issue 5)
    "FitResult", "FlightRecord", "RecordFileError", "doublet", "fit", "identification_set", "load_records",
    "manoeuvre", "save_records", "three_two_one_one", "write_aircraft",
]

# Issue 3: batched Monte Carlo, wind and turbulence (MIL-F-8785C), the PID autopilot.
from . import autopilot, montecarlo, wind  # noqa: E402

__all__ += ["autopilot", "montecarlo", "wind"]

# Issue 4: trim over the flight envelope, linearisation and modes. (``jaxflight.trim`` and
# ``jaxflight.linearize`` are the functions; their modules are sys.modules["jaxflight.trim"], ...)
from .trim import (  # noqa: E402
    LIMIT_NAMES, TRIM_CONVERGED, TRIM_INFEASIBLE, TRIM_MAX_ITERATIONS, TRIM_NONFINITE, TRIM_STATUS_NAMES, TrimResult,
    minimum_airspeed, trim, trim_residual,
)
from .linearize import Linearization, Mode, format_modes, linearize, modes  # noqa: E402

__all__ += ["LIMIT_NAMES", "Linearization", "Mode", "TRIM_CONVERGED", "TRIM_INFEASIBLE", "TRIM_MAX_ITERATIONS",
            "TRIM_NONFINITE", "TRIM_STATUS_NAMES", "TrimResult", "format_modes", "linearize", "minimum_airspeed",
            "modes", "trim", "trim_residual"]

# XLA:CPU compile-time setting for notebooks and scripts (call before any computation).
from ._compile import use_classic_cpu_emitters  # noqa: E402

__all__ += ["use_classic_cpu_emitters"]

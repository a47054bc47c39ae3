"""Monte Carlo scenarios: the schema (``schema``), its TOML reader (``toml_reader``) and writer (``toml_writer``).

A scenario says which aircraft flies, how its initial condition and its
parameters are dispersed, how it is controlled, in what air, for how long,
which per-lane events stop or flag a lane, and which outputs are gathered;
see ``schema`` for the fields and the distribution syntax, and
``jaxflight/data/default_scenario.toml`` for a complete, commented example.
"""

from jaxflight.montecarlo.scenario.schema import (
    CONTROL_NAMES,
    DATA_DIR,
    DEFAULT_SCENARIO_PATH,
    EVENT_ACTIONS,
    EVENT_NAMES,
    OUTPUTS,
    TRIM_CONTROLS,
    ControlSpec,
    Dispersions,
    Dist,
    ElementDispersion,
    Environment,
    Events,
    EventSpec,
    Gust,
    InitialConditions,
    Outputs,
    Scenario,
    ScenarioError,
    Simulation,
    Turbulence,
    Wind,
    resolve_trim,
)
from jaxflight.montecarlo.scenario.toml_reader import (
    default_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_from_toml,
)
from jaxflight.montecarlo.scenario.toml_writer import emit_toml, scenario_to_dict

__all__ = [
    "CONTROL_NAMES",
    "DATA_DIR",
    "DEFAULT_SCENARIO_PATH",
    "EVENT_ACTIONS",
    "EVENT_NAMES",
    "OUTPUTS",
    "TRIM_CONTROLS",
    "ControlSpec",
    "Dispersions",
    "Dist",
    "ElementDispersion",
    "Environment",
    "EventSpec",
    "Events",
    "Gust",
    "InitialConditions",
    "Outputs",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "Turbulence",
    "Wind",
    "default_scenario",
    "emit_toml",
    "load_scenario",
    "resolve_trim",
    "scenario_from_dict",
    "scenario_from_toml",
    "scenario_to_dict",
]

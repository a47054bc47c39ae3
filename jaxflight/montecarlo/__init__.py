"""Batched Monte Carlo: dispersed fleets, winds and turbulence, streamed statistics, sharded runs.

    import jaxflight as jf
    scn = jf.montecarlo.default_scenario()
    res = jf.montecarlo.run(scn, n=4096, key=0, progress=True)
    print(res.summary_table())

See ``scenario`` (what a scenario holds, and its TOML form), ``engine`` (the
per-lane model and the sharded chunk kernel), ``runner`` (``run``: chunking,
checkpoints, several hosts), ``stats`` (streamed moments, histogram
quantiles, Wilson intervals) and ``plots``.
"""

from jaxflight.montecarlo.checkpoint import load_checkpoint
from jaxflight.montecarlo.engine import EVENT_BITS, LaneModel, make_mesh
from jaxflight.montecarlo.runner import STATE_COLUMNS, MonteCarloResult, choose_layout, run
from jaxflight.montecarlo.scenario import (
    OUTPUTS,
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
    default_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_from_toml,
)
from jaxflight.montecarlo.stats import histogram_quantiles, wilson_interval

__all__ = [
    "EVENT_BITS",
    "OUTPUTS",
    "STATE_COLUMNS",
    "ControlSpec",
    "Dispersions",
    "Dist",
    "ElementDispersion",
    "Environment",
    "EventSpec",
    "Events",
    "Gust",
    "InitialConditions",
    "LaneModel",
    "MonteCarloResult",
    "Outputs",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "Turbulence",
    "Wind",
    "choose_layout",
    "default_scenario",
    "histogram_quantiles",
    "load_checkpoint",
    "load_scenario",
    "make_mesh",
    "run",
    "scenario_from_dict",
    "scenario_from_toml",
    "wilson_interval",
]

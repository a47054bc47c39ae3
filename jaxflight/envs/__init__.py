"""Brax environments for learning flight controllers .

    import jaxflight.envs            # needs brax: pip install -e ".[rl]"
    from brax import envs
    env = envs.get_environment("jaxflight_level_flight")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))

Registered names (``brax.envs.get_environment(name, **kwargs)``):

* ``"jaxflight_level_flight"``: ``LevelFlight``, hold altitude, heading and
  airspeed targets in Dryden turbulence;
* ``"jaxflight_waypoint"``: ``WaypointFollow``, fly through a sequence of 3-D waypoints.

Both draw a dispersed aircraft per lane at reset (``randomization``), carried
in ``state.info["dispersion"]``. ``evaluation`` flies the PID autopilot or a
policy through the same environment and reward; ``training`` wraps brax's PPO
and saves / loads policies as ``.npz`` (no pickle). ``import jaxflight`` does
not import this package (nor brax).
"""

from __future__ import annotations

try:
    import brax.envs as _brax_envs
except ImportError as err:  # pragma: no cover - depends on the installation
    raise ImportError("jaxflight.envs needs brax, which is not installed: pip install -e \".[rl]\" "
                      "(or pip install brax)") from err

from jaxflight.envs.core import (
    ACTION_SCALE,
    ACTION_SIZE,
    TERMINATIONS,
    FlightEnv,
    FlightPipelineState,
    action_to_controls,
    controls_to_action,
)
from jaxflight.envs.evaluation import (
    PID_GAINS,
    Controller,
    Evaluation,
    evaluate,
    pid_controller,
    policy_controller,
)
from jaxflight.envs.level_flight import LevelFlight
from jaxflight.envs.randomization import DispersionSampler, default_dispersions
from jaxflight.envs.waypoint import WaypointFollow

#: Registered brax environment names -> classes.
ENVIRONMENTS = {"jaxflight_level_flight": LevelFlight, "jaxflight_waypoint": WaypointFollow}
for _name, _cls in ENVIRONMENTS.items():
    _brax_envs.register_environment(_name, _cls)

__all__ = [
    "ACTION_SCALE",
    "ACTION_SIZE",
    "ENVIRONMENTS",
    "PID_GAINS",
    "TERMINATIONS",
    "DispersionSampler",
    "Controller",
    "Evaluation",
    "FlightEnv",
    "FlightPipelineState",
    "LevelFlight",
    "WaypointFollow",
    "action_to_controls",
    "controls_to_action",
    "default_dispersions",
    "evaluate",
    "pid_controller",
    "policy_controller",
]

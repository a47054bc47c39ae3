"""Level-flight hold: capture and hold an altitude, a heading and an airspeed in Dryden turbulence.

Episode: the aircraft starts at 1000 m +- 20 m, airspeed 50-60 m/s (relative to
the air), heading 0, roll within +-10 deg, pitch at trim +- 2 deg; targets are
drawn at reset: altitude = start + U(-60, 60) m, heading U(-45, 45) deg,
airspeed U(48, 60) m/s. Turbulence, wind and aircraft dispersions as in
``jaxflight.envs.core``.

Observation (17,), float32, clipped to [-10, 10]:

=====  ===========================================  ===========  =======  ========
index  quantity                                     frame        unit     scale
=====  ===========================================  ===========  =======  ========
0      altitude error h - h_target                  world z up   m        / 50
1      vertical speed dh/dt                         world z up   m/s      / 10
2      airspeed error V - V_target (pitot, CG)      air          m/s      / 10
3      sin(heading - heading_target)                world        -        1
4      cos(heading - heading_target)                world        -        1
5      sin(roll)  (+ right wing down)               aerospace    -        1
6      cos(roll)                                    aerospace    -        1
7      sin(pitch) (+ nose up)                       aerospace    -        1
8      p, roll rate (+ right wing down)             body         rad/s    / 1
9      q, pitch rate (+ nose up)                    body         rad/s    / 1
10     r, yaw rate (+ nose right)                   body         rad/s    / 1
11     angle of attack alpha                        body / air   rad      / 0.25
12     sideslip beta (+ flow from the right)        body / air   rad      / 0.25
13-16  previous controls in action units            -            -        (u - trim) / authority
=====  ===========================================  ===========  =======  ========

Reward per step (at most 1)::

    r = 0.4 exp(-(e_h / 30 m)^2) + 0.3 exp(-(e_psi / 0.3 rad)^2) + 0.2 exp(-(e_V / 5 m/s)^2)
        + 0.1 exp(-|omega|^2 / (0.3 rad/s)^2) - 0.05 sum_i (u_i - u_i,prev)^2

(e: errors to the targets, omega: body rates, u: throttle, aileron, elevator,
rudder). Termination as in ``core`` plus |e_h| > 200 m (out of the box).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxflight.control.autopilot import AutopilotTargets, flight_angles, wrap_angle
from jaxflight.envs.core import TERMINATIONS, FlightEnv, FlightPipelineState, air_data, control_penalty, quat4

_DEG = math.pi / 180.0


class LevelFlight(FlightEnv):
    """Hold altitude, heading and airspeed (registered as ``"jaxflight_level_flight"``).

    Args (beyond ``FlightEnv``'s): altitude_step, heading_step_deg: half-widths of
    the target offsets [m], [deg]; airspeed_range: (low, high) target airspeed [m/s];
    max_altitude_error: [m] beyond which the episode ends (out of the box).
    """

    OBSERVATION_SIZE = 17
    METRICS = ("altitude_error", "heading_error_deg", "airspeed_error", *TERMINATIONS)

    def __init__(self, *, altitude_step: float = 60.0, heading_step_deg: float = 45.0,
                 airspeed_range: tuple = (48.0, 60.0), max_altitude_error: float = 200.0, **kwargs):
        super().__init__(**kwargs)
        self.altitude_step, self.heading_step = float(altitude_step), float(heading_step_deg) * _DEG
        self.airspeed_range = tuple(float(v) for v in airspeed_range)
        self.max_altitude_error = float(max_altitude_error)

    def _sample_task(self, key):
        k = jax.random.split(key, 7)
        u = lambda kk, lo, hi: jax.random.uniform(kk, minval=lo, maxval=hi)
        altitude = 1000.0 + u(k[0], -20.0, 20.0)
        init = {"altitude": altitude, "airspeed": u(k[1], 50.0, 60.0), "roll": u(k[2], -10 * _DEG, 10 * _DEG),
                "pitch": self.trim.pitch + u(k[3], -2 * _DEG, 2 * _DEG), "heading": 0.0}
        info = {"target_altitude": altitude + u(k[4], -self.altitude_step, self.altitude_step),
                "target_heading": u(k[5], -self.heading_step, self.heading_step),
                "target_airspeed": u(k[6], *self.airspeed_range)}
        return info, init

    def errors(self, ps: FlightPipelineState, info: dict):
        """(altitude error [m], heading error [rad] in [-pi, pi), airspeed error [m/s]), each ()."""
        _, _, heading = flight_angles(quat4(ps.flight.quaternion))
        speed, _, _ = air_data(ps.flight, ps.air)
        return (ps.flight.position[2] - info["target_altitude"], wrap_angle(heading - info["target_heading"]),
                speed - info["target_airspeed"])

    def _task_observation(self, ps, info):
        e_h, e_psi, e_v = self.errors(ps, info)
        return [e_h / 50.0, ps.flight.velocity[2] / 10.0, e_v / 10.0, jnp.sin(e_psi), jnp.cos(e_psi)]

    def _task_reward(self, prev, ps, info):
        e_h, e_psi, e_v = self.errors(ps, info)
        w = ps.flight.angular_velocity
        rate2 = jnp.sum(w * w)
        reward = (0.4 * jnp.exp(-(e_h / 30.0) ** 2) + 0.3 * jnp.exp(-(e_psi / 0.3) ** 2)
                  + 0.2 * jnp.exp(-(e_v / 5.0) ** 2) + 0.1 * jnp.exp(-rate2 / 0.09)
                  - 0.05 * control_penalty(prev.controls, ps.controls))
        return reward, {"altitude_error": jnp.abs(e_h), "heading_error_deg": jnp.abs(e_psi) / _DEG,
                        "airspeed_error": jnp.abs(e_v)}

    def _task_out_of_box(self, ps, info):
        return jnp.abs(ps.flight.position[2] - info["target_altitude"]) > self.max_altitude_error

    def autopilot_targets(self, state) -> AutopilotTargets:
        info = state.info
        return AutopilotTargets(info["target_altitude"], info["target_airspeed"], info["target_heading"])

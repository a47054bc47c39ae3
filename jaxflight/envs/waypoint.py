"""Waypoint following: fly through a sequence of 3-D waypoints, in order, in Dryden turbulence.

Episode: the aircraft starts at the origin, 1000 m, heading 0 (world +x),
airspeed U(50, 60) m/s; ``num_waypoints`` waypoints are drawn at reset: each
leg turns by U(-45, 45) deg from the previous one, is U(600, 1000) m long
and changes altitude by U(-40, 40) m. A waypoint is captured when the aircraft
is within ``capture_radius`` (default 100 m, 3-D) of it; the episode ends (done,
``finished`` = 1) after the last one, or by the terminations of ``core``.

Observation (22,), float32, clipped to [-10, 10]:

=====  ================================================  ===============  =====  ======
index  quantity                                          frame            unit   scale
=====  ================================================  ===============  =====  ======
0      current waypoint, forward distance                heading-aligned  m      / 500
1      current waypoint, leftward distance               heading-aligned  m      / 500
2      current waypoint, height above the aircraft       world z up       m      / 500
3      sin(bearing to the waypoint - heading)            world            -      1
4      cos(bearing to the waypoint - heading)            world            -      1
5      3-D distance to the current waypoint              -                m      / 1000
6      airspeed error V - V_target (pitot)               air              m/s    / 10
7      vertical speed dh/dt                              world z up       m/s    / 10
8      next waypoint (after the current), forward        heading-aligned  m      / 1000
9      next waypoint, leftward (0, 0 when none)          heading-aligned  m      / 1000
10-17  attitude block (``core.attitude_observation``)    body/aerospace   -      -
18-21  previous controls in action units                 -                -      -
=====  ================================================  ===============  =====  ======

(heading-aligned: horizontal axes turned by the aircraft's heading; forward
along the nose's horizontal projection, left to port.)

Reward per step::

    r = 0.5 clip(progress / (V_target dt_control), -1, 1) + 10 [waypoint captured this step]
        + 0.1 exp(-|omega|^2 / (0.3 rad/s)^2) - 0.05 sum_i (u_i - u_i,prev)^2

where progress [m] is the decrease over the step of the 3-D distance to the
waypoint that was current at its start, omega the body rates and u the
throttle, aileron, elevator and rudder.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxflight.control.autopilot import AutopilotTargets, flight_angles, wrap_angle
from jaxflight.core import vecmath as m
from jaxflight.envs.core import TERMINATIONS, FlightEnv, air_data, control_penalty, quat4

_DEG = math.pi / 180.0


class WaypointFollow(FlightEnv):
    """Fly through waypoints in order (registered as ``"jaxflight_waypoint"``).

    Args (beyond ``FlightEnv``'s): num_waypoints (static); capture_radius [m];
    target_airspeed [m/s] (observed as an error, rewarded only through progress).
    """

    OBSERVATION_SIZE = 22
    TASK_TERMINATIONS = ("finished",)
    METRICS = ("waypoints_captured", "distance", "airspeed_error", *TERMINATIONS, *TASK_TERMINATIONS)

    def __init__(self, *, num_waypoints: int = 4, capture_radius: float = 100.0, target_airspeed: float = 55.0,
                 **kwargs):
        super().__init__(**kwargs)
        if int(num_waypoints) < 1:
            raise ValueError(f"num_waypoints must be >= 1, got {num_waypoints}")
        self.num_waypoints, self.capture_radius = int(num_waypoints), float(capture_radius)
        self.target_airspeed = float(target_airspeed)

    # ------------------------------------------------------------------ episode

    def _sample_task(self, key):
        n = self.num_waypoints
        k = jax.random.split(key, 5)
        turns = jax.random.uniform(k[0], (n,), minval=-45 * _DEG, maxval=45 * _DEG)
        lengths = jax.random.uniform(k[1], (n,), minval=600.0, maxval=1000.0)
        climbs = jax.random.uniform(k[2], (n,), minval=-40.0, maxval=40.0)
        headings = jnp.cumsum(turns)
        x = jnp.cumsum(lengths * jnp.cos(headings))
        y = jnp.cumsum(-lengths * jnp.sin(headings))
        z = 1000.0 + jnp.cumsum(climbs)
        init = {"altitude": 1000.0, "airspeed": jax.random.uniform(k[3], minval=50.0, maxval=60.0),
                "roll": 0.0, "pitch": self.trim.pitch, "heading": 0.0}
        return {"waypoints": jnp.stack([x, y, z], -1), "target_airspeed": jnp.float32(self.target_airspeed)}, init

    def _initial_task_state(self):
        zero = jnp.zeros((), jnp.float32)
        return {"index": jnp.zeros((), jnp.int32), "distance": zero - 1.0, "progress": zero,
                "captured": jnp.zeros((), bool)}

    def _current(self, index, info):
        wps = info["waypoints"]
        i = jnp.clip(index, 0, self.num_waypoints - 1)
        return wps[i], wps[jnp.clip(i + 1, 0, self.num_waypoints - 1)], i + 1 < self.num_waypoints

    def _update_task_state(self, ps, info):
        t = ps.task
        wp, _, _ = self._current(t["index"], info)
        d = jnp.sqrt(jnp.sum((wp - ps.flight.position) ** 2))
        first = t["distance"] < 0.0
        progress = jnp.where(first, 0.0, t["distance"] - d)
        captured = (d < self.capture_radius) & (t["index"] < self.num_waypoints)
        index = t["index"] + captured.astype(jnp.int32)
        wp_new, _, _ = self._current(index, info)
        d_new = jnp.sqrt(jnp.sum((wp_new - ps.flight.position) ** 2))
        return ps.replace(task={"index": index, "distance": d_new, "progress": progress, "captured": captured})

    # ------------------------------------------------------------------ observation, reward, termination

    def _relative(self, ps, point):
        _, _, heading = flight_angles(quat4(ps.flight.quaternion))
        d = point - ps.flight.position
        c, s = jnp.cos(heading), jnp.sin(heading)
        return d[0] * c - d[1] * s, d[0] * s + d[1] * c, d[2], heading

    def bearing_error(self, ps, info):
        """Bearing to the current waypoint minus the heading [rad], in [-pi, pi) (+: waypoint to the right)."""
        wp, _, _ = self._current(ps.task["index"], info)
        fwd, left, _, _ = self._relative(ps, wp)
        return -m.fast_atan2(left, fwd)

    def _task_observation(self, ps, info):
        wp, nxt, has_next = self._current(ps.task["index"], info)
        fwd, left, up, _ = self._relative(ps, wp)
        nf, nl, _, _ = self._relative(ps, nxt)
        err = self.bearing_error(ps, info)
        speed, _, _ = air_data(ps.flight, ps.air)
        return [fwd / 500.0, left / 500.0, up / 500.0, jnp.sin(err), jnp.cos(err), ps.task["distance"] / 1000.0,
                (speed - info["target_airspeed"]) / 10.0, ps.flight.velocity[2] / 10.0,
                jnp.where(has_next, nf, 0.0) / 1000.0, jnp.where(has_next, nl, 0.0) / 1000.0]

    def _task_reward(self, prev, ps, info):
        t = ps.task
        scale = self.target_airspeed * self.control_dt
        w = ps.flight.angular_velocity
        reward = (0.5 * jnp.clip(t["progress"] / scale, -1.0, 1.0) + 10.0 * t["captured"].astype(jnp.float32)
                  + 0.1 * jnp.exp(-jnp.sum(w * w) / 0.09) - 0.05 * control_penalty(prev.controls, ps.controls))
        speed, _, _ = air_data(ps.flight, ps.air)
        return reward, {"waypoints_captured": t["captured"].astype(jnp.float32), "distance": t["distance"],
                        "airspeed_error": jnp.abs(speed - info["target_airspeed"])}

    def _termination(self, ps, info):
        bits = super()._termination(ps, info)
        (finished,) = self.TASK_TERMINATIONS
        bits[finished] = ps.task["index"] >= self.num_waypoints
        return bits

    def autopilot_targets(self, state) -> AutopilotTargets:
        ps, info = state.pipeline_state, state.info
        wp, _, _ = self._current(ps.task["index"], info)
        _, _, heading = flight_angles(quat4(ps.flight.quaternion))
        return AutopilotTargets(wp[2], info["target_airspeed"], wrap_angle(heading + self.bearing_error(ps, info)))

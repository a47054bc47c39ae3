"""A batched PID autopilot: altitude hold, airspeed hold and wings level (with a yaw damper).

Written for ONE aircraft; batch with ``jax.vmap``. Its integrators live in an
``AutopilotState`` that the caller carries from step to step (see
``autopilot_rollout`` for a ``lax.scan`` loop, and ``jaxflight.montecarlo``).

Loops (angles in the aerospace sense of ``jaxflight.core.state``: roll + right wing
down, pitch + nose up, heading + nose right; aerospace body rates
p = roll rate (+ right), q = pitch rate (+ nose up), r = yaw rate (+ nose right),
i.e. p = omega_x, q = -omega_y, r = -omega_z in the simulator's x fwd / y port / z up body axes):

* altitude -> pitch -> elevator::

      theta_cmd = trim_pitch + clip(k_altitude e_h + ki_altitude int(e_h) - k_climb h_dot, +-max_pitch)
      elevator  = trim_elevator - k_pitch (theta_cmd - theta) + k_pitch_rate q

  (elevator +1 is trailing edge down = nose down, hence the signs), with
  ``e_h = h_target - h``;
* airspeed -> throttle::

      throttle = trim_throttle + k_airspeed e_V + ki_airspeed int(e_V),   e_V = V_target - V

* wings level (heading hold when ``k_heading`` > 0) -> aileron, and a yaw damper::

      phi_cmd = clip(k_heading wrap(psi_target - psi), +-max_roll)
      aileron = k_roll (phi_cmd - phi) - k_roll_rate p          (+1 rolls right)
      rudder  = -k_yaw_rate r                                    (+1 yaws right)

Integrators are clamped (``max_altitude_integral``, ``max_airspeed_integral``)
and stop integrating while their actuator is saturated in the direction of
the error (conditional anti-windup). Outputs are clipped to the control
ranges. Gains are plain pytree leaves, so they can be dispersed per lane,
batched or differentiated.

The feed-forward (``trim_*``) is never typed: ``jaxflight.analysis.trim_cache.trimmed_gains(aircraft,
airspeed, altitude)`` takes it from the one trim solver for the aircraft at
hand (the defaults here are 0, no feed-forward). The gains are for the
default plane (``jaxflight.bourg()``) around 55 m/s at 1000 m, chosen by
simulation (tests/test_autopilot.py checks
the altitude band over 10 minutes of calm-air flight); the airspeed gains
were raised from 0.02 and 0.002 for the default plane's propeller (about
1.6 kN of thrust per unit throttle at 55 m/s, 1000 m; the old 13 kN engine
made 0.02 a stiff loop).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxflight.core import vecmath as m
from jaxflight.core.pytree import pytree_dataclass
from jaxflight.core.state import Controls

_DEG = math.pi / 180.0


@pytree_dataclass
class AutopilotGains:
    """Trim feed-forward, gains and limits of the PID autopilot (SI; angles in rad).

    Attributes:
      trim_throttle: () throttle feed-forward [0, 1] (``trimmed_gains`` fills the three trim fields).
      trim_elevator: () elevator feed-forward [-1, 1].
      trim_pitch: () pitch attitude of level flight at the target speed [rad].
      k_altitude: () pitch command per altitude error [rad/m].
      ki_altitude: () pitch command per integrated altitude error [rad/(m s)].
      k_climb: () pitch command per vertical speed [rad/(m/s)] (damping).
      max_pitch: () limit of the pitch command about trim [rad].
      k_pitch: () elevator per pitch error [1/rad].
      k_pitch_rate: () elevator per pitch rate q [1/(rad/s)].
      k_airspeed: () throttle per airspeed error [1/(m/s)].
      ki_airspeed: () throttle per integrated airspeed error [1/m].
      k_roll: () aileron per roll error [1/rad].
      k_roll_rate: () aileron per roll rate p [1/(rad/s)].
      k_heading: () roll command per heading error [rad/rad]; 0 = wings level only.
      max_roll: () limit of the roll command [rad].
      k_yaw_rate: () rudder per yaw rate r [1/(rad/s)] (yaw damper).
      max_altitude_integral: () clamp of int(e_h) [m s].
      max_airspeed_integral: () clamp of int(e_V) [m].
    """

    trim_throttle: jax.Array = 0.0
    trim_elevator: jax.Array = 0.0
    trim_pitch: jax.Array = 0.0
    k_altitude: jax.Array = 0.008
    ki_altitude: jax.Array = 0.0002
    k_climb: jax.Array = 0.01
    max_pitch: jax.Array = 10.0 * _DEG
    k_pitch: jax.Array = 3.0
    k_pitch_rate: jax.Array = 1.5
    k_airspeed: jax.Array = 0.05
    ki_airspeed: jax.Array = 0.005
    k_roll: jax.Array = 1.0
    k_roll_rate: jax.Array = 0.3
    k_heading: jax.Array = 0.0
    max_roll: jax.Array = 25.0 * _DEG
    k_yaw_rate: jax.Array = 1.0
    max_altitude_integral: jax.Array = 500.0
    max_airspeed_integral: jax.Array = 50.0


#: Field names of ``AutopilotGains`` (the keys a scenario file may set).
GAIN_FIELDS = tuple(AutopilotGains.__dataclass_fields__)
#: Gains given in degrees in scenario files (stored in radians).
ANGLE_FIELDS = ("trim_pitch", "max_pitch", "max_roll")


@pytree_dataclass
class AutopilotState:
    """Integrator states of one autopilot.

    Attributes:
      altitude_integral: () int (h_target - h) dt [m s].
      airspeed_integral: () int (V_target - V) dt [m].
    """

    altitude_integral: jax.Array = 0.0
    airspeed_integral: jax.Array = 0.0


@pytree_dataclass
class AutopilotTargets:
    """What the autopilot holds.

    Attributes:
      altitude: () [m]; airspeed: () [m/s]; heading: () [rad] (used only when k_heading > 0).
    """

    altitude: jax.Array
    airspeed: jax.Array
    heading: jax.Array = 0.0


def _is_zero(gain) -> bool:
    """True for a gain that is the constant 0 (a Python number), known when tracing."""
    return isinstance(gain, (int, float)) and gain == 0


def flight_angles(quaternion, heading: bool = True):
    """(roll, pitch, heading) [rad] from a (w, x, y, z) body->world quaternion tuple.

    Same values as ``jaxflight.euler_from_quaternion``, with the simulator's
    vectorisable ``fast_atan2`` (XLA:CPU calls scalar libm for atan2/asin).
    ``heading=False`` returns 0.0 for the heading (not computed: wings-level
    autopilots never read it).
    """
    w, x, y, z = quaternion
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + w * z)
    r20 = jnp.clip(2.0 * (x * z - w * y), -1.0, 1.0)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    pitch = m.fast_atan2(r20, m.safe_sqrt(1.0 - r20 * r20, 0.0))
    roll = m.fast_atan2(r21, r22)
    if not heading:
        return roll, pitch, 0.0
    return roll, pitch, m.fast_atan2(-r10, r00)


def wrap_angle(a):
    """a wrapped to [-pi, pi) [rad]."""
    return jnp.mod(a + math.pi, 2.0 * math.pi) - math.pi


def autopilot(gains: AutopilotGains, ap: AutopilotState, targets: AutopilotTargets, *, altitude, vertical_speed,
              airspeed, roll, pitch, heading, p, q, r, dt):
    """One autopilot update for one aircraft.

    Args:
      gains: ``AutopilotGains``; ap: ``AutopilotState``; targets: ``AutopilotTargets``.
      altitude: () [m]; vertical_speed: () dh/dt [m/s]; airspeed: () [m/s].
      roll, pitch, heading: () aerospace Euler angles [rad].
      p, q, r: () aerospace body rates [rad/s] (roll right, nose up, nose right).
      dt: () the step the integrators advance by [s].
    Returns:
      (controls, new_state): ``Controls`` within their ranges (flap 0) and the
      updated ``AutopilotState``.
    """
    g = gains
    e_h = targets.altitude - altitude
    theta_cmd = g.trim_pitch + jnp.clip(g.k_altitude * e_h + g.ki_altitude * ap.altitude_integral
                                        - g.k_climb * vertical_speed, -g.max_pitch, g.max_pitch)
    elevator_raw = g.trim_elevator - g.k_pitch * (theta_cmd - pitch) + g.k_pitch_rate * q
    elevator = jnp.clip(elevator_raw, -1.0, 1.0)

    e_v = targets.airspeed - airspeed
    throttle_raw = g.trim_throttle + g.k_airspeed * e_v + g.ki_airspeed * ap.airspeed_integral
    throttle = jnp.clip(throttle_raw, 0.0, 1.0)

    phi_cmd = jnp.clip(g.k_heading * wrap_angle(targets.heading - heading), -g.max_roll, g.max_roll)
    aileron = jnp.clip(g.k_roll * (phi_cmd - roll) - g.k_roll_rate * p, -1.0, 1.0)
    rudder = jnp.clip(-g.k_yaw_rate * r, -1.0, 1.0)

    # Conditional anti-windup: hold an integrator while its actuator is saturated the way
    # the error pushes (climbing needs nose up = elevator down toward -1; speeding up needs throttle).
    pitch_sat = ((elevator_raw <= -1.0) & (e_h > 0.0)) | ((elevator_raw >= 1.0) & (e_h < 0.0))
    throttle_sat = ((throttle_raw >= 1.0) & (e_v > 0.0)) | ((throttle_raw <= 0.0) & (e_v < 0.0))
    alt_int = jnp.clip(ap.altitude_integral + jnp.where(pitch_sat, 0.0, e_h * dt),
                       -g.max_altitude_integral, g.max_altitude_integral)
    spd_int = jnp.clip(ap.airspeed_integral + jnp.where(throttle_sat, 0.0, e_v * dt),
                       -g.max_airspeed_integral, g.max_airspeed_integral)
    controls = Controls(throttle=throttle, aileron=aileron, elevator=elevator, rudder=rudder,
                        flap=jnp.zeros_like(throttle))
    return controls, AutopilotState(alt_int, spd_int)


def autopilot_from_flat(gains, ap, targets, y, wind, dt):
    """``autopilot`` fed from a ``jaxflight.core.dynamics.Flat`` state and the world wind 3-tuple [m/s].

    Airspeed is |v - wind| (what a pitot sees, turbulence included).
    """
    v_air = m.add(y.velocity, m.scale(-1.0, wind))
    airspeed = m.safe_sqrt(m.dot(v_air, v_air), 0.0)
    roll, pitch, heading = flight_angles(y.quaternion, heading=not _is_zero(gains.k_heading))
    p, q, r = y.omega[0], -y.omega[1], -y.omega[2]
    return autopilot(gains, ap, targets, altitude=y.position[2], vertical_speed=y.velocity[2], airspeed=airspeed,
                     roll=roll, pitch=pitch, heading=heading, p=p, q=q, r=r, dt=dt)


@pytree_dataclass
class Autopilot:
    """The PID autopilot as a ``Controller`` (``jaxflight.core.protocols``).

    Attributes:
      gains: ``AutopilotGains`` (trim feed-forward included: ``trimmed_gains``).
      targets: ``AutopilotTargets``.
    """

    gains: AutopilotGains
    targets: AutopilotTargets

    def init(self, y):
        zero = jnp.zeros_like(y.position[2])
        return AutopilotState(zero, zero)

    def step(self, cstate, k, t, y, wind, dt):
        controls, cstate = autopilot_from_flat(self.gains, cstate, self.targets, y, wind, dt)
        # The autopilot never moves the flap: a constant 0 lets XLA fold the flap's table blend
        # and axis rotation into the step instead of doing them per lane (the same values).
        return controls.replace(flap=0.0), cstate


def autopilot_rollout(aircraft, state, gains: AutopilotGains, targets: AutopilotTargets, dt, steps: int, *,
                      record_every: int = 1, integrator: str = "euler", atmosphere=None, wind=None):
    """Fly one aircraft under the autopilot (vmap it for a batch).

    Args:
      aircraft, state: as for ``jaxflight.rollout``.
      gains, targets: the autopilot's.
      dt: [s]; steps: number of steps (static, a multiple of ``record_every``).
      integrator: "euler", "semi_implicit" or "rk4".
      atmosphere: default ``ISA()``.
      wind: None or a function ``(t, state) -> (3,)`` world air velocity [m/s].
    Returns:
      (final_state, trajectory, controls): trajectory a ``State`` with leading
      axis steps // record_every (the state after each recorded step), controls
      the ``Controls`` applied at the last step of each record.
    Non-finite lanes are frozen and flagged ``STATUS_NONFINITE`` once per record, as in ``rollout``.
    """
    from jaxflight.core import api, stepping
    from jaxflight.core.atmosphere import ISA
    from jaxflight.core.dynamics import unflatten_state

    steps, record_every = int(steps), int(record_every)
    flight = stepping.Flight(aircraft=aircraft, controller=Autopilot(gains, targets),
                             environment=api.environment_for(wind, steps),
                             atmosphere=ISA() if atmosphere is None else atmosphere, dt=dt, integrator=integrator)
    last_controls = lambda c, out: out.controls
    carry, trajectory, controls = stepping.fly(flight, stepping.start(flight, state), steps,
                                               record_every=record_every,
                                               record=lambda c: unflatten_state(c.y, c.status), keep=last_controls)
    controls = jax.tree_util.tree_map(lambda x: x[:, -1], controls)
    return unflatten_state(carry.y, carry.status), trajectory, controls


__all__ = [
    "ANGLE_FIELDS",
    "GAIN_FIELDS",
    "Autopilot",
    "AutopilotGains",
    "AutopilotState",
    "AutopilotTargets",
    "autopilot",
    "autopilot_from_flat",
    "autopilot_rollout",
    "flight_angles",
    "wrap_angle",
]

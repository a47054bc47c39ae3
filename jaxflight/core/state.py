"""Simulation state, controls, per-lane status codes and attitude conversions.

Frames (docs/design.md): world is flat Earth, x and y horizontal, z up (altitude);
body is x forward, y to port, z up. Quaternions are (w, x, y, z), body -> world.
Heading 0 points along world +x; heading +90 deg points along world -y (so the
world frame reads as North-West-Up and body axes as Forward-Left-Up).

Reported Euler angles have the aerospace meaning: roll positive right wing
down, pitch positive nose up, heading positive nose right.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflight.core import status
from jaxflight.core.pytree import pytree_dataclass

# Status bits, per lane (``State.status``), combined with bitwise or; values and messages are
# ``jaxflight.core.status.LANE_STATUS`` (these names are its aliases).
STATUS_OK = 0
STATUS_NONFINITE = status.LANE_STATUS.nonfinite.value
STATUS_INVALID_DT = status.LANE_STATUS.invalid_dt.value
STATUS_NONFINITE_INPUT = status.LANE_STATUS.nonfinite_input.value
#: bit -> name.
STATUS_NAMES = status.LANE_STATUS.names()
#: The status bits, in increasing order (what counts of lanes per bit iterate over).
STATUS_BITS = status.LANE_STATUS.values


@pytree_dataclass
class State:
    """Rigid-body state of one aircraft (batch by adding leading axes, or by ``jax.vmap``).

    Attributes:
      position: (3,) CG position, world frame [m]; position[2] is altitude.
      velocity: (3,) CG velocity relative to the ground, world frame [m/s].
      quaternion: (4,) attitude (w, x, y, z), body -> world, unit norm.
      angular_velocity: (3,) body-frame angular velocity (p, q, r) [rad/s]
        (about body x forward, y port, z up).
      status: () int32 status bits (``STATUS_*``), or None before the first step.
      lag: (S,) the aircraft's lagged aerodynamic states, or None when it has
        none (S = ``Aircraft.num_lag`` = 0: no leaves at all). Today: the
        downwash angle at each tail element [rad], positive turning the flow
        down (``jaxflight.core.downwash``). A state without it, given to an
        aircraft with S > 0, starts from the steady values
        (``downwash.with_lag``).
    """

    position: jax.Array
    velocity: jax.Array
    quaternion: jax.Array
    angular_velocity: jax.Array
    status: jax.Array | None = None
    lag: jax.Array | None = None


@pytree_dataclass
class Controls:
    """Normalised pilot controls. Values outside the range are clipped.

    Attributes:
      throttle: [0, 1].
      aileron: [-1, 1], +1 rolls right (port aileron trailing edge down).
      elevator: [-1, 1], +1 trailing edge down (nose down).
      rudder: [-1, 1], +1 yaws right (nose right).
      flap: [-1, 1], +1 trailing edge down.
    """

    throttle: jax.Array = 0.0
    aileron: jax.Array = 0.0
    elevator: jax.Array = 0.0
    rudder: jax.Array = 0.0
    flap: jax.Array = 0.0


def quaternion_from_euler(roll, pitch, heading):
    """Body -> world quaternion (w, x, y, z) from aerospace Euler angles [rad].

    Args:
      roll: positive right wing down; pitch: positive nose up; heading:
      positive nose right (clockwise seen from above), 0 along world +x.
      Any matching shapes (...).
    Returns:
      (..., 4) unit quaternion.
    """
    # Aerospace Z-Y-X sequence in NED/FRD, mapped to NWU/FLU: psi, theta, phi -> -psi, -theta, phi.
    hr, hp, hy = 0.5 * jnp.asarray(roll), -0.5 * jnp.asarray(pitch), -0.5 * jnp.asarray(heading)
    cr, sr = jnp.cos(hr), jnp.sin(hr)
    cp, sp = jnp.cos(hp), jnp.sin(hp)
    cy, sy = jnp.cos(hy), jnp.sin(hy)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return jnp.stack([w, x, y, z], axis=-1)


def euler_from_quaternion(q):
    """Aerospace (roll, pitch, heading) [rad] of body -> world quaternions (..., 4).

    Returns:
      tuple of three (...) arrays; heading in (-pi, pi].
    """
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # Rotation matrix entries in the NWU/FLU frames.
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    pitch = jnp.arcsin(jnp.clip(r20, -1.0, 1.0))
    roll = jnp.arctan2(r21, r22)
    heading = jnp.arctan2(-r10, r00)
    return roll, pitch, heading


def initial_state(*, altitude=1000.0, airspeed=50.0, roll=0.0, pitch=0.0, heading=0.0,
                  flight_path_angle=0.0, position_xy=(0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0),
                  lag=None) -> State:
    """A convenient starting state (angles in radians, SI units; scalars or arrays of one shape).

    The velocity has magnitude ``airspeed`` along the heading, climbing at
    ``flight_path_angle``; attitude from (roll, pitch, heading). ``lag``: the
    lagged states (..., S) or None (an aircraft with lag states then starts
    from their steady values: ``jaxflight.core.downwash.with_lag``).
    """
    altitude = jnp.asarray(altitude, dtype=jnp.result_type(float))
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in (altitude, airspeed, roll, pitch, heading, flight_path_angle)))
    bc = lambda v: jnp.broadcast_to(jnp.asarray(v, altitude.dtype), shape)
    altitude, airspeed, roll, pitch, heading, gamma = map(bc, (altitude, airspeed, roll, pitch, heading, flight_path_angle))
    horizontal = airspeed * jnp.cos(gamma)
    velocity = jnp.stack([horizontal * jnp.cos(heading), -horizontal * jnp.sin(heading), airspeed * jnp.sin(gamma)], -1)
    position = jnp.stack([bc(position_xy[0]), bc(position_xy[1]), altitude], -1)
    omega = jnp.broadcast_to(jnp.asarray(angular_velocity, altitude.dtype), shape + (3,))
    if lag is not None:
        lag = jnp.asarray(lag, altitude.dtype)
        lag = jnp.broadcast_to(lag, shape + jnp.shape(lag)[-1:])
    return State(position, velocity, quaternion_from_euler(roll, pitch, heading), omega,
                 jnp.zeros(shape, jnp.int32), lag)

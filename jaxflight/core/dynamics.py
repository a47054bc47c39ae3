"""Rigid-body equations of motion (6-DOF, quaternion attitude), the seed's model.

The state is held flat as a ``Flat`` tuple of component arrays
(position, velocity, quaternion, angular velocity) so that, under ``vmap``,
each component is one contiguous batch vector.

  d position / dt = velocity                                  (world)
  d velocity / dt = R(q) F_body / m + g                       (world, g = -9.80665 z)
  d q / dt        = 0.5 q * (0, omega)                        (body -> world)
  d omega / dt    = I^-1 (M - omega x (I omega))              (body, Euler's equations)
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxflight.core import vecmath as m
from jaxflight.core.aero import body_loads
from jaxflight.core.aircraft import Aircraft
from jaxflight.environment.atmosphere import STANDARD_GRAVITY
from jaxflight.core.state import Controls, State


class Flat(NamedTuple):
    """A state as component tuples: position, velocity (3-tuples), quaternion (4-tuple), omega (3-tuple)."""

    position: tuple
    velocity: tuple
    quaternion: tuple
    omega: tuple


def flatten_state(state: State) -> Flat:
    """The 13 components of ``state`` as a ``Flat`` tuple of (...) arrays.

    The components pass through one ``materialize``: in reverse mode its
    transpose computes their 13 cotangents in one kernel, which the stacking
    into ``State`` arrays then reads; without it XLA:CPU fuses the whole
    backward step into the concatenate, once per output component.
    """
    parts = (*m.unstack(state.position), *m.unstack(state.velocity), *m.unstack(state.quaternion),
             *m.unstack(state.angular_velocity))
    parts = m.materialize(*parts)
    return Flat(parts[0:3], parts[3:6], parts[6:10], parts[10:13])


def unflatten_state(flat: Flat, status) -> State:
    return State(m.stack(flat.position), m.stack(flat.velocity),
                 jnp.stack(jnp.broadcast_arrays(*flat.quaternion), axis=-1), m.stack(flat.omega), status)


def inertia_times(matrix, v: m.Vec) -> m.Vec:
    """(3, 3) matrix times a 3-tuple vector, component-wise."""
    return tuple(matrix[i, 0] * v[0] + matrix[i, 1] * v[1] + matrix[i, 2] * v[2] for i in range(3))


class Derivative(NamedTuple):
    """Time derivative of a ``Flat`` state plus the loads diagnostics computed on the way."""

    rate: Flat
    stall: jnp.ndarray
    alpha_deg: list
    force_body: tuple
    moment_body: tuple


def derivative(aircraft: Aircraft, y: Flat, controls: Controls, atmosphere, wind: m.Vec,
               gravity: float = STANDARD_GRAVITY) -> Derivative:
    """State derivative of one aircraft.

    Args:
      aircraft: the aircraft.
      y: current state (Flat).
      controls: pilot controls.
      atmosphere: object with ``density(h)``.
      wind: world-frame air velocity, 3-tuple [m/s].
      gravity: [m/s^2], acting along world -z.
    """
    q = y.quaternion
    v_air_world = m.add(y.velocity, m.scale(-1.0, wind))
    v_air_body = m.quat_rotate_inverse(q, v_air_world)
    density = atmosphere.density(y.position[2])
    force_b, moment_b, stall, alphas = body_loads(aircraft, v_air_body, y.omega, controls, density)
    inv_mass = 1.0 / aircraft.mass
    accel = m.scale(inv_mass, m.quat_rotate(q, force_b))
    accel = (accel[0], accel[1], accel[2] - gravity)
    q_dot = tuple(0.5 * c for c in m.quat_times_vector(q, y.omega))
    h = inertia_times(aircraft.inertia, y.omega)
    torque = m.add(moment_b, m.scale(-1.0, m.cross(y.omega, h)))
    omega_dot = inertia_times(aircraft.inertia_inv, torque)
    return Derivative(Flat(y.velocity, accel, q_dot, omega_dot), stall, alphas, force_b, moment_b)

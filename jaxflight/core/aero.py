"""Aerodynamic and propulsive loads of an element-based aircraft (the seed's method).

The body loads are the sum over the elements of each element's force and moment
(local flow, angle of attack, table coefficients, lift and drag: the six steps in
``jaxflight.core.elements``), plus thrust.
The per-element physics is ``jaxflight.core.elements``; its sum over the
elements, with the derivative rule, ``jaxflight.core.element_rule``.
Thrust (``thrust_force``: the seed's constant-thrust engine and/or a
propeller, ``propeller_thrust``) acts along body +x through the CG. Gravity
is added in the world frame by ``jaxflight.core.api.loads``.

Values and gradients are finite at zero airspeed, with the flow along an
element's normal, and in reverse or inverted flight (double-where guards).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name

from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import SEA_LEVEL_DENSITY
from jaxflight.core.dispersion import Dispersion, control_gains
from jaxflight.core.element_rule import summed_element_loads
from jaxflight.core.elements import element_params
from jaxflight.core.state import Controls

#: Name of the body loads (force, moment) for ``jax.checkpoint`` policies.
LOADS_NAME = "jaxflight_body_loads"
#: ``Dispersion`` fields that change an element's coefficient table values.
COEFFICIENT_FIELDS = ("cl_scale", "cl_offset", "cd_scale", "cd_offset")


def clipped_controls(controls: Controls) -> Controls:
    """Controls clipped to their ranges: throttle [0, 1], the surfaces [-1, 1]."""
    return Controls(
        throttle=jnp.clip(controls.throttle, 0.0, 1.0),
        aileron=jnp.clip(controls.aileron, -1.0, 1.0),
        elevator=jnp.clip(controls.elevator, -1.0, 1.0),
        rudder=jnp.clip(controls.rudder, -1.0, 1.0),
        flap=jnp.clip(controls.flap, -1.0, 1.0),
    )


def _power(x, exponent):
    """x^exponent for x >= 0 (0 at x = 0), with finite values and gradients everywhere."""
    positive = x > 0.0
    return jnp.where(positive, jnp.exp(exponent * jnp.log(jnp.where(positive, x, 1.0))), 0.0)


def thrust_force(aircraft: Aircraft, throttle, density, airspeed):
    """Thrust [N] along body +x of both engine models, summed.

        T = (rho / rho_SL)^k [delta T_max + P(delta, V)]

    with delta the throttle clipped to [0, 1], k = ``thrust_lapse``, T_max =
    ``max_thrust`` (the seed's constant-thrust engine) and P the propeller
    (``propeller_thrust``; zero without one).

    Args:
      aircraft: one aircraft; throttle: () [0, 1]; density: () [kg/m^3];
      airspeed: () axial airspeed, the body-x component of the air velocity
        [m/s] (negative values count as 0); the constant-thrust engine ignores it.
    Returns:
      () thrust [N].
    """
    lapse = _power(density / SEA_LEVEL_DENSITY, aircraft.thrust_lapse)
    delta = jnp.clip(throttle, 0.0, 1.0)
    return lapse * (delta * aircraft.max_thrust + propeller_thrust(aircraft, delta, airspeed))


def propeller_thrust(aircraft: Aircraft, throttle, airspeed):
    """Propeller thrust at sea-level density [N]: a smooth minimum of the static limit and eta P / V.

        T = delta^gamma T_s (1 + (V / V0)^n)^(-1/n),   V0 = eta P / T_s

    T_s = ``static_thrust``, P = ``power``, eta = ``propeller_efficiency``,
    gamma = ``throttle_exponent``, n = ``propeller_exponent``, V = max(airspeed, 0).
    At V = 0 it is T_s; for V >> V0 it tends to eta P / V (the power-limited
    thrust of a propeller of efficiency eta); it never exceeds
    min(T_s, eta P / V), and is 2^(-1/n) of it at the corner V = V0 (n -> inf:
    the sharp minimum, e.g. McCormick, Aerodynamics, Aeronautics and Flight
    Mechanics, 2nd ed., ch. 6: thrust available of a propeller). Smooth in V
    (finite derivative 0 at V = 0 for n > 1) and in throttle (gamma >= 1).
    Zero when P or T_s is 0.

    Args:
      throttle: () [0, 1] (clipped by the caller); airspeed: () axial [m/s].
    """
    t_s, eta_p = aircraft.static_thrust, aircraft.propeller_efficiency * aircraft.power
    on = (t_s > 0.0) & (eta_p > 0.0)
    ratio = jnp.maximum(airspeed, 0.0) * t_s / jnp.where(on, eta_p, 1.0)  # V / V0
    n = aircraft.propeller_exponent
    shape = jnp.exp(-jnp.log1p(_power(ratio, n)) / n)
    return jnp.where(on, _power(throttle, aircraft.throttle_exponent) * t_s * shape, 0.0)



def body_loads(aircraft: Aircraft, v_air: m.Vec, omega: m.Vec, controls: Controls, density,
               dispersion: Dispersion | None = None, *, kernel: str = "unrolled"):
    """Aerodynamic plus thrust force and moment in the body frame, for one aircraft.

    Args:
      aircraft: one aircraft (E elements).
      v_air: body-frame velocity of the CG relative to the air, 3-tuple of () [m/s].
      omega: body angular velocity (p, q, r), 3-tuple of () [rad/s].
      controls: pilot controls (clipped here).
      density: () air density [kg/m^3].
      dispersion: this lane's ``Dispersion`` from the nominal aircraft, or None.
      kernel: "unrolled" (default, the fastest step) or "vectorised" (faster
        to compile; same numbers to rounding, same derivative).
    Returns:
      force: 3-tuple, body frame, aerodynamic + thrust [N];
      moment: 3-tuple, body frame, about the CG [N m];
      stall: () bool, any stall-watched element beyond its critical angle;
      alpha_deg: list of E () angles of attack [deg].

    Derivatives: the value is the element loop unrolled into a few fused
    kernels (``summed_element_loads``); its derivative, forward and reverse,
    is that of the same per-element function vectorised over the elements
    (a custom JVP; see docs/gradients.md).
    """
    u = clipped_controls(controls)
    surfaces = tuple(x if g is None else x * g
                     for x, g in zip((u.aileron, u.elevator, u.rudder, u.flap), control_gains(dispersion)))
    thrust = thrust_force(aircraft, u.throttle, density, v_air[0])
    if dispersion is not None and dispersion.thrust_scale is not None:
        thrust = thrust * dispersion.thrust_scale
    force, moment, alphas, stall = summed_element_loads(element_params(aircraft, dispersion, kernel), v_air, omega,
                                                        surfaces, density, (thrust, 0.0, 0.0))
    # Named for checkpointing policies (``jaxflight.core.checkpointing``): a backward pass that
    # saves these six numbers per step need not re-run the element kernel for them.
    force = tuple(checkpoint_name(x, LOADS_NAME) for x in force)
    moment = tuple(checkpoint_name(x, LOADS_NAME) for x in moment)
    return force, moment, stall > 0.5, alphas

"""Propulsion: the seed's constant-thrust engine, the simple eta P / V propeller, and a table propeller.

Three engine models, all pure functions of one aircraft (batch with ``jax.vmap``):

* the seed's constant-thrust engine (``Aircraft.max_thrust``) and the simple
  propeller, the soft minimum of a static thrust and eta P / V
  (``Aircraft.power``); both act along body +x through the CG
  (``engine_thrust``; unchanged from ``jaxflight.core.aero`` before this module);
* a fixed-pitch propeller with thrust and power coefficient tables driven by a
  piston engine (``Aircraft.propeller``: a ``PropellerData``, or None when the
  aircraft has none, so that an aircraft without it traces none of this).
  Its equations, signs and units are in docs/propulsion.md; in short:

      J = V / (n D)                                 advance ratio [-]
      T = C_T(J) rho n^2 D^4                        thrust [N]        (JSBSim FGPropeller)
      P = C_P(J) rho n^3 D^5,  Q = P / (2 pi n)     shaft power [W], torque [N m]
      P_e = phi(delta) L(sigma) P_full(g N_p)        engine power [W]
      L(sigma) = max((sigma^k - c) / (1 - c), 0)    density lapse (Gagg-Ferrar: k = 1, c = 0.117)

  with n the propeller's speed [rev/s] (N_p = 60 n [rpm]), g the gear ratio
  (engine rpm / propeller rpm), V the axial airspeed at the propeller, sigma =
  rho / rho_SL and delta the throttle. The rpm is the steady one: the root of
  the power balance P(n) = P_e(n), found by a fixed number of safeguarded
  Newton steps inside the loads (``solve_rpm``), held to the engine table's
  rpm range. Body loads (``propeller_loads``): the thrust along the thrust
  axis d through the propeller's position, its moment r x T d about the CG,
  the torque reaction -sense Q d and the gyroscopic moment -omega x h of the
  propeller's angular momentum h = sense I_p 2 pi n d.

Why Newton steps and not an rpm state: the steady rpm of a light aircraft's
fixed-pitch propeller settles in a fraction of a second (time constant
I_p Omega / (Q' Omega) ~ 0.1-0.3 s for a C172: I_p 2.3 kg m^2 against a torque
slope of a few N m per rad/s), faster than the airframe's modes, so a
quasi-steady rpm is the usual model (Stevens & Lewis, Aircraft Control and
Simulation, sec. 3.6 treat the engine the same way). It needs no new state:
the trim solver, the linearisation and the seed's plane are untouched, and
the derivative comes exactly from the implicit function theorem at the
solution (one extra Newton step whose slope is held constant: see
``solve_rpm``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from jaxflight.core import vecmath as m
from jaxflight.core.atmosphere import SEA_LEVEL_DENSITY
from jaxflight.core.pytree import pytree_dataclass, static_field
from jaxflight.core.tables import piecewise_linear

if TYPE_CHECKING:  # Aircraft holds a PropellerData: import it only for annotations
    from jaxflight.core.aircraft import Aircraft

#: Gagg and Ferrar's density lapse of a normally aspirated piston engine, P / P_SL = (sigma - c) / (1 - c)
#: (Gagg & Ferrar, NACA TN-504, 1934; Gudmundsson, General Aviation Aircraft Design, 2014, eq. 7-16:
#: P / P_SL = sigma - (1 - sigma) / 7.55, i.e. c = 1 / 8.55).
GAGG_FERRAR_OFFSET = 1.0 / 8.55
#: Default number of Newton steps of the rpm solution (``PropellerData.newton_steps``).
NEWTON_STEPS = 8
_TWO_PI = 6.283185307179586


@pytree_dataclass
class PropellerData:
    """A fixed-pitch propeller driven by a piston engine. SI units; K, R, H table breakpoints.

    Propeller:
      diameter: () D [m].
      advance_ratio: (K,) J breakpoints, strictly increasing [-].
      thrust_coefficient: (K,) C_T(J) [-] (T = C_T rho n^2 D^4).
      power_coefficient: (K,) C_P(J) [-] (P = C_P rho n^3 D^5). Both tables
        are held constant beyond their ends (as JSBSim's FGTable).
      inertia: () I_p, polar moment of inertia of the propeller (and of what
        turns with it) about its axis [kg m^2]; only the gyroscopic moment uses it.
      sense: () +1: turns clockwise seen from behind (a Lycoming O-320's), -1
        counter-clockwise. +1 turns positively about the thrust axis d
        (right-handed), so its torque reaction rolls the aircraft left.
      direction: (3,) unit thrust axis d, body frame (x forward, y port, z up).
      position: (3,) where the thrust acts, design frame [m]; None: through the
        CG (no thrust moment, axial speed of the CG).
    Engine:
      engine_rpm: (R,) engine speed breakpoints [rev/min], strictly
        increasing, > 0; [first, last] is the rpm range the solution is held to.
      engine_power: (R,) shaft power at full throttle and sea-level density
        at those speeds [W].
      throttle: (H,) throttle breakpoints in [0, 1] [-];
      power_fraction: (H,) phi(throttle): fraction of full-throttle power [-]
        (the default table [0, 1] -> [0, 1]: power proportional to throttle).
      lapse_exponent, lapse_offset: () k and c of the density lapse
        L(sigma) = max((sigma^k - c) / (1 - c), 0) [-] (Gagg-Ferrar: 1 and
        ``GAGG_FERRAR_OFFSET``; c = 0: sigma^k).
      gear_ratio: () g = engine rpm / propeller rpm [-].
    Static:
      newton_steps: number of Newton steps of ``solve_rpm``.
    """

    diameter: jnp.ndarray
    advance_ratio: jnp.ndarray
    thrust_coefficient: jnp.ndarray
    power_coefficient: jnp.ndarray
    engine_rpm: jnp.ndarray
    engine_power: jnp.ndarray
    throttle: jnp.ndarray
    power_fraction: jnp.ndarray
    lapse_exponent: jnp.ndarray
    lapse_offset: jnp.ndarray
    gear_ratio: jnp.ndarray
    inertia: jnp.ndarray
    sense: jnp.ndarray
    direction: jnp.ndarray
    position: jnp.ndarray | None = None
    newton_steps: int = static_field(default=NEWTON_STEPS)

    @property
    def rpm_range(self):
        """(min, max) propeller speed [rev/s] the solution is held to: the engine table's range / gear / 60."""
        return self.engine_rpm[0] / (60.0 * self.gear_ratio), self.engine_rpm[-1] / (60.0 * self.gear_ratio)


class PropellerState(NamedTuple):
    """The table propeller at one instant (one aircraft; each a () array).

    Attributes:
      rpm: propeller speed [rev/min]; engine_rpm: engine speed, rpm x gear [rev/min].
      advance_ratio: J = V / (n D) [-]; thrust_coefficient, power_coefficient: C_T(J), C_P(J) [-].
      thrust: T along the thrust axis [N] (before a dispersion's thrust_scale).
      torque: Q = P / (2 pi n), shaft torque the propeller absorbs [N m].
      power: P = C_P rho n^3 D^5, shaft power the propeller absorbs [W].
      engine_power: the engine's power at this rpm, throttle and density [W]
        (equal to ``power`` unless the rpm is held at a limit of its range).
      efficiency: eta = J C_T / C_P = T V / P (0 where C_P <= 0) [-].
      axial_speed: V, the airspeed along the thrust axis at the propeller [m/s].
    """

    rpm: jnp.ndarray
    engine_rpm: jnp.ndarray
    advance_ratio: jnp.ndarray
    thrust_coefficient: jnp.ndarray
    power_coefficient: jnp.ndarray
    thrust: jnp.ndarray
    torque: jnp.ndarray
    power: jnp.ndarray
    engine_power: jnp.ndarray
    efficiency: jnp.ndarray
    axial_speed: jnp.ndarray


# ------------------------------------------------------------------------------- the seed's engines


def power_law(x, exponent):
    """x^exponent for x >= 0 (0 at x = 0), with finite values and gradients everywhere."""
    positive = x > 0.0
    return jnp.where(positive, jnp.exp(exponent * jnp.log(jnp.where(positive, x, 1.0))), 0.0)


def engine_thrust(aircraft: Aircraft, throttle, density, airspeed):
    """Thrust [N] along body +x of the constant-thrust engine and the simple propeller, summed.

        T = (rho / rho_SL)^k [delta T_max + P(delta, V)]

    with delta the throttle clipped to [0, 1], k = ``thrust_lapse``, T_max =
    ``max_thrust`` (the seed's constant-thrust engine) and P the simple
    propeller (``propeller_thrust``; zero without one). The table propeller
    (``Aircraft.propeller``) is not included: see ``thrust_force``.

    Args:
      aircraft: one aircraft; throttle: () [0, 1]; density: () [kg/m^3];
      airspeed: () axial airspeed, the body-x component of the air velocity
        [m/s] (negative values count as 0); the constant-thrust engine ignores it.
    Returns:
      () thrust [N].
    """
    lapse = power_law(density / SEA_LEVEL_DENSITY, aircraft.thrust_lapse)
    delta = jnp.clip(throttle, 0.0, 1.0)
    return lapse * (delta * aircraft.max_thrust + propeller_thrust(aircraft, delta, airspeed))


def thrust_force(aircraft: Aircraft, throttle, density, airspeed):
    """Thrust [N] of all the aircraft's engines: ``engine_thrust`` plus the table propeller's, if any.

    The table propeller's thrust is its magnitude along its own axis at the
    axial airspeed ``airspeed`` (``propeller_state``), so for a propeller whose
    axis is body +x this is the total thrust force along x.

    Args:
      aircraft: one aircraft; throttle: () [0, 1]; density: () [kg/m^3];
      airspeed: () axial airspeed [m/s].
    Returns:
      () thrust [N].
    """
    thrust = engine_thrust(aircraft, throttle, density, airspeed)
    if aircraft.propeller is not None:
        thrust = thrust + propeller_state(aircraft.propeller, throttle, density, airspeed).thrust
    return thrust


def propeller_thrust(aircraft: Aircraft, throttle, airspeed):
    """Simple propeller thrust at sea-level density [N]: a smooth minimum of the static limit and eta P / V.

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
    shape = jnp.exp(-jnp.log1p(power_law(ratio, n)) / n)
    return jnp.where(on, power_law(throttle, aircraft.throttle_exponent) * t_s * shape, 0.0)


# ------------------------------------------------------------------------------- the table propeller


def engine_power(prop: PropellerData, throttle, density, rev_per_s):
    """Engine shaft power P_e = phi(delta) L(sigma) P_full(g 60 n) [W].

    Args:
      prop: the propeller and engine; throttle: () clipped to [0, 1] here;
      density: () [kg/m^3]; rev_per_s: () propeller speed n [rev/s].
    """
    delta = jnp.clip(throttle, 0.0, 1.0)
    return _available_factor(prop, delta, density) * _full_power(prop, rev_per_s)


def _available_factor(prop: PropellerData, delta, density):
    """phi(delta) L(sigma): the engine's power per unit of its full-throttle sea-level power [-]."""
    sigma_k = power_law(density / SEA_LEVEL_DENSITY, prop.lapse_exponent)
    lapse = jnp.maximum((sigma_k - prop.lapse_offset) / (1.0 - prop.lapse_offset), 0.0)
    return piecewise_linear(delta, prop.throttle, prop.power_fraction) * lapse


def _full_power(prop: PropellerData, rev_per_s):
    return piecewise_linear(60.0 * prop.gear_ratio * rev_per_s, prop.engine_rpm, prop.engine_power)


def _coefficients(prop: PropellerData, rev_per_s, axial_speed):
    """(J, C_T(J), C_P(J)) at n = ``rev_per_s`` > 0 [rev/s] and axial speed V [m/s]."""
    j = axial_speed / (rev_per_s * prop.diameter)
    return (j, piecewise_linear(j, prop.advance_ratio, prop.thrust_coefficient),
            piecewise_linear(j, prop.advance_ratio, prop.power_coefficient))


def power_residual(prop: PropellerData, rev_per_s, axial_speed, available, density):
    """P(n) - P_e(n): shaft power absorbed minus the engine's [W], at n = ``rev_per_s`` > 0 [rev/s].

    ``available`` is phi(delta) L(sigma) (``_available_factor``). Zero at the steady rpm.
    """
    _, _, cp = _coefficients(prop, rev_per_s, axial_speed)
    d = prop.diameter
    absorbed = cp * density * rev_per_s**3 * d**5
    return absorbed - available * _full_power(prop, rev_per_s)


def _newton_step(prop, n, axial_speed, available, density, n_min, n_max):
    """One safeguarded Newton step on ``power_residual`` in n, and the slope it used.

    The slope is max(h'(n), 2 |h| / n): a plain Newton step where h rises
    steeply enough, else a step of n / 2 in the direction the rpm would move
    (down where the propeller absorbs more than the engine gives). It keeps
    each step within half of n, and steps away from an unstable balance
    (h' < 0: a propeller absorbing less at higher rpm). The result is held
    to [n_min, n_max].
    """
    h, dh = jax.jvp(lambda x: power_residual(prop, x, axial_speed, available, density), (n,), (jnp.ones_like(n),))
    slope = jnp.maximum(dh, 2.0 * jnp.abs(h) / n)
    ok = slope > 0.0
    step = jnp.where(ok, h / jnp.where(ok, slope, 1.0), 0.0)  # slope 0 only where h = 0
    return jnp.clip(n - step, n_min, n_max), slope


def solve_rpm(prop: PropellerData, throttle, density, axial_speed):
    """The steady propeller speed n [rev/s]: the root of P(n) = P_e(n) in the engine's rpm range.

    ``prop.newton_steps`` safeguarded Newton steps (``_newton_step``) from the
    top of the range, on values alone (``lax.stop_gradient``), then one more
    whose slope is held constant. That last step gives the value one more
    Newton update and the derivative of the implicit function theorem,
    dn/dtheta = -(dh/dtheta) / (dh/dn) at the solution, exactly, whatever the
    number of steps (0 where the rpm is held at a limit of its range).

    From above on a residual that is convex in n (n^3 C_P(V / (n D)) with C_P
    falling in J, an engine power concave or linear in rpm), Newton descends
    monotonically; 8 steps reach float64 round-off on the c172p's tables
    (tests/test_propulsion.py). Finite for any V (negative V: J < 0 reads the
    tables' first values) and density >= 0.

    Args:
      prop: the propeller; throttle: () [0, 1] (clipped here); density: () [kg/m^3];
      axial_speed: () V along the thrust axis [m/s].
    Returns:
      () n [rev/s].
    """
    n_min, n_max = prop.rpm_range
    args = (throttle, density, axial_speed)
    frozen_prop, (delta, rho, v) = jax.lax.stop_gradient((prop, args))
    available = _available_factor(frozen_prop, jnp.clip(delta, 0.0, 1.0), rho)
    lo, hi = jax.lax.stop_gradient((n_min, n_max))
    n = jax.lax.fori_loop(0, prop.newton_steps,
                          lambda _, x: _newton_step(frozen_prop, x, v, available, rho, lo, hi)[0], hi + 0.0 * v)
    _, slope = _newton_step(frozen_prop, n, v, available, rho, lo, hi)
    slope = jax.lax.stop_gradient(slope)
    h = power_residual(prop, n, axial_speed, _available_factor(prop, jnp.clip(throttle, 0.0, 1.0), density),
                       density)
    ok = slope > 0.0
    return jnp.clip(n - jnp.where(ok, h / jnp.where(ok, slope, 1.0), 0.0), n_min, n_max)


def propeller_state(prop: PropellerData, throttle, density, axial_speed) -> PropellerState:
    """rpm, thrust, torque, power and efficiency of the table propeller (one aircraft).

    Args:
      prop: ``Aircraft.propeller``; throttle: () [0, 1]; density: () [kg/m^3];
      axial_speed: () V, the airspeed along the thrust axis at the propeller
        [m/s] (``propeller_loads`` computes it from the body air velocity).
    Returns:
      ``PropellerState``.
    """
    n = solve_rpm(prop, throttle, density, axial_speed)
    j, ct, cp = _coefficients(prop, n, axial_speed)
    d = prop.diameter
    thrust = ct * density * n * n * d**4
    torque = cp * density * n * n * d**5 / _TWO_PI
    power = torque * _TWO_PI * n
    positive = cp > 0.0
    efficiency = jnp.where(positive, j * ct / jnp.where(positive, cp, 1.0), 0.0)
    p_e = engine_power(prop, throttle, density, n)
    return PropellerState(rpm=60.0 * n, engine_rpm=60.0 * prop.gear_ratio * n, advance_ratio=j,
                          thrust_coefficient=ct, power_coefficient=cp, thrust=thrust, torque=torque, power=power,
                          engine_power=p_e, efficiency=efficiency, axial_speed=axial_speed)


def thrust_arm(aircraft: Aircraft, cg_offset=None) -> m.Vec | None:
    """The propeller's position relative to the CG, body frame, 3-tuple [m]; None without a position.

    ``cg_offset``: a dispersion's CG displacement (3,) or 3-tuple [m], or None.
    """
    prop = aircraft.propeller
    if prop is None or prop.position is None:
        return None
    arm = tuple(prop.position[i] - aircraft.cg[i] for i in range(3))
    if cg_offset is not None:
        arm = tuple(a - cg_offset[i] for i, a in enumerate(arm))
    return arm


def propeller_loads(aircraft: Aircraft, v_air: m.Vec, omega: m.Vec, throttle, density, cg_offset=None,
                    thrust_scale=None):
    """Force and moment of the table propeller on the airframe, body frame, and its state.

        F = T d
        M = r x F  -  sense Q d  -  omega x h,     h = sense I_p (2 pi n) d

    with d the thrust axis, r the propeller's position relative to the CG
    (``thrust_arm``; zero without a position), Q the torque the propeller
    absorbs (the reaction of the engine's torque on it), h the propeller's
    angular momentum relative to the airframe (a constant-speed rotor:
    d(I omega)/dt + omega x (I omega) = M - omega x h). The axial speed is
    V = (v_air + omega x r) . d (JSBSim's FGPropeller: Stevens & Lewis eq. 8.2-1).

    Args:
      aircraft: one aircraft with ``propeller`` set.
      v_air: body air velocity of the CG, 3-tuple [m/s]; omega: body rates (p, q, r) [rad/s].
      throttle: () [0, 1]; density: () [kg/m^3].
      cg_offset: a dispersion's CG displacement [m] or None; thrust_scale: () factor on T or None.
    Returns:
      force: 3-tuple [N]; moment: 3-tuple about the CG [N m]; state: ``PropellerState``.
    """
    prop = aircraft.propeller
    d = tuple(prop.direction[i] for i in range(3))
    arm = thrust_arm(aircraft, cg_offset)
    v = v_air if arm is None else m.add(v_air, m.cross(omega, arm))
    state = propeller_state(prop, throttle, density, m.dot(v, d))
    thrust = state.thrust if thrust_scale is None else state.thrust * thrust_scale
    force = m.scale(thrust, d)
    h = m.scale(prop.sense * prop.inertia * _TWO_PI * state.rpm / 60.0, d)
    moment = m.add(m.scale(-prop.sense * state.torque, d), m.scale(-1.0, m.cross(omega, h)))
    if arm is not None:
        moment = m.add(moment, m.cross(arm, force))
    return force, moment, state


def aircraft_propeller_state(aircraft: Aircraft, v_air, omega, throttle, density, dispersion=None):
    """``PropellerState`` of the aircraft's table propeller in a flight condition (one aircraft).

    Args:
      aircraft: one aircraft with ``propeller`` set; v_air: body air velocity of
        the CG, (3,) or 3-tuple [m/s]; omega: body rates (3,) or 3-tuple [rad/s];
      throttle: () [0, 1]; density: () [kg/m^3]; dispersion: a lane's
        ``Dispersion`` (its CG offset moves the propeller's arm) or None.
    Raises:
      ValueError: the aircraft has no table propeller.
    """
    if aircraft.propeller is None:
        raise ValueError(f"aircraft {aircraft.name!r} has no table propeller ([propulsion.propeller])")
    cg_offset = None if dispersion is None else dispersion.cg_offset
    return propeller_loads(aircraft, _as_tuple(v_air), _as_tuple(omega), throttle, density, cg_offset)[2]


def _as_tuple(x) -> m.Vec:
    return tuple(x) if isinstance(x, tuple) else m.unstack(jnp.asarray(x))

"""Aerodynamic and propulsive loads of an element-based aircraft (the seed's method).

Per element e, in the body frame:
  1. local air velocity  v_e = v_air + omega x r_e  (r_e from the CG);
  2. normal n_e and chord c_e from incidence and dihedral, rotated by the
     controls that turn the element (the seed's fin);
  3. angle of attack  alpha_e = atan2(-v_e . n_e, v_e . c_e), the angle of the
     flow in the element's (chord, normal) plane, in (-180, 180] deg. With no
     spanwise flow this is the seed's asin(d . n) (d = -v/|v|, the drag
     direction); unlike it, it tells forward from reverse flow. The seed's
     own angle, asin(d . n) in [-90, 90] deg, is ``Aircraft.angle_of_attack
     = "seed"`` (``jf.bourg("seed")``); it differs as soon as the flow has a
     spanwise component (sideslip on a wing, angle of attack on the fin);
  4. C_L, C_D from the element's table at alpha_e and its flap deflection
     (finite-wing coefficients for elements with an aspect ratio:
     ``jaxflight.core.tables``);
  5. drag along d, lift along the component of n_e normal to d (the seed's
     (d x n) x d), both scaled by q S = 0.5 rho |v_e|^2 S;
  6. moment r_e x F_e about the CG.
Thrust (``thrust_force``: the seed's constant-thrust engine and/or a
propeller, ``propeller_thrust``) acts along body +x through the CG. Gravity is added in the world frame
by ``jaxflight.sim.loads``.

Values and gradients are finite at zero airspeed, with the flow along an
element's normal, and in reverse or inverted flight (double-where guards).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.environment.atmosphere import SEA_LEVEL_DENSITY
from jaxflight.core.state import Controls
from jaxflight.core.tables import element_coefficients

_RAD2DEG = 180.0 / math.pi
_TINY_SPEED2 = 1e-12  # [m^2/s^2] below this an element feels no air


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


def body_loads(aircraft: Aircraft, v_air: m.Vec, omega: m.Vec, controls: Controls, density):
    """Aerodynamic plus thrust force and moment in the body frame, for one aircraft.

    Args:
      aircraft: one aircraft (E elements).
      v_air: body-frame velocity of the CG relative to the air, 3-tuple of () [m/s].
      omega: body angular velocity (p, q, r), 3-tuple of () [rad/s].
      controls: pilot controls (clipped here).
      density: () air density [kg/m^3].
    Returns:
      force: 3-tuple, body frame, aerodynamic + thrust [N];
      moment: 3-tuple, body frame, about the CG [N m];
      stall: () bool, any stall-watched element beyond its critical angle;
      alpha_deg: list of E () angles of attack [deg].
    """
    u = clipped_controls(controls)
    surfaces = (u.aileron, u.elevator, u.rudder, u.flap)
    normal0, chord0 = aircraft.element_axes()
    force = (thrust_force(aircraft, u.throttle, density, v_air[0]), 0.0, 0.0)
    seed_angle = aircraft.angle_of_attack == "seed"
    moment = (0.0, 0.0, 0.0)
    stall = jnp.asarray(False)
    alphas = []
    for e in range(aircraft.num_elements):
        r = m.unstack(aircraft.r[e])
        v = m.add(v_air, m.cross(omega, r))
        turn = sum(aircraft.incidence_mix[e, j] * surfaces[j] for j in range(len(surfaces)))
        cos_t, sin_t = jnp.cos(turn), jnp.sin(turn)
        n0, c0 = m.unstack(normal0[e]), m.unstack(chord0[e])
        n = m.add(m.scale(cos_t, n0), m.scale(sin_t, c0))
        c = m.add(m.scale(cos_t, c0), m.scale(-sin_t, n0))

        un, uc, v2 = m.dot(v, n), m.dot(v, c), m.dot(v, v)
        flow_n, flow_c = un, uc  # the flow's components whose angle is the angle of attack
        if seed_angle:
            # the seed's asin(d . n), d = -v/|v|: the angle of (sqrt(V^2 - (v.n)^2), -v.n) / V
            has_v = v2 > _TINY_SPEED2
            inv_speed = jnp.where(has_v, m.rsqrt(jnp.where(has_v, v2, 1.0)), 0.0)
            span2 = jnp.maximum(v2 - un * un, 0.0)
            has_span = span2 > 0.0
            along = jnp.where(has_span, span2 * m.rsqrt(jnp.where(has_span, span2, 1.0)), 0.0)
            flow_n, flow_c = un * inv_speed, jnp.where(has_v, along * inv_speed, 1.0)
        # Direction of the flow in the element's (chord, normal) plane. Below the loads' threshold
        # the components are scaled up first (2^40), so that the reported angle stays the true
        # atan2 down to ~1e-30 m/s at the price of a select, not of a second square root.
        has_plane = flow_n * flow_n + flow_c * flow_c > _TINY_SPEED2
        scale = jnp.where(has_plane, 1.0, 2.0**40)
        un_s, uc_s = flow_n * scale, flow_c * scale
        plane2 = un_s * un_s + uc_s * uc_s
        nonzero = plane2 > 0.0
        inv_plane = jnp.where(nonzero, m.rsqrt(jnp.where(nonzero, plane2, 1.0)), 0.0)
        sin_dir, cos_dir = -un_s * inv_plane, jnp.where(nonzero, uc_s * inv_plane, 1.0)
        alpha = m.unit_angle(sin_dir, cos_dir, -flow_n, flow_c) * _RAD2DEG
        sin_a, cos_a = jnp.where(has_plane, sin_dir, 0.0), jnp.where(has_plane, cos_dir, 1.0)
        alphas.append(alpha)

        deflection = sum(aircraft.deflection_mix[e, j] * surfaces[j] for j in range(len(surfaces)))
        cl, cd = element_coefficients(alpha, sin_a, cos_a, deflection, aircraft.tables, e)

        has_v = v2 > _TINY_SPEED2
        speed = jnp.where(has_v, v2 * m.rsqrt(jnp.where(has_v, v2, 1.0)), 0.0)
        # |V^2 n - (v.n) v| = V * w with w^2 = V^2 - (v.n)^2; dividing by w makes its length V.
        w2 = v2 - un * un
        has_w = w2 > _TINY_SPEED2
        inv_w = jnp.where(has_w, m.rsqrt(jnp.where(has_w, w2, 1.0)), 0.0)
        half_rho_s_v = 0.5 * density * aircraft.area[e] * speed
        lift_scale = half_rho_s_v * cl * inv_w
        drag_scale = half_rho_s_v * cd
        f = tuple(lift_scale * (v2 * n[i] - un * v[i]) - drag_scale * v[i] for i in range(3))
        force = m.add(force, f)
        moment = m.add(moment, m.cross(r, f))

        lo, hi = aircraft.stall_alpha[e, 0], aircraft.stall_alpha[e, 1]
        beyond = (alpha > hi) | (alpha < lo)
        stall = stall | ((aircraft.stall_check[e] > 0.5) & beyond & (speed > 0.0))
        if (e + 1) % _ELEMENTS_PER_KERNEL == 0 or e + 1 == aircraft.num_elements:
            force, moment, stall, alphas = _materialize_loads(force, moment, stall, alphas)
    return force, moment, stall, alphas


# Elements per XLA kernel. Each group's partial sums (and angles, stall flag) are computed in
# one kernel (``_math.materialize``; XLA drops outputs nobody uses). One kernel for all eight
# elements of the seed's plane ran out of vector registers (a third of its instructions were
# spills); kernels of 4 elements were fastest on AVX-512 and AVX2 (30 -> 37 M steps/s on one
# core, 3 and 5 slower), and the extra pass over memory costs less than the spills did.
_ELEMENTS_PER_KERNEL = 4


def _materialize_loads(force, moment, stall, alphas):
    dtype = jnp.result_type(*force, *moment)
    out = m.materialize(*force, *moment, *alphas, stall.astype(dtype))
    return out[0:3], out[3:6], out[-1] > 0.5, list(out[6:-1])

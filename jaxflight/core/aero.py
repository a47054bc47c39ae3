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
propeller, ``propeller_thrust``) acts along body +x through the CG. Gravity
is added in the world frame by ``jaxflight.core.stepping.loads``.

Values and gradients are finite at zero airspeed, with the flow along an
element's normal, and in reverse or inverted flight (double-where guards).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name
from jax.custom_derivatives import SymbolicZero

from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.pytree import pytree_dataclass, static_field
from jaxflight.core.dispersion import Dispersion, element_entry
from jaxflight.core.atmosphere import SEA_LEVEL_DENSITY
from jaxflight.core.state import Controls
from jaxflight.core.tables import TableArrays, coefficients, lifting_line_terms

_RAD2DEG = 180.0 / math.pi
#: Name of the body loads (force, moment) for ``jax.checkpoint`` policies.
LOADS_NAME = "jaxflight_body_loads"
#: ``Dispersion`` fields that change an element's coefficient table values.
COEFFICIENT_FIELDS = ("cl_scale", "cl_offset", "cd_scale", "cd_offset")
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


@pytree_dataclass
class ElementParams:
    """What the element loads read of each element; leaves (E, ...) for all elements, (...) for one.

    Built by ``element_params`` from an ``Aircraft`` and a lane's
    ``Dispersion``. One element's data is ``element_view(params, e)`` (static
    e); the vectorised formulation (``vectorised_element_sum``) maps over the
    leading axis (``vectorisable`` first). To add a per-element input, add a
    field here, fill it in ``element_params`` and read it in
    ``element_kinematics`` / ``element_aero``: the unrolled forward kernel
    and the derivative rule both follow; a parameter with a tangent takes the
    rule's generic path.

    Fields:
      r: (E, 3) position relative to the nominal CG, body frame [m].
      normal0, chord0: (E, 3) unit normal and chord direction before any
        control rotation, body frame.
      incidence_mix: (E, 4) rotation per unit control [rad]; deflection_mix: (E, 4).
      area: (E,) [m^2].
      table: ``TableArrays`` rows of the element.
      stall_alpha: (E, 2) [deg]; stall_check: (E,) 1.0 for stall-watched elements.
      lifting_line: ``tables.lifting_line_terms(table)``, computed once for all
        elements (a tuple of (E,), (E,), (E, 3)).
      cl_scale, cl_offset, cd_scale, cd_offset, incidence_offset: the lane's
        per-element dispersion (``jaxflight.core.dispersion``): (E,) arrays,
        tuples of E entries (None or a neutral Python float: not dispersed),
        or None.
      cg_offset: the lane's CG displacement (3-tuple or (3,), body frame [m])
        or None; the same for every element (not indexed).
      seed_angle (static): the seed's angle of attack asin(d . n) instead of
        the flow-plane angle (``Aircraft.angle_of_attack == "seed"``).
      kernel (static): how the value is computed, "unrolled" (the element
        loop unrolled into a few fused kernels: the fastest step) or
        "vectorised" (the (E,)-array formulation: a smaller program, faster to
        compile; trim's solver uses it). The derivative is the same either way.
      control_terms (static): ``Aircraft.control_pattern``, the controls with
        nonzero mix entries (per element; one element's view: its pair), or
        None (every entry). The unrolled kernel builds each element's turn
        and deflection from those controls only: an element that no control
        turns skips its axis rotation (a cos and a sin per lane), one without
        a flap its table blend. The same numbers as the full mix (the
        skipped terms are exact zeros).
    """

    r: jax.Array
    normal0: jax.Array
    chord0: jax.Array
    incidence_mix: jax.Array
    deflection_mix: jax.Array
    area: jax.Array
    table: TableArrays
    stall_alpha: jax.Array
    stall_check: jax.Array
    lifting_line: Any = None
    cl_scale: Any = None
    cl_offset: Any = None
    cd_scale: Any = None
    cd_offset: Any = None
    incidence_offset: Any = None
    cg_offset: Any = None
    seed_angle: bool = static_field(default=False)
    kernel: str = static_field(default="unrolled")
    control_terms: Any = static_field(default=None)


#: ``ElementParams`` fields holding a lane's per-element dispersion.
_DISPERSION_FIELDS = ("cl_scale", "cl_offset", "cd_scale", "cd_offset", "incidence_offset")
#: ``ElementParams`` fields of the nominal aircraft, (E, ...) each.
_NOMINAL_FIELDS = ("r", "normal0", "chord0", "incidence_mix", "deflection_mix", "area", "table", "stall_alpha",
                   "stall_check", "lifting_line")


KERNELS = ("unrolled", "vectorised")


def element_params(aircraft: Aircraft, dispersion: Dispersion | None = None, kernel: str = "unrolled") -> ElementParams:
    """The per-element inputs of the loads, (E, ...) leaves, from ``aircraft`` and a lane's ``dispersion``."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel={kernel!r}: use one of {', '.join(KERNELS)}")
    normal0, chord0 = aircraft.element_axes()
    disp = {} if dispersion is None else {f: getattr(dispersion, f) for f in (*_DISPERSION_FIELDS, "cg_offset")}
    return ElementParams(r=aircraft.r, normal0=normal0, chord0=chord0, incidence_mix=aircraft.incidence_mix,
                         deflection_mix=aircraft.deflection_mix, area=aircraft.area, table=aircraft.tables,
                         stall_alpha=aircraft.stall_alpha, stall_check=aircraft.stall_check,
                         lifting_line=lifting_line_terms(aircraft.tables), seed_angle=aircraft.angle_of_attack == "seed", kernel=kernel,
                         control_terms=aircraft.control_pattern, **disp)


def element_view(params: ElementParams, e: int) -> ElementParams:
    """Element ``e`` (static) of ``params``: every per-element leaf indexed along its leading axis.

    A dispersion field of a tuple takes entry e (None or a neutral Python
    float: not dispersed, costs nothing); of an array, ``[..., e]`` (its last axis).
    """
    nominal = {f: jax.tree_util.tree_map(lambda x: x[e], getattr(params, f)) for f in _NOMINAL_FIELDS}
    terms = None if params.control_terms is None else params.control_terms[e]
    return params.replace(**nominal, **{f: element_entry(getattr(params, f), f, e) for f in _DISPERSION_FIELDS},
                          control_terms=terms)


def vectorisable(params: ElementParams) -> ElementParams:
    """``params`` with every dispersion field an (E,) array (tuples stacked, None entries neutral)."""
    def stack(name, value):
        if not isinstance(value, tuple):
            return value
        neutral = 1.0 if name.endswith("_scale") else 0.0
        return jnp.stack(jnp.broadcast_arrays(*(neutral if x is None else x for x in value)), axis=-1)

    return params.replace(**{f: stack(f, getattr(params, f)) for f in _DISPERSION_FIELDS}, control_terms=None)


def _element_axes_in(params: ElementParams) -> ElementParams:
    """``vmap`` axes over the elements for ``vectorisable(params)``: 0 (the dispersion: last), cg_offset unmapped."""
    axes = {f: jax.tree_util.tree_map(lambda _: 0, getattr(params, f)) for f in _NOMINAL_FIELDS}
    axes.update({f: jax.tree_util.tree_map(lambda x: jnp.ndim(x) - 1, getattr(params, f)) for f in _DISPERSION_FIELDS})
    axes["cg_offset"] = jax.tree_util.tree_map(lambda _: None, params.cg_offset)
    return params.replace(**axes)


def element_arms(params: ElementParams):
    """3-tuple of (E,): every element's position relative to the lane's CG (r - cg_offset), body frame [m]."""
    r = m.unstack(params.r)
    d = params.cg_offset
    return r if d is None else tuple(r[i] - d[i] for i in range(3))


def element_kinematics(el: ElementParams, v_air: m.Vec, omega: m.Vec, surfaces: tuple):
    """The local flow inputs of ONE element, linear in the flight condition.

    Returns:
      v: 3-tuple, the element's air velocity v_air + omega x r, body frame [m/s]
        (r from the lane's CG);
      turn: () rotation of its normal towards its chord by the controls and
        the lane's rigging offset [rad]; None when nothing turns it (known
        at trace time: ``control_terms``);
      deflection: () flap deflection (unclipped mix of the controls).
    """
    r = element_arms(el)
    v = m.add(v_air, m.cross(omega, r))
    if el.control_terms is None:
        turn = sum(el.incidence_mix[j] * surfaces[j] for j in range(len(surfaces)))
        deflection = sum(el.deflection_mix[j] * surfaces[j] for j in range(len(surfaces)))
    else:  # only the controls that move this element (None: no turn; 0.0: no flap)
        turn_controls, deflection_controls = el.control_terms
        turn = _mixed(el.incidence_mix, turn_controls, surfaces, None)
        deflection = _mixed(el.deflection_mix, deflection_controls, surfaces, 0.0)
    if el.incidence_offset is not None:
        turn = el.incidence_offset if turn is None else turn + el.incidence_offset
    return v, turn, deflection


def _mixed(mix, controls, surfaces, empty):
    """sum_j mix[j] surfaces[j] over the indices ``controls``, in order; ``empty`` when there are none."""
    if not controls:
        return empty
    total = mix[controls[0]] * surfaces[controls[0]]
    for j in controls[1:]:
        total = total + mix[j] * surfaces[j]
    return total


def element_aero(el: ElementParams, v: m.Vec, turn, deflection, density):
    """Aerodynamic force of ONE element from its local flow (the seed's method, steps 2-5).

    Args:
      el: one element's ``ElementParams``.
      v: 3-tuple, the element's air velocity, body frame [m/s].
      turn: () control rotation of the normal [rad], or None (no rotation); deflection: () flap deflection.
      density: () [kg/m^3].
    Returns:
      force: 3-tuple, body frame [N]; alpha: () angle of attack [deg];
      stall: () bool, stall-watched and beyond its critical angles.
    """
    n0, c0 = m.unstack(el.normal0), m.unstack(el.chord0)
    n, c = n0, c0
    if turn is not None:  # None: no rotation (cos 0 = 1, sin 0 = 0 exactly)
        # one kernel for both (else XLA recomputes them in each kernel that reads n or c)
        cos_t, sin_t = m.materialize(jnp.cos(turn), jnp.sin(turn))
        n = m.add(m.scale(cos_t, n0), m.scale(sin_t, c0))
        c = m.add(m.scale(cos_t, c0), m.scale(-sin_t, n0))

    un, uc, v2 = m.dot(v, n), m.dot(v, c), m.dot(v, v)
    flow_n, flow_c = un, uc  # the flow's components whose angle is the angle of attack
    if el.seed_angle:
        # the seed's asin(d . n), d = -v/|v|: the angle of (sqrt(V^2 - (v.n)^2), -v.n) / V
        has_v = v2 > _TINY_SPEED2
        inv_speed = jnp.where(has_v, m.rsqrt(jnp.where(has_v, v2, 1.0)), 0.0)
        span2 = m.maximum(v2 - un * un, 0.0)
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

    cl, cd = coefficients(alpha, sin_a, cos_a, deflection, el.table, cl_scale=el.cl_scale,
                          cl_offset=el.cl_offset, cd_scale=el.cd_scale, cd_offset=el.cd_offset,
                          lifting_line=el.lifting_line)

    has_v = v2 > _TINY_SPEED2
    speed = jnp.where(has_v, v2 * m.rsqrt(jnp.where(has_v, v2, 1.0)), 0.0)
    # |V^2 n - (v.n) v| = V * w with w^2 = V^2 - (v.n)^2; dividing by w makes its length V.
    w2 = v2 - un * un
    has_w = w2 > _TINY_SPEED2
    inv_w = jnp.where(has_w, m.rsqrt(jnp.where(has_w, w2, 1.0)), 0.0)
    half_rho_s_v = 0.5 * density * el.area * speed
    lift_scale = half_rho_s_v * cl * inv_w
    drag_scale = half_rho_s_v * cd
    f = tuple(lift_scale * (v2 * n[i] - un * v[i]) - drag_scale * v[i] for i in range(3))

    lo, hi = el.stall_alpha[0], el.stall_alpha[1]
    beyond = (alpha > hi) | (alpha < lo)
    stall = (el.stall_check > 0.5) & beyond & (speed > 0.0)
    return f, alpha, stall


def element_loads(el: ElementParams, v_air: m.Vec, omega: m.Vec, surfaces: tuple, density):
    """Force and moment of ONE element (the seed's per-element method; see the module docstring).

    Args:
      el: one element's ``ElementParams`` (leaves without the E axis).
      v_air: body-frame velocity of the CG relative to the air, 3-tuple [m/s].
      omega: body angular velocity, 3-tuple [rad/s].
      surfaces: clipped (aileron, elevator, rudder, flap), 4-tuple.
      density: () air density [kg/m^3].
    Returns:
      force: 3-tuple, body frame [N]; moment: 3-tuple about the CG [N m];
      alpha: () angle of attack [deg]; stall: () bool, stall-watched and beyond
      its critical angles.
    """
    v, turn, deflection = element_kinematics(el, v_air, omega, surfaces)
    f, alpha, stall = element_aero(el, v, turn, deflection, density)
    return f, m.cross(element_arms(el), f), alpha, stall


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
    surfaces = (u.aileron, u.elevator, u.rudder, u.flap)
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


# Elements per XLA kernel. Each group's partial sums (and angles, stall flag) are computed in
# one kernel (``vecmath.materialize``; XLA drops outputs nobody uses). One kernel for all eight
# elements of the seed's plane ran out of vector registers (a third of its instructions were
# spills); kernels of 4 elements were fastest on AVX-512 and AVX2 (30 -> 37 M steps/s on one
# core, 3 and 5 slower), and the extra pass over memory costs less than the spills did.
_ELEMENTS_PER_KERNEL = 4


def _materialize_loads(force, moment, stall, alphas):
    dtype = jnp.result_type(*force, *moment)
    out = m.materialize(*force, *moment, *alphas, stall.astype(dtype))
    return out[0:3], out[3:6], out[-1] > 0.5, list(out[6:-1])


def _unrolled_element_sum(params: ElementParams, v_air, omega, surfaces, density, force0):
    """The element loop unrolled (E static), summed in element order, in kernels of 4 elements."""
    num = params.area.shape[0]
    force, moment = force0, (0.0, 0.0, 0.0)
    stall = jnp.asarray(False)
    alphas = []
    for e in range(num):
        f, mo, alpha, st = element_loads(element_view(params, e), v_air, omega, surfaces, density)
        force, moment = m.add(force, f), m.add(moment, mo)
        stall = stall | st
        alphas.append(alpha)
        if (e + 1) % _ELEMENTS_PER_KERNEL == 0 or e + 1 == num:
            force, moment, stall, alphas = _materialize_loads(force, moment, stall, alphas)
    return force, moment, alphas, stall


def vectorised_element_sum(params: ElementParams, v_air, omega, surfaces, density, force0):
    """The same sums as ``summed_element_loads``, computed on (E,) arrays (``vmap`` over elements).

    The formulation the derivative rule differentiates: one graph of E-wide
    operations instead of E unrolled scalar graphs (small, and fast to compile).
    Returns (force 3-tuple, moment 3-tuple, alphas list of E (), stall () float).
    """
    return _vectorised(params, _per_element((v_air, omega, surfaces, density), params), force0)


def _per_element(condition, params: ElementParams):
    """The flight condition (v_air, omega, surfaces, density) broadcast over the E elements."""
    num = params.area.shape[0]
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (num,) + jnp.shape(x)), condition)


def sum_over_elements(*arrays):
    """Sums over the leading (element) axis of several (E, ...) arrays, in one kernel (``vecmath.sum_along``)."""
    return m.sum_along(0, *arrays)


def _vectorised(params: ElementParams, condition_e, force0):
    params = vectorisable(params)
    f, mo, alpha, st = jax.vmap(element_loads, in_axes=(_element_axes_in(params), 0, 0, 0, 0))(params, *condition_e)
    # Per-element results computed in one kernel, which the sums over the elements read (else
    # each of the six sums recomputes all the per-element aerodynamics).
    dtype = jnp.result_type(*f)
    out = m.materialize(*f, *mo, alpha, st.astype(dtype))
    sums = sum_over_elements(*out[:6])
    force = tuple(f0 + fi for f0, fi in zip(force0, sums[:3]))
    return force, sums[3:6], [out[6][e] for e in range(params.area.shape[0])], jnp.max(out[7], axis=0)


@jax.custom_jvp
def summed_element_loads(params: ElementParams, v_air, omega, surfaces, density, force0):
    """Sum of ``element_loads`` over all elements, plus ``force0`` (thrust).

    Args:
      params: ``ElementParams`` with leading axis E.
      v_air, omega: 3-tuples [m/s], [rad/s]; surfaces: 4-tuple (clipped);
      density: () [kg/m^3]; force0: 3-tuple added to the force [N].
    Returns:
      force (3-tuple) [N], moment (3-tuple) [N m], alphas (list of E () [deg]),
      stall (() float: 1.0 if any stall-watched element is beyond its critical angle).

    The value is the unrolled kernel. The derivative (a custom JVP, so forward
    and reverse mode) comes from the element-vectorised formulation
    (``vectorised_element_sum``), and so does the value under differentiation
    (equal to rounding). Two paths, chosen at trace time by which inputs carry
    a tangent:

    * only the flight condition (v_air, omega, surfaces, density; the rollout
      and trim case): the Jacobian of the force and moment with respect to the
      condition, (6, up to 11), assembled from each element's Jacobian with
      respect to its local flow (``element_aero`` by forward mode in at most 6
      directions) and summed over the elements; the tangent is that matrix
      times the condition's tangent. Reverse mode transposes only that small
      product; forward mode with many tangents (``jacfwd``) reuses the matrix;
    * any element parameter (fitting): ``jax.jvp`` of the vectorised formulation.
    """
    if params.kernel == "vectorised":
        return vectorised_element_sum(params, v_air, omega, surfaces, density, force0)
    out = _unrolled_element_sum(params, v_air, omega, surfaces, density, force0)
    dtype = jnp.result_type(*out[0], *out[1])
    return out[0], out[1], out[2], out[3].astype(dtype)




def _is_zero(t) -> bool:
    return isinstance(t, SymbolicZero)


def _instantiate(t, like):
    return jnp.zeros(jnp.shape(like), jnp.result_type(like)) if _is_zero(t) else jnp.asarray(t, jnp.result_type(like))


def _summed_element_loads_jvp(primals, tangents):
    params, v_air, omega, surfaces, density, force0 = primals
    t_params, t_v, t_w, t_s, t_rho, t_f0 = tangents
    condition_t = (t_v, t_w, t_s, t_rho)
    has = lambda tree: any(not _is_zero(t) for t in jax.tree_util.tree_leaves(tree, is_leaf=_is_zero))
    if has(t_params):
        return _generic_jvp(primals, tangents)
    if not has(condition_t):
        out = summed_element_loads(*primals)
        zeros = jax.tree_util.tree_map(jnp.zeros_like, out)
        return out, (tuple(_instantiate(t, f) for t, f in zip(t_f0, out[0])), *zeros[1:])
    return _condition_jvp(params, (v_air, omega, surfaces, density), force0, condition_t, t_f0)


def _generic_jvp(primals, tangents):
    """``jax.jvp`` of the vectorised formulation, restricted to the inputs that carry a tangent."""
    params, v_air, omega, surfaces, density, force0 = primals
    t_params, t_v, t_w, t_s, t_rho, t_f0 = tangents
    condition_e = _per_element((v_air, omega, surfaces, density), params)
    t_params = _vectorisable_tangent(params, t_params)
    params = vectorisable(params)
    leaves, tree = jax.tree_util.tree_flatten((params, condition_e, force0))
    # tangents of the broadcast condition: broadcast likewise (symbolic zeros stay zero)
    t_condition = jax.tree_util.tree_map(lambda t, x: t if _is_zero(t) else jnp.broadcast_to(t, x.shape),
                                         (t_v, t_w, t_s, t_rho), condition_e, is_leaf=_is_zero)
    t_leaves = jax.tree_util.tree_leaves((t_params, t_condition, t_f0), is_leaf=_is_zero)
    active = [i for i, t in enumerate(t_leaves) if not _is_zero(t)]

    def restricted(*values):
        full = list(leaves)
        for i, v in zip(active, values):
            full[i] = v
        return _vectorised(*jax.tree_util.tree_unflatten(tree, full))

    primal, tangent = jax.jvp(restricted, tuple(leaves[i] for i in active),
                              tuple(_instantiate(t_leaves[i], leaves[i]) for i in active))
    stall = jax.lax.stop_gradient(primal[3])
    return (*primal[:3], stall), (*tangent[:3], jnp.zeros_like(stall))


def _vectorisable_tangent(params: ElementParams, t_params: ElementParams) -> ElementParams:
    """The tangent of ``vectorisable(params)``: tuple dispersion fields stacked (zeros where none)."""
    def stack(name, value, t):
        if not isinstance(value, tuple):
            return t
        like = getattr(vectorisable(params), name)
        entries = [None if x is None or ti is None or _is_zero(ti) else ti for x, ti in zip(value, t)]
        if all(x is None for x in entries):
            return SymbolicZero(jax.core.ShapedArray(jnp.shape(like), jnp.result_type(like)))
        zero = jnp.zeros(jnp.shape(like)[:-1], jnp.result_type(like))
        return jnp.stack(jnp.broadcast_arrays(*(zero if x is None else x for x in entries)), axis=-1)

    return t_params.replace(**{f: stack(f, getattr(params, f), getattr(t_params, f)) for f in _DISPERSION_FIELDS})


def _local_jacobian(el: ElementParams, condition):
    """One element: its force and angle, and their derivatives along each local direction.

    Local directions: the three components of the element's air velocity,
    its control rotation ``turn`` and flap deflection, the density. The
    velocity components and the deflection each take one ``jax.jvp`` of
    ``element_aero`` with only that input varied (only the operations that
    depend on it are differentiated; XLA shares the value between them). The
    other two follow from identities of the element model, exact for any flow:

    * the force is linear in the density and the angle does not depend on it:
      f = rho f1 with f1 the force at unit density, so df/drho = f1;
    * a control rotation turns the element's normal and chord about
      a = n0 x c0 (n' = c, c' = -n: a rotation, since n0 and c0 are
      orthonormal, ``Aircraft.element_axes``), and the element model is
      rotation-equivariant (it reads the flow through v.n, v.c and |v|, and
      builds the force from n and v): f(v, R n, R c) = R f(R^T v, n, c).
      Differentiating at R = I: df/dturn = a x f - J_v (a x v) and
      dalpha/dturn = -grad_v alpha . (a x v).

    Returns (f 3-tuple, alpha, stall, columns): columns is a list of
    (df 3-tuple, dalpha) in the order v_x, v_y, v_z, turn, deflection, density.
    """
    v_air, omega, surfaces, density = condition
    v, turn, deflection = element_kinematics(el, v_air, omega, surfaces)
    dtype = jnp.result_type(*v, turn, density)
    unit = jnp.ones((), dtype)
    inputs = [*v, jnp.asarray(turn, dtype), jnp.asarray(deflection, dtype)]

    def at_unit_density(k, x):
        f, alpha, _ = element_aero(el, *_with(inputs, k, x), unit)
        return f, alpha

    def column(k):  # d(f, alpha)/d inputs[k] at the actual density
        df, d_alpha = jax.jvp(functools.partial(at_unit_density, k), (inputs[k],), (jnp.ones_like(inputs[k]),))[1]
        return m.scale(density, df), d_alpha

    f1, alpha, stall = element_aero(el, tuple(inputs[:3]), inputs[3], inputs[4], unit)
    f = m.scale(density, f1)
    dv = [column(k) for k in range(3)]
    axis = m.cross(m.unstack(el.normal0), m.unstack(el.chord0))
    w = m.cross(axis, v)  # the rate of the element's air velocity, in its own axes, as the element turns
    d_turn = (tuple(a_f - sum(dv[k][0][i] * w[k] for k in range(3)) for i, a_f in enumerate(m.cross(axis, f))),
              -sum(dv[k][1] * w[k] for k in range(3)))
    return f, alpha, stall, [*dv, d_turn, column(4), (f1, jnp.zeros_like(alpha))]


def _with(inputs, k, x):
    """(v 3-tuple, turn, deflection) from ``inputs`` with entry k replaced by x."""
    x_all = [*inputs[:k], x, *inputs[k + 1:]]
    return tuple(x_all[:3]), x_all[3], x_all[4]


@jax.jit
def _element_jacobians(params: ElementParams, condition):
    """``_local_jacobian`` of every element ((E,) arrays; ``params`` from ``vectorisable``).

    Jitted so that its jaxpr is traced once per shape and reused by every
    trace of the rule: a scan's JVP traces its body twice (its fixed point on
    which carries have tangents), and the rule's tracing is most of a gradient's.
    """
    return jax.vmap(_local_jacobian, in_axes=(_element_axes_in(params), None))(params, condition)


@jax.jit
def _unrolled_value(params: ElementParams, v_air, omega, surfaces, density, force0):
    """``summed_element_loads``'s value by the unrolled kernel (jitted, as ``_element_jacobians``)."""
    return summed_element_loads(params, v_air, omega, surfaces, density, force0)


def _condition_jvp(params: ElementParams, condition, force0, condition_t, t_f0):
    """The JVP through each element's Jacobian with respect to its local flow (see ``summed_element_loads``).

    Per element e (all elements at once, (E,) arrays), the local tangents are
    linear in the condition's: dv_e = dv + domega x r_e, dturn_e = sum_j
    incidence_mix[e, j] ds_j, ddeflection_e likewise, drho; then
    df_e = J_e (dv_e, dturn_e, ddeflection_e, drho), dm_e = r_e x df_e, and
    the force and moment tangents are their sums over the elements (one
    ``sum_along``). In reverse mode the transpose is as small: the
    cotangents of the E copies of the condition (``spread``) are summed in
    one kernel. Every column is computed even where a condition input has no
    tangent (a zero is instantiated): the rule then traces the same program
    in every pass of a scan's fixed point (``_element_jacobians``' cache), and
    an unused column costs little (the turn and density ones are identities).
    """
    num = params.area.shape[0]
    params = vectorisable(params)
    f, alpha, stall, columns = _element_jacobians(params, condition)
    dtype = jnp.result_type(*f)
    # every per-element value in one kernel (the Jacobian is read by the tangent below)
    flat = m.materialize(*[*f, alpha, stall.astype(dtype)] + [c for df, da in columns for c in (*df, da)])
    f, alpha, stall = flat[0:3], flat[3], flat[4]
    dv_x, dv_y, dv_z, dturn, ddefl, drho = [(flat[5 + 4 * k:8 + 4 * k], flat[8 + 4 * k]) for k in range(6)]

    # The value is the unrolled kernel's: the forward pass of a gradient runs at the speed of the
    # plain step (the vectorised value cost 31 against 7.5 us per step at N = 256). With the
    # vectorised kernel the value comes from the pieces computed here already.
    if params.kernel == "unrolled":
        force, moment, alphas, stall_out = _unrolled_value(params, *condition, force0)
    else:
        r = element_arms(params)
        sums = sum_over_elements(*f, *m.cross(r, f))
        force, moment = tuple(f0 + s for f0, s in zip(force0, sums[:3])), sums[3:6]
        alphas, stall_out = [alpha[e] for e in range(num)], jnp.max(stall, axis=0)

    # the tangent: v_air (3), omega (3), surfaces (4), density, copied to the E elements
    t_v, t_w, t_s, t_rho = condition_t
    t_in = [_instantiate(t, x) for t, x in zip((*t_v, *t_w, *t_s, t_rho), (*condition[0], *condition[1],
                                                                           *condition[2], condition[3]))]
    t_e = m.spread(num, *t_in)
    r = element_arms(params)
    dve = m.add(tuple(t_e[0:3]), m.cross(tuple(t_e[3:6]), r))
    ds = t_e[6:10]
    d_turn = sum(params.incidence_mix[:, j] * ds[j] for j in range(len(ds)))
    d_defl = sum(params.deflection_mix[:, j] * ds[j] for j in range(len(ds)))
    local_t = [(dv_x, dve[0]), (dv_y, dve[1]), (dv_z, dve[2]), (dturn, d_turn), (ddefl, d_defl), (drho, t_e[10])]
    d_f = tuple(sum(col[0][c] * t for col, t in local_t) for c in range(3))
    d_alpha = sum(col[1] * t for col, t in local_t)
    d_sums = sum_over_elements(*d_f, *m.cross(r, d_f))
    d_force = tuple(_instantiate(t, fc) + d for t, fc, d in zip(t_f0, force, d_sums[:3]))
    d_moment = tuple(d_sums[3:6])
    d_alphas = [d_alpha[e] for e in range(num)]
    stall_out = jax.lax.stop_gradient(stall_out)
    return (force, moment, alphas, stall_out), (d_force, d_moment, d_alphas, jnp.zeros_like(stall_out))


summed_element_loads.defjvp(_summed_element_loads_jvp, symbolic_zeros=True)

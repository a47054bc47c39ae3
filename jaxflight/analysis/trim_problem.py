"""The trim problem: unknowns, their bounded parametrisation, the residual, one point.

Part of the trim (``jaxflight.analysis.trimming`` is the entry point; the
solvers are ``trim_solvers``). See ``trimming``'s module docstring for the
equations: seven unknowns x = (alpha, beta, throttle, elevator, aileron,
rudder, t), seven residual components (the body accelerations relative to a
steady turn and the lateral specific force), and the smooth tanh
reparametrisation x(z) of the bounded unknowns.

An aircraft's lag states (``State.lag``: the downwash at the tail) are not
unknowns: the residual evaluates the state with their steady values,
eps = (d eps / d alpha) alpha_w, an explicit function of the unknowns alpha
(and of nothing the loads compute), where d eps / dt = 0 exactly
(``jaxflight.core.downwash``). The implicit derivative of the trim is that of
the same seven equations.

Everything here is written for ONE point (batch with ``jax.vmap``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core import downwash, status
from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA, STANDARD_GRAVITY
from jaxflight.core.dynamics import Flat, derivative
from jaxflight.core.pytree import pytree_dataclass
from jaxflight.core.state import Controls, State, quaternion_from_euler
from jaxflight.core.status import describe_trim
from jaxflight.core.stepping import CALM

#: Names of the seven unknowns (physical values) and of the seven residual components.
UNKNOWNS = ("alpha", "beta", "throttle", "elevator", "aileron", "rudder", "turn")
RESIDUALS = ("u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot", "lateral_specific_force")
MODES = ("bank", "turn_rate")

BETA_MAX = math.radians(45.0)
BANK_MAX = math.radians(80.0)
SATURATED = 1.0 - 1e-3  # |tanh z| beyond this counts as "at the bound" for a lane that did not converge
_ALPHA_FALLBACK = (math.radians(-15.0), math.radians(15.0))  # no stall-watched element


@pytree_dataclass
class TrimConditions:
    """Flight condition of one trim point (or of a batch, leaves of one shape).

    Attributes:
      airspeed: true airspeed [m/s] (calm air: also the ground speed).
      altitude: [m], world z.
      flight_path_angle: gamma [rad], positive climbing.
      bank_angle: phi [rad], positive right wing down ("bank" mode; in
        "turn_rate" mode it is unknown and this field is ignored).
      turn_rate: Omega [rad/s] about the vertical, positive turning right
        (heading increasing) ("turn_rate" mode; ignored in "bank" mode).
      flap: flap setting [-1, 1], held (not solved for).
      gravity: [m/s^2].
    """

    airspeed: jax.Array
    altitude: jax.Array
    flight_path_angle: jax.Array
    bank_angle: jax.Array
    turn_rate: jax.Array
    flap: jax.Array
    gravity: jax.Array


@pytree_dataclass
class TrimResult:
    """Trim solutions, batched like the inputs (shape S; leaves (S,) or (S, k)).

    Attributes:
      state: ``State`` at the trim point: position (S, 3) = (0, 0, altitude) [m],
        velocity (S, 3) world [m/s], quaternion (S, 4) body -> world (heading 0),
        angular_velocity (S, 3) body [rad/s], status (S,) zeros.
      controls: ``Controls`` (S,) each: throttle, aileron, elevator, rudder, flap.
      status: (S,) int32 ``TRIM_*`` code.
      limits: (S,) int32 ``LIMIT_*`` bits of the bounds hit (0 unless infeasible).
      residual: (S,) max |r| over the 7 residual components [m/s^2, rad/s^2].
      residual_vector: (S, 7) the residual, components as in ``RESIDUALS``.
      iterations: (S,) int32 solver iterations used.
      alpha: (S,) body angle of attack [rad]; beta: (S,) sideslip [rad], positive
        wind from the right.
      pitch: (S,) pitch angle theta [rad]; bank_angle: (S,) phi [rad];
        turn_rate: (S,) [rad/s] about the vertical, positive right.
      airspeed, altitude, flight_path_angle: (S,) the condition [m/s, m, rad].
      load_factor: (S,) lift / weight: the aero + thrust force normal to the flight
        path over the weight, signed by its body-z component (1 / cos(bank) in
        a level coordinated turn, cos(gamma) in a straight climb).
      thrust: (S,) [N]; stall: (S,) bool, a stall-watched element past its critical angle.
      z: (S, 7) the solver's free variables (for warm starts: ``initial_guess=result.z``).
    """

    state: State
    controls: Controls
    status: jax.Array
    limits: jax.Array
    residual: jax.Array
    residual_vector: jax.Array
    iterations: jax.Array
    alpha: jax.Array
    beta: jax.Array
    pitch: jax.Array
    bank_angle: jax.Array
    turn_rate: jax.Array
    airspeed: jax.Array
    altitude: jax.Array
    flight_path_angle: jax.Array
    load_factor: jax.Array
    thrust: jax.Array
    stall: jax.Array
    z: jax.Array

    @property
    def shape(self) -> tuple:
        """The batch shape S."""
        return tuple(np.shape(self.status))

    @property
    def converged(self) -> jax.Array:
        """(S,) bool, ``status == TRIM_CONVERGED``."""
        return self.status == status.TRIM_STATUS.converged.value

    def point(self, index) -> TrimResult:
        """One point (or a sub-batch) of a batched result: every leaf indexed by ``index``."""
        return jax.tree_util.tree_map(lambda x: x[index], self)

    def describe(self) -> np.ndarray:
        """(S,) strings: "converged", "max_iterations", "nonfinite" or "infeasible: stall, ..."."""
        return describe_status(self.status, self.limits)


def describe_status(status, limits) -> np.ndarray:
    """Human-readable status of each lane, e.g. ``"infeasible: stall, elevator_full_up"``
    (``jaxflight.core.status.describe_trim``)."""
    return describe_trim(status, limits)


# --- geometry of a steady (turning) flight condition ------------------------------------------

def alpha_limits(aircraft: Aircraft):
    """Body angle-of-attack range (alpha_lo, alpha_hi) [rad] of the pre-stall branch.

    Element e sees alpha_e = alpha - incidence_e in straight flight, so the
    body range is the intersection over stall-watched elements of
    [stall_alpha[e, 0], stall_alpha[e, 1]] (deg) + incidence_e. Falls back to
    +-15 deg when no element is stall-watched.
    """
    deg = math.pi / 180.0
    watched = aircraft.stall_check > 0.5
    lo = jnp.where(watched, aircraft.stall_alpha[:, 0] * deg + aircraft.incidence, -jnp.inf)
    hi = jnp.where(watched, aircraft.stall_alpha[:, 1] * deg + aircraft.incidence, jnp.inf)
    any_watched = jnp.any(watched)
    lo = jnp.where(any_watched, jnp.max(lo), _ALPHA_FALLBACK[0])
    hi = jnp.where(any_watched, jnp.min(hi), _ALPHA_FALLBACK[1])
    return lo, hi


def steady_flight_state(airspeed, altitude, flight_path_angle, alpha, beta, bank, turn_rate):
    """Kinematics of a steady (possibly turning and climbing) flight condition, one point.

    Args (all () arrays):
      airspeed [m/s], altitude [m], flight_path_angle gamma [rad], alpha and
      beta [rad] (body FLU velocity V (cos a cos b, -sin b, -sin a cos b)),
      bank phi [rad], turn_rate Omega [rad/s] about the vertical (+ right).
    Returns:
      (pitch theta [rad], Flat state with heading 0 at (0, 0, altitude)).
    """
    ca, sa, cb, sb = jnp.cos(alpha), jnp.sin(alpha), jnp.cos(beta), jnp.sin(beta)
    cp, sp = jnp.cos(bank), jnp.sin(bank)
    a = ca * cb
    b = sp * sb + cp * sa * cb
    norm = jnp.sqrt(a * a + b * b)
    theta = jnp.arctan2(b, a) + jnp.arcsin(jnp.clip(jnp.sin(flight_path_angle) / norm, -1.0, 1.0))
    v_body = (airspeed * ca * cb, -airspeed * sb, -airspeed * sa * cb)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    omega = (-turn_rate * st, -turn_rate * sp * ct, -turn_rate * cp * ct)  # FRD (p, q, r) -> FLU (p, -q, -r)
    q = quaternion_from_euler(bank, theta, jnp.zeros_like(theta))
    q = (q[..., 0], q[..., 1], q[..., 2], q[..., 3])
    v_world = m.quat_rotate(q, v_body)
    zero = jnp.zeros_like(altitude)
    return theta, Flat((zero, zero, altitude + zero), v_world, q, omega)


def physical_vector(aircraft: Aircraft, cond: TrimConditions, z, mode: str):
    """Free variables z (7,) -> physical unknowns x (7,) and the elementwise derivative dx/dz (7,).

    x = (alpha [rad], beta [rad], throttle, elevator, aileron, rudder, t), with
    t = Omega [rad/s] ("bank" mode) or the bank angle [rad] ("turn_rate" mode).
    """
    lo, hi = alpha_limits(aircraft)
    one = jnp.ones((), z.dtype)
    half_range = jnp.stack([0.5 * (hi - lo), BETA_MAX * one, 0.5 * one, one, one, one, BANK_MAX * one])
    centre = jnp.stack([0.5 * (lo + hi), 0.0 * one, 0.5 * one, 0.0 * one, 0.0 * one, 0.0 * one, 0.0 * one])
    bounded = jnp.arange(7) < 6 if mode == "bank" else jnp.full((7,), True)
    t = jnp.tanh(z)
    x = jnp.where(bounded, centre + half_range * t, z)
    dxdz = jnp.where(bounded, half_range * (1.0 - t * t), 1.0)
    return x, dxdz


def physical(aircraft: Aircraft, cond: TrimConditions, z, mode: str):
    """Free variables z (7,) -> (alpha, beta, throttle, elevator, aileron, rudder, bank, Omega)."""
    return unpack(cond, physical_vector(aircraft, cond, z, mode)[0], mode)


def unpack(cond: TrimConditions, x, mode: str):
    """Physical unknowns x (7,) -> (alpha, beta, throttle, elevator, aileron, rudder, bank, Omega)."""
    bank, turn_rate = (cond.bank_angle, x[6]) if mode == "bank" else (x[6], cond.turn_rate)
    return x[0], x[1], x[2], x[3], x[4], x[5], bank, turn_rate


def rigid_body_derivative(aircraft: Aircraft, y: Flat, controls: Controls, atmosphere, gravity):
    """``jaxflight.core.dynamics.derivative`` in calm air (the same equations), with its loads.

    The element loads are the core's with the element-vectorised kernel
    (``derivative(..., loads_kernel="vectorised")``: the same numbers to rounding,
    a smaller program for the solver's loops) and the core's derivative rule,
    which ``jacfwd`` of the residual uses.

    Returns:
      (rate: Flat, force_body: 3-tuple [N], moment_body: 3-tuple [N m], stall: () bool, alpha_deg: (E,) [deg]).
    """
    rate, d = derivative(aircraft, y, controls, atmosphere, CALM, gravity, loads_kernel="vectorised")
    return rate, d.force_body, d.moment_body, d.stall, jnp.stack(d.alpha_deg)


def evaluate(aircraft: Aircraft, cond: TrimConditions, atmosphere, alpha, beta, throttle, elevator, aileron,
              rudder, bank, turn_rate):
    """Residual (7,) and diagnostics at physical unknowns, one point."""
    theta, y = steady_flight_state(cond.airspeed, cond.altitude, cond.flight_path_angle, alpha, beta, bank,
                                   turn_rate)
    # lag states (if any) at their steady values, where their rates vanish (``downwash.steady_lag``)
    y = downwash.with_lag(aircraft, y)
    controls = Controls(throttle=throttle, aileron=aileron, elevator=elevator, rudder=rudder, flap=cond.flap)
    rate, force_b, _, stall, _ = rigid_body_derivative(aircraft, y, controls, atmosphere, cond.gravity)
    v_body = m.quat_rotate_inverse(y.quaternion, y.velocity)
    a_body = m.quat_rotate_inverse(y.quaternion, rate.velocity)
    lin = m.add(a_body, m.scale(-1.0, m.cross(y.omega, v_body)))
    lateral = force_b[1] / aircraft.mass
    r = jnp.stack(jnp.broadcast_arrays(*lin, *rate.omega, lateral))
    return r, (theta, y, controls, force_b, stall)


def residual_x(params, x, mode: str):
    """Residual (7,) at physical unknowns x (7,)."""
    return residual_and_stall(params, x, mode)[0]


def residual_and_stall(params, x, mode: str):
    """(residual (7,), stall flag ()) at physical unknowns x (7,)."""
    aircraft, cond, atmosphere = params
    r, (_, _, _, _, stall) = evaluate(aircraft, cond, atmosphere, *unpack(cond, x, mode))
    return r, stall


def residual_z(params, z, mode: str):
    """Residual (7,) at free variables z (7,)."""
    aircraft, cond, _ = params
    return residual_x(params, physical_vector(aircraft, cond, z, mode)[0], mode)


def trim_residual(aircraft: Aircraft, unknowns, *, airspeed, altitude=0.0, flight_path_angle=0.0, bank_angle=0.0,
                  turn_rate=0.0, flap=0.0, mode: str = "bank", atmosphere=None, gravity=STANDARD_GRAVITY):
    """The trim residual at given physical unknowns, one point (no reparametrisation, no clipping).

    Args:
      aircraft: one ``Aircraft``.
      unknowns: (7,) (alpha [rad], beta [rad], throttle, elevator, aileron,
        rudder, t) with t the turn rate [rad/s] in "bank" mode or the bank
        angle [rad] in "turn_rate" mode.
      airspeed [m/s], altitude [m], flight_path_angle [rad], bank_angle [rad]
        ("bank" mode), turn_rate [rad/s] ("turn_rate" mode), flap [-1, 1].
      mode: "bank" or "turn_rate".
    Returns:
      (7,) residual, components as in ``RESIDUALS`` [m/s^2, rad/s^2]; zero at a trim point.
    """
    check_mode(mode)
    atmosphere = ISA() if atmosphere is None else atmosphere
    u = jnp.asarray(unknowns)
    cond = TrimConditions(*(jnp.asarray(v, u.dtype) for v in (airspeed, altitude, flight_path_angle, bank_angle,
                                                                turn_rate, flap, gravity)))
    return evaluate(aircraft, cond, atmosphere, *unpack(cond, u, mode))[0]


def generic_start(cond: TrimConditions, mode: str, dtype):
    """The generic start: mid alpha range, half throttle, centred controls, the coordinated-turn estimate."""
    if mode == "bank":
        turn0 = cond.gravity * jnp.tan(cond.bank_angle) / cond.airspeed
    else:
        bank0 = jnp.arctan(cond.turn_rate * cond.airspeed / cond.gravity)
        turn0 = jnp.arctanh(jnp.clip(bank0 / BANK_MAX, -0.99, 0.99))
    zeros = jnp.zeros((6,), dtype)
    return jnp.concatenate([zeros, jnp.asarray(turn0, dtype)[None]])


def inputs_ok(cond: TrimConditions):
    return (jnp.isfinite(cond.airspeed) & (cond.airspeed > 0.0) & jnp.isfinite(cond.altitude)
            & jnp.isfinite(cond.flight_path_angle) & jnp.isfinite(cond.bank_angle)
            & jnp.isfinite(cond.turn_rate) & jnp.isfinite(cond.flap) & jnp.isfinite(cond.gravity))


def check_mode(mode):
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")


__all__ = ["BANK_MAX", "BETA_MAX", "MODES", "RESIDUALS", "SATURATED", "UNKNOWNS", "TrimConditions", "TrimResult",
           "alpha_limits", "check_mode", "describe_status", "evaluate", "generic_start", "inputs_ok", "physical",
           "physical_vector", "residual_and_stall", "residual_x", "residual_z", "rigid_body_derivative",
           "steady_flight_state", "trim_residual", "unpack"]

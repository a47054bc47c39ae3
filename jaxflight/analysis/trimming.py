"""Trim: steady flight conditions of an aircraft, batched over the flight envelope, differentiable.

A trim point is a flight condition (airspeed, altitude, flight-path angle and
either a bank angle or a turn rate) together with the attitude, sideslip and
controls that make it steady: in the body frame the velocity and the angular
velocity are constant. For wings-level flight that is "all six accelerations
vanish"; for a turn it is the steady-turn balance, the centripetal
acceleration ``omega x v`` supplied by the tilted lift, with constant body
rates.

Problem (one point, seven unknowns, seven equations)::

    unknowns  x = (alpha, beta, throttle, elevator, aileron, rudder, t)
              t = turn rate Omega [rad/s] when the bank angle is given ("bank" mode),
                  bank angle phi [rad] when the turn rate is given ("turn_rate" mode)
    residual  r = (du/dt, dv/dt, dw/dt,      body-frame linear acceleration relative to
                                            the steady turn, R^T a - omega x v [m/s^2]
                   dp/dt, dq/dt, dr/dt,      body angular acceleration [rad/s^2]
                   a_y)                      lateral specific force (aero + thrust) / m
                                            [m/s^2]: zero for a coordinated turn
                                            (the slip ball centred)

Wings-level flight is the bank-mode problem with bank 0 (then Omega = 0 and,
for a symmetric aircraft, beta = aileron = rudder = 0). The attitude follows
from (alpha, beta, bank, flight-path angle) by the rate-of-climb constraint
(Stevens, Lewis & Johnson, "Aircraft Control and Simulation", 3rd ed., sec.
2.5): with a = cos(alpha) cos(beta) and b = sin(phi) sin(beta) +
cos(phi) sin(alpha) cos(beta), sin(gamma) = a sin(theta) - b cos(theta). The
body rates of a turn at rate Omega about the vertical are
Omega (-sin theta, sin phi cos theta, cos phi cos theta) in FRD axes, converted
to this project's FLU body axes (x forward, y port, z up). The heading of the
returned state is 0 and its position (0, 0, altitude).

Solver: Levenberg-Marquardt (damped Gauss-Newton) on the residual, in
``lax.while_loop``, written for one point and batched with ``vmap``; a lane
stops when max |r| < tol (default 1e-10 in float64), when it runs out of
iterations, or when its damping blows up (no further progress). Two
Jacobians: ``method="newton"`` takes the exact ``jax.jacfwd`` Jacobian at
every iteration (6-9 iterations from the generic start); ``method="broyden"``
(the default) builds it once by forward differences, then keeps it current
with Broyden's rank-one secant updates, rebuilding it after repeated
rejected steps (about 20 residual evaluations, each about a fifth of the cost
of a Jacobian: 2.5x the throughput; see benchmarks/trim_throughput.py). The
residual evaluates the core's rigid-body equations with the core's element
loads in their element-vectorised kernel (``loads_kernel="vectorised"``)
and their derivative rule: the solver and its Jacobians compile in seconds. The bounded unknowns are smooth reparametrisations of free
variables z (so they can never leave their range):

    alpha    = alpha_mid + alpha_half tanh(z0)   in (alpha_lo, alpha_hi), the wing's
               critical angles of attack (``Aircraft.stall_alpha`` of the stall-watched
               elements, shifted by their incidence): the pre-stall branch only
    beta     = 45 deg tanh(z1)
    throttle = (1 + tanh z2) / 2                 in (0, 1)
    elevator, aileron, rudder = tanh(z3..z5)     in (-1, 1)
    bank     = 80 deg tanh(z6)                   ("turn_rate" mode; Omega = z6 in "bank" mode)

A condition whose solution would need a control beyond its range, or an angle
of attack beyond the stall, has no root inside the box: the iteration then
drives the corresponding tanh to +-1 and stops with a non-zero residual. Each
lane reports ``status`` (``TRIM_CONVERGED``, ``TRIM_INFEASIBLE``,
``TRIM_MAX_ITERATIONS``, ``TRIM_NONFINITE``) and, when infeasible, the bits
``limits`` of the variables found at their bounds (``LIMIT_*``, names in
``LIMIT_NAMES``). A result is marked converged only when max |r| < tol.

Gradients: the returned unknowns carry derivatives by the implicit function
theorem, dz = -(dr/dz)^-1 (dr/dp) dp for any differentiable input p (aircraft
leaves, flight condition, atmosphere), through a ``jax.custom_jvp`` around
the solution; the iterations themselves are never differentiated. Forward
(``jax.jacfwd``) and reverse (``jax.grad``) modes both work. Lanes that did
not converge get zero derivatives (their ``status`` says so).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

from jaxflight.core import status
from jaxflight.core.status import describe_trim
from jaxflight.core import vecmath as m
from jaxflight.core.compilation import batch_bucket, lazy_jit
from jaxflight.core.pytree import pytree_dataclass
from jaxflight.core.stepping import CALM
from jaxflight.core.aero import thrust_force
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA, STANDARD_GRAVITY
from jaxflight.core.dynamics import Flat, derivative
from jaxflight.core.state import Controls, State, quaternion_from_euler

# Status codes (one per lane) and limit bits (``TrimResult.limits``): aliases of
# ``jaxflight.core.status.TRIM_STATUS`` and ``TRIM_LIMITS``, where values and messages live.
TRIM_CONVERGED = status.TRIM_STATUS.converged.value
TRIM_INFEASIBLE = status.TRIM_STATUS.infeasible.value
TRIM_MAX_ITERATIONS = status.TRIM_STATUS.max_iterations.value
TRIM_NONFINITE = status.TRIM_STATUS.nonfinite.value
TRIM_STATUS_NAMES = status.TRIM_STATUS.names()

LIMIT_STALL = status.TRIM_LIMITS.stall.value
LIMIT_ALPHA_NEGATIVE = status.TRIM_LIMITS.negative_stall.value
LIMIT_THROTTLE_FULL = status.TRIM_LIMITS.throttle_full.value
LIMIT_THROTTLE_IDLE = status.TRIM_LIMITS.throttle_idle.value
LIMIT_ELEVATOR_UP = status.TRIM_LIMITS.elevator_full_up.value
LIMIT_ELEVATOR_DOWN = status.TRIM_LIMITS.elevator_full_down.value
LIMIT_AILERON = status.TRIM_LIMITS.aileron_saturated.value
LIMIT_RUDDER = status.TRIM_LIMITS.rudder_saturated.value
LIMIT_SIDESLIP = status.TRIM_LIMITS.sideslip_limit.value
LIMIT_BANK = status.TRIM_LIMITS.bank_limit.value
LIMIT_NAMES = status.TRIM_LIMITS.names()

#: Names of the seven unknowns (physical values) and of the seven residual components.
UNKNOWNS = ("alpha", "beta", "throttle", "elevator", "aileron", "rudder", "turn")
RESIDUALS = ("u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot", "lateral_specific_force")
MODES = ("bank", "turn_rate")

BETA_MAX = math.radians(45.0)
BANK_MAX = math.radians(80.0)
_SATURATED = 1.0 - 1e-3  # |tanh z| beyond this counts as "at the bound" for a lane that did not converge
_LAMBDA0, _LAMBDA_MIN, _LAMBDA_MAX = 1e-6, 1e-12, 1e10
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
        return self.status == TRIM_CONVERGED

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


def _physical_vector(aircraft: Aircraft, cond: TrimConditions, z, mode: str):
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


def _physical(aircraft: Aircraft, cond: TrimConditions, z, mode: str):
    """Free variables z (7,) -> (alpha, beta, throttle, elevator, aileron, rudder, bank, Omega)."""
    return _unpack(cond, _physical_vector(aircraft, cond, z, mode)[0], mode)


def _unpack(cond: TrimConditions, x, mode: str):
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


def _evaluate(aircraft: Aircraft, cond: TrimConditions, atmosphere, alpha, beta, throttle, elevator, aileron,
              rudder, bank, turn_rate):
    """Residual (7,) and diagnostics at physical unknowns, one point."""
    theta, y = steady_flight_state(cond.airspeed, cond.altitude, cond.flight_path_angle, alpha, beta, bank,
                                   turn_rate)
    controls = Controls(throttle=throttle, aileron=aileron, elevator=elevator, rudder=rudder, flap=cond.flap)
    rate, force_b, _, stall, _ = rigid_body_derivative(aircraft, y, controls, atmosphere, cond.gravity)
    v_body = m.quat_rotate_inverse(y.quaternion, y.velocity)
    a_body = m.quat_rotate_inverse(y.quaternion, rate.velocity)
    lin = m.add(a_body, m.scale(-1.0, m.cross(y.omega, v_body)))
    lateral = force_b[1] / aircraft.mass
    r = jnp.stack(jnp.broadcast_arrays(*lin, *rate.omega, lateral))
    return r, (theta, y, controls, force_b, stall)


def _residual_x(params, x, mode: str):
    """Residual (7,) at physical unknowns x (7,)."""
    return _residual_and_stall(params, x, mode)[0]


def _residual_and_stall(params, x, mode: str):
    """(residual (7,), stall flag ()) at physical unknowns x (7,)."""
    aircraft, cond, atmosphere = params
    r, (_, _, _, _, stall) = _evaluate(aircraft, cond, atmosphere, *_unpack(cond, x, mode))
    return r, stall


def _residual_z(params, z, mode: str):
    """Residual (7,) at free variables z (7,)."""
    aircraft, cond, _ = params
    return _residual_x(params, _physical_vector(aircraft, cond, z, mode)[0], mode)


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
    _check_mode(mode)
    atmosphere = ISA() if atmosphere is None else atmosphere
    u = jnp.asarray(unknowns)
    cond = TrimConditions(*(jnp.asarray(v, u.dtype) for v in (airspeed, altitude, flight_path_angle, bank_angle,
                                                                turn_rate, flap, gravity)))
    return _evaluate(aircraft, cond, atmosphere, *_unpack(cond, u, mode))[0]


# --- linear algebra for small systems, written elementwise (fuses under vmap) -----------------

def _cholesky_solve(a, b):
    """Solve a x = b for a symmetric positive definite (n, n) ``a``, unrolled (no LAPACK call)."""
    n = a.shape[-1]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        s = a[j, j] - sum((low[j][k] * low[j][k] for k in range(j)), 0.0)
        d = jnp.sqrt(jnp.maximum(s, 1e-300 if a.dtype == jnp.float64 else 1e-30))
        low[j][j] = d
        for i in range(j + 1, n):
            low[i][j] = (a[i, j] - sum((low[i][k] * low[j][k] for k in range(j)), 0.0)) / d
    y = []
    for i in range(n):
        y.append((b[i] - sum((low[i][k] * y[k] for k in range(i)), 0.0)) / low[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((low[k][i] * x[k] for k in range(i + 1, n)), 0.0)) / low[i][i]
    return jnp.stack(x)


# --- the solver -------------------------------------------------------------------------------

def _lm_trial(z, r, jac, lam):
    """The damped step's trial point: z + dz, (J^T J + lam diag(J^T J)) dz = -J^T r (Marquardt's scaling)."""
    jtj = jac.T @ jac
    diag = jnp.diagonal(jtj)
    damped = jtj + jnp.diag(lam * diag + 1e-14 * (1.0 + jnp.max(diag)))
    step = -_cholesky_solve(damped, jac.T @ r)
    return jnp.where(jnp.all(jnp.isfinite(step)), z + step, z)


def _broyden_lm(params, z0, tol, max_iterations, mode: str):
    """Levenberg-Marquardt with secant (Broyden) Jacobian updates, one residual evaluation per iteration.

    The Jacobian is kept with respect to the physical unknowns x (angles and
    controls, in which the flight model is nearly linear) and chained with
    the exact derivative of the reparametrisation, dr/dz = J_x diag(dx/dz),
    so the secant approximation never has to learn the tanh bounds.

    Per lane, a small state machine drives which point is evaluated next:
    the start point; then the 7 forward-difference probes z + h e_k
    (h = 1e-7 (1 + |z_k|)) that build J_x column by column; then damped trial
    steps. Every trial (accepted or not) updates J_x by Broyden's rank-one
    formula J_x += (dr - J_x dx) dx^T / |dx|^2; after two rejected trials in a
    row J_x is rebuilt by probes at the current point. This is MINPACK's
    recipe (hybrj: finite-difference start, rank-one updates, recomputation
    on failure) with Marquardt damping instead of a dogleg, and keeps the
    loop body to one evaluation of the residual, so a batch costs about one
    residual evaluation per lane per iteration.

    Returns:
      z (7,) best point, r (7,) its residual, stall () its stall flag, iterations () int32
      (residual evaluations).
    """
    aircraft, cond, _ = params
    fx = functools.partial(_residual_and_stall, mode=mode)
    to_x = lambda z: _physical_vector(aircraft, cond, z, mode)
    n = z0.shape[0]
    dtype = z0.dtype
    base, trial = n + 1, n
    inf = jnp.asarray(jnp.inf, dtype)
    columns = jnp.arange(n)

    def probe_point(z, k):
        return z + jnp.where(columns == k, 1e-7 * (1.0 + jnp.abs(z)), 0.0)

    x0, _ = to_x(z0)
    carry0 = dict(z=z0, x=x0, r=jnp.full((n,), inf), stall=jnp.asarray(False), cost=inf,
                  jac=jnp.eye(n, dtype=dtype), zq=z0, phase=jnp.asarray(base, jnp.int32),
                  lam=jnp.asarray(_LAMBDA0, dtype), fails=jnp.asarray(0, jnp.int32),
                  it=jnp.asarray(0, jnp.int32))

    def not_done(c):
        return (c["it"] == 0) | ((c["it"] < max_iterations) & ~(jnp.max(jnp.abs(c["r"])) < tol)
                                 & (c["lam"] < _LAMBDA_MAX))

    def body(c):
        z, x, r, stall, cost, jac, zq, phase, lam, fails = (c[k] for k in (
            "z", "x", "r", "stall", "cost", "jac", "zq", "phase", "lam", "fails"))
        xq, _ = to_x(zq)
        rq, stall_q = fx(params, xq)
        cost_q = 0.5 * jnp.sum(rq * rq)
        finite = jnp.isfinite(cost_q)
        is_base, is_probe, is_trial = phase == base, phase < n, phase == trial
        step = xq - x
        # a probe fills column `phase` of J_x
        h = jnp.sum(jnp.where(columns == phase, step, 0.0))
        column = (rq - r) / jnp.where(h != 0.0, h, 1.0)
        jac = jnp.where(is_probe & finite & (h != 0.0) & (columns == phase)[None, :], column[:, None], jac)
        # a trial updates it by Broyden's formula and is kept if it lowers the cost
        ss = jnp.sum(step * step)
        secant = jnp.outer(rq - r - jac @ step, step) / jnp.where(ss > 0.0, ss, 1.0)
        jac = jnp.where(is_trial & finite & (ss > 0.0), jac + secant, jac)
        accept = is_base | (is_trial & finite & (cost_q < cost))
        z, x, r, stall, cost = (jnp.where(accept, a, b) for a, b in ((zq, z), (xq, x), (rq, r), (stall_q, stall),
                                                                    (cost_q, cost)))
        reject = is_trial & ~accept
        lam = jnp.where(is_trial & accept, jnp.maximum(lam * 0.2, _LAMBDA_MIN), jnp.where(reject, lam * 5.0, lam))
        fails = jnp.where(is_trial & accept, 0, jnp.where(reject, fails + 1, fails))
        refresh = reject & (fails >= 2)  # a stale secant model: rebuild it
        fails = jnp.where(refresh, 0, fails)
        phase = jnp.where(is_base | refresh, 0, jnp.where(is_probe, phase + 1, phase)).astype(jnp.int32)
        _, dxdz = to_x(z)
        zq = jnp.where(phase < n, probe_point(z, phase), _lm_trial(z, r, jac * dxdz[None, :], lam))
        return dict(z=z, x=x, r=r, stall=stall, cost=cost, jac=jac, zq=zq, phase=phase, lam=lam, fails=fails,
                    it=c["it"] + 1)

    c = jax.lax.while_loop(not_done, body, carry0)
    return c["z"], c["r"], c["stall"], c["it"]


def _newton_lm(params, z0, tol, max_iterations, mode: str):
    """Damped Gauss-Newton (Levenberg-Marquardt) on r(z) = 0 for one point, exact Jacobians.

    Each iteration evaluates r and dr/dz (``jax.jacfwd``) once, at the trial
    point; the trial is accepted if it lowers |r|^2 (then the damping drops
    5x, towards Gauss-Newton), else rejected (damping up 5x). The step solves
    (J^T J + lambda diag(J^T J)) dz = -J^T r (Marquardt's scaling).

    Returns:
      z (7,) best point, r (7,) its residual, stall () its stall flag, iterations () int32.
    """
    f = functools.partial(_residual_z, mode=mode)

    def value_and_jac(z):
        jac, r = jax.jacfwd(lambda zz: (lambda v: (v, v))(f(params, zz)), has_aux=True)(z)
        return r, jac

    n = z0.shape[0]
    inf = jnp.asarray(jnp.inf, z0.dtype)
    carry0 = (z0, jnp.full((n,), inf), jnp.zeros((n, n), z0.dtype), inf, z0,
              jnp.asarray(_LAMBDA0 * 5.0, z0.dtype), jnp.asarray(0, jnp.int32))

    def not_done(carry):
        _, r, _, _, _, lam, it = carry
        # it == 0: the start point has not been evaluated yet
        return (it == 0) | ((it <= max_iterations) & ~(jnp.max(jnp.abs(r)) < tol) & (lam < _LAMBDA_MAX))

    def body(carry):
        z, r, jac, cost, z_trial, lam, it = carry
        r_t, jac_t = value_and_jac(z_trial)
        cost_t = 0.5 * jnp.sum(r_t * r_t)
        accept = jnp.isfinite(cost_t) & (cost_t < cost) & jnp.all(jnp.isfinite(jac_t))
        pick = lambda a, b: jnp.where(accept, a, b)
        z, r, jac, cost = pick(z_trial, z), pick(r_t, r), pick(jac_t, jac), pick(cost_t, cost)
        lam = jnp.where(accept, jnp.maximum(lam * 0.2, _LAMBDA_MIN), lam * 5.0)
        return z, r, jac, cost, _lm_trial(z, r, jac, lam), lam, it + 1

    z, r, _, _, _, _, it = jax.lax.while_loop(not_done, body, carry0)
    aircraft, cond, _ = params
    _, stall = _residual_and_stall(params, _physical_vector(aircraft, cond, z, mode)[0], mode)
    return z, r, stall, jnp.maximum(it - 1, 0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit_solution(mode, params, z_star, ok):
    """Identity on the solver's answer; its derivative is the implicit function theorem's.

    dz = -(dr/dz)^-1 (dr/dp) dp at r(z*, p) = 0. Only the inputs that carry a
    tangent (known at trace time: the others are symbolic zeros) are
    differentiated, which keeps the rule small when a few aircraft
    parameters are varied. Lanes that did not converge (``ok`` false) get 0.
    """
    del params, ok
    return z_star


def _implicit_solution_jvp(mode, primals, tangents):
    params, z_star, ok = primals
    leaves, tree = jax.tree_util.tree_flatten(params)
    t_leaves = jax.tree_util.tree_leaves(tangents[0], is_leaf=lambda t: isinstance(t, SymbolicZero))
    active = [i for i, t in enumerate(t_leaves) if not isinstance(t, SymbolicZero)]
    if not active:
        return z_star, jnp.zeros_like(z_star)
    f = functools.partial(_residual_z, mode=mode)

    def f_active(*values):
        full = list(leaves)
        for i, v in zip(active, values):
            full[i] = v
        return f(jax.tree_util.tree_unflatten(tree, full), z_star)

    jac = jax.jacfwd(lambda z: f(params, z))(z_star)
    _, rhs = jax.jvp(f_active, tuple(leaves[i] for i in active),
                     tuple(jnp.asarray(t_leaves[i], jnp.result_type(leaves[i])) for i in active))
    dz = -jnp.linalg.solve(jac, rhs)
    good = ok & jnp.all(jnp.isfinite(jac))
    return z_star, jnp.where(good, dz, jnp.zeros_like(dz))


_implicit_solution.defjvp(_implicit_solution_jvp, symbolic_zeros=True)


def _initial_guess(cond: TrimConditions, mode: str, dtype):
    """The generic start: mid alpha range, half throttle, centred controls, the coordinated-turn estimate."""
    if mode == "bank":
        turn0 = cond.gravity * jnp.tan(cond.bank_angle) / cond.airspeed
    else:
        bank0 = jnp.arctan(cond.turn_rate * cond.airspeed / cond.gravity)
        turn0 = jnp.arctanh(jnp.clip(bank0 / BANK_MAX, -0.99, 0.99))
    zeros = jnp.zeros((6,), dtype)
    return jnp.concatenate([zeros, jnp.asarray(turn0, dtype)[None]])


def _inputs_ok(cond: TrimConditions):
    return (jnp.isfinite(cond.airspeed) & (cond.airspeed > 0.0) & jnp.isfinite(cond.altitude)
            & jnp.isfinite(cond.flight_path_angle) & jnp.isfinite(cond.bank_angle)
            & jnp.isfinite(cond.turn_rate) & jnp.isfinite(cond.flap) & jnp.isfinite(cond.gravity))


def _solve_point(aircraft, cond, atmosphere, z0, tol, max_iterations, *, mode, method):
    """Solve one point and classify it (no derivatives: the inputs arrive stop-gradiented)."""
    ok_in = _inputs_ok(cond)
    safe = TrimConditions(
        airspeed=jnp.where(ok_in, cond.airspeed, 50.0), altitude=jnp.where(ok_in, cond.altitude, 0.0),
        flight_path_angle=jnp.where(ok_in, cond.flight_path_angle, 0.0),
        bank_angle=jnp.where(ok_in, cond.bank_angle, 0.0), turn_rate=jnp.where(ok_in, cond.turn_rate, 0.0),
        flap=jnp.where(ok_in, cond.flap, 0.0), gravity=jnp.where(ok_in, cond.gravity, STANDARD_GRAVITY))
    z0 = jnp.where(jnp.all(jnp.isfinite(z0)), z0, 0.0)
    with jax.named_scope("trim_solve"):
        z_star, r_star, stalled, iterations = _SOLVERS[method]((aircraft, safe, atmosphere), z0, tol,
                                                               max_iterations, mode)
    r_max = jnp.max(jnp.abs(r_star))
    finite = jnp.isfinite(r_max) & jnp.all(jnp.isfinite(z_star))
    converged = ok_in & finite & (r_max < tol)

    t = jnp.tanh(z_star)
    bit = lambda c, b: jnp.where(c, b, 0)
    limits = (bit(t[0] > _SATURATED, LIMIT_STALL) | bit(t[0] < -_SATURATED, LIMIT_ALPHA_NEGATIVE)
              | bit(jnp.abs(t[1]) > _SATURATED, LIMIT_SIDESLIP)
              | bit(t[2] > _SATURATED, LIMIT_THROTTLE_FULL) | bit(t[2] < -_SATURATED, LIMIT_THROTTLE_IDLE)
              | bit(t[3] < -_SATURATED, LIMIT_ELEVATOR_UP) | bit(t[3] > _SATURATED, LIMIT_ELEVATOR_DOWN)
              | bit(jnp.abs(t[4]) > _SATURATED, LIMIT_AILERON) | bit(jnp.abs(t[5]) > _SATURATED, LIMIT_RUDDER))
    if mode == "turn_rate":
        limits = limits | bit(jnp.abs(t[6]) > _SATURATED, LIMIT_BANK)
    # A converged point with a stall-watched element past its critical angle (possible in a turn,
    # where the rates change the local flow) is not a usable trim: it is reported stall-limited.
    limits = jnp.where(converged, bit(stalled, LIMIT_STALL), limits)
    status = jnp.where(~ok_in | ~finite, TRIM_NONFINITE,
                       jnp.where(converged & ~stalled, TRIM_CONVERGED,
                                 jnp.where(limits != 0, TRIM_INFEASIBLE, TRIM_MAX_ITERATIONS)))
    limits = jnp.where(status == TRIM_NONFINITE, 0, limits)
    return dict(z=z_star, r=r_star, iterations=iterations, status=status.astype(jnp.int32),
                limits=limits.astype(jnp.int32), stall=stalled, converged=converged & ~stalled)


def _finish_point(aircraft, cond, atmosphere, z_star, residual, converged, *, mode):
    """The differentiable outputs of one solved point (implicit-function derivatives through z).

    Everything here is kinematics of the solution (no loads evaluation), so
    differentiating it costs only the implicit-function rule. The load factor
    uses the steady-flight balance F_aero+thrust = m (omega x v - R^T g),
    exact where the residual vanishes: n = |F normal to the path| / W, signed
    by its body-z component (L / W; 1 / cos(bank) in a level coordinated
    turn, cos(gamma) in a straight climb).
    """
    z = _implicit_solution(mode, (aircraft, cond, atmosphere), z_star, converged)
    alpha, beta, throttle, elevator, aileron, rudder, bank, turn_rate = _physical(aircraft, cond, z, mode)
    theta, y = steady_flight_state(cond.airspeed, cond.altitude, cond.flight_path_angle, alpha, beta, bank,
                                   turn_rate)
    controls = Controls(throttle=throttle, aileron=aileron, elevator=elevator, rudder=rudder, flap=cond.flap)
    v_body = m.quat_rotate_inverse(y.quaternion, y.velocity)
    g_body = m.quat_rotate_inverse(y.quaternion, (0.0, 0.0, -cond.gravity))
    specific = m.add(m.cross(y.omega, v_body), m.scale(-1.0, g_body))  # (aero + thrust) / m, body
    along = m.dot(specific, v_body) / (cond.airspeed * cond.airspeed)
    lift = m.add(specific, m.scale(-along, v_body))  # its part normal to the flight path
    lift_g = jnp.sqrt(m.dot(lift, lift)) / cond.gravity
    residual = jax.lax.stop_gradient(residual)
    state = State(m.stack(y.position), m.stack(y.velocity), jnp.stack(y.quaternion, axis=-1), m.stack(y.omega),
                  jnp.zeros((), jnp.int32))
    zero = jnp.zeros_like(alpha)
    return dict(state=state, controls=controls, residual=jnp.max(jnp.abs(residual)), residual_vector=residual,
                alpha=alpha, beta=beta, pitch=theta, bank_angle=bank + zero, turn_rate=turn_rate + zero,
                airspeed=cond.airspeed, altitude=cond.altitude, flight_path_angle=cond.flight_path_angle,
                load_factor=jnp.where(lift[2] < 0.0, -lift_g, lift_g),
                thrust=thrust_force(aircraft, throttle, atmosphere.density(cond.altitude), v_body[0]))


_SOLVERS = {"broyden": _broyden_lm, "newton": _newton_lm}
METHODS = tuple(_SOLVERS)


@lazy_jit(static_argnames=("mode", "method"))
def _solve_batch(aircraft, cond, atmosphere, z0, tol, max_iterations, *, mode, method):
    point = functools.partial(_solve_point, mode=mode, method=method)
    return jax.vmap(point, in_axes=(None, 0, None, 0, None, None))(aircraft, cond, atmosphere, z0, tol,
                                                                    max_iterations)


@lazy_jit(static_argnames=("mode",))
def _finish_batch(aircraft, cond, z_star, residual, converged, *, atmosphere, mode):
    point = functools.partial(_finish_point, mode=mode)
    return jax.vmap(point, in_axes=(None, 0, None, 0, 0, 0))(aircraft, cond, atmosphere, z_star, residual, converged)


# --- the public entry point -------------------------------------------------------------------

def _check_mode(mode):
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")


def _is_concrete(*trees) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(trees))


def _validate(values: dict, mode: str) -> None:
    """Host-side checks of concrete inputs (skipped under tracing; lanes then get TRIM_NONFINITE)."""
    for name, value in values.items():
        if value is None or not _is_concrete(value):
            continue
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"trim: {name} must be finite, got {value!r}")
    checks = {
        "airspeed": (lambda a: a > 0.0, "must be > 0 [m/s]"),
        "flight_path_angle": (lambda a: np.abs(a) < math.radians(60.0), "must lie within +-60 deg (radians)"),
        "bank_angle": (lambda a: np.abs(a) < BANK_MAX, "must lie within +-80 deg (radians)"),
        "flap": (lambda a: np.abs(a) <= 1.0, "must lie in [-1, 1]"),
        "turn_rate": (lambda a: np.abs(a) < 2.0, "must be below 2 rad/s in magnitude"),
    }
    for name, (ok, text) in checks.items():
        value = values.get(name)
        if value is None or not _is_concrete(value):
            continue
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(ok(arr)):
            bad = arr[~ok(arr)] if arr.ndim else arr
            raise ValueError(f"trim: {name} {text}; got {np.ravel(bad)[:3].tolist()}")


def trim(aircraft: Aircraft, airspeed, altitude=0.0, flight_path_angle=0.0, bank_angle=None, turn_rate=None,
         flap=0.0, *, atmosphere=None, gravity: float = STANDARD_GRAVITY, tol=None, max_iterations=None,
         method: str = "broyden", polish: bool = True, initial_guess=None) -> TrimResult:
    """Trim an aircraft at a batch of flight conditions (broadcast together), in one call.

    Args:
      aircraft: one ``Aircraft`` (its leaves are cast to the default float
        dtype; use ``jax.enable_x64`` for float64, the intended precision).
      airspeed: true airspeed [m/s], > 0, any shape.
      altitude: [m] (world z); density from ``atmosphere``.
      flight_path_angle: gamma [rad], + climbing, |gamma| < 60 deg.
      bank_angle: phi [rad], + right wing down, |phi| < 80 deg: a coordinated
        turn at this bank (the turn rate is solved for). Default 0: wings level.
      turn_rate: Omega [rad/s] about the vertical, + turning right: a
        coordinated turn at this rate (the bank is solved for). Give at most
        one of ``bank_angle`` and ``turn_rate``.
      flap: flap setting [-1, 1], held.
      atmosphere: ``ISA()`` (default) or ``ConstantAtmosphere``; calm air.
      gravity: [m/s^2].
      tol: convergence threshold on max |residual| [m/s^2, rad/s^2]; default
        1e-10 in float64 and 2e-4 in float32.
      max_iterations: cap on solver iterations; default 120 for
        "broyden" (one residual evaluation each) and 40 for "newton".
      method: "broyden" (default): Levenberg-Marquardt with a finite-difference
        start and secant updates, one residual evaluation per iteration, the
        fast choice for large batches; "newton": Levenberg-Marquardt with the
        exact ``jax.jacfwd`` Jacobian at every iteration (fewer, costlier
        iterations). Both stop on the same residual test.
      polish: with "broyden", re-solve the points that ran out of iterations
        with "newton" from where they stopped (a second, small batch; only
        when the inputs are concrete, i.e. not under ``jax.jit``). Their
        ``iterations`` then count both.
      initial_guess: optional (S, 7) free variables, e.g. ``previous.z``.
    Returns:
      ``TrimResult`` with leaves of the broadcast shape S (plus trailing axes).
      Differentiable (implicit function theorem) w.r.t. the aircraft, the
      condition and the atmosphere.
    Raises:
      ValueError: both ``bank_angle`` and ``turn_rate`` given, or a concrete
        input out of range / not finite (the message names it).
    """
    if bank_angle is not None and turn_rate is not None:
        raise ValueError("trim: give bank_angle or turn_rate, not both (a coordinated turn is fixed by either)")
    mode = "turn_rate" if turn_rate is not None else "bank"
    if method not in _SOLVERS:
        raise ValueError(f"trim: method must be one of {', '.join(_SOLVERS)}, got {method!r}")
    max_iterations = int(max_iterations if max_iterations is not None else (120 if method == "broyden" else 40))
    if max_iterations < 1:
        raise ValueError(f"trim: max_iterations must be >= 1, got {max_iterations}")
    values = dict(airspeed=airspeed, altitude=altitude, flight_path_angle=flight_path_angle, bank_angle=bank_angle,
                  turn_rate=turn_rate, flap=flap)
    _validate(values, mode)
    dtype = jnp.result_type(float)
    aircraft = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), aircraft)
    atmosphere = ISA() if atmosphere is None else atmosphere
    atmosphere = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), atmosphere)
    arrays = {k: jnp.asarray(0.0 if v is None else v, dtype) for k, v in values.items()}
    shape = tuple(jnp.broadcast_shapes(*(a.shape for a in arrays.values())))
    n = int(np.prod(shape, dtype=np.int64))
    if n == 0:
        raise ValueError(f"trim: the inputs broadcast to an empty batch of shape {shape}")
    guess = None if initial_guess is None else jnp.asarray(initial_guess, dtype)
    cond, z0 = _batch_conditions(arrays, jnp.asarray(gravity, dtype), guess, shape=shape, mode=mode)
    if tol is None:
        tol = 1e-10 if dtype == jnp.float64 else 2e-4
    # Pad the batch to a bucket size (padding lanes repeat lane 0) so that nearby batch sizes share
    # one compiled solver; results are sliced back. (The host-side steps around the solver are
    # jitted too: on a first call their eager operations each cost a compile.)
    size = batch_bucket(n)
    # 1. solve, with no derivatives (a primal computation, compiled once per shape and options)
    frozen = jax.lax.stop_gradient((aircraft, _padded(cond, size=size), atmosphere))
    solved = _lanes(_solve_batch(*frozen, jax.lax.stop_gradient(_padded(z0, size=size)), jnp.asarray(tol, dtype),
                                 jnp.asarray(max_iterations, jnp.int32), mode=mode, method=method), n=n)
    if polish and method == "broyden" and _is_concrete(solved["status"]):
        solved = _polish(solved, z0, frozen[0], _lanes(frozen[1], n=n), frozen[2], tol, mode)
    # 2. the differentiable outputs, with implicit-function-theorem derivatives
    padded = _padded((cond, solved["z"], solved["r"], solved["converged"]), size=size)
    out = _finish_batch(aircraft, *padded, atmosphere=atmosphere, mode=mode)
    result = TrimResult(status=solved["status"], limits=solved["limits"], iterations=solved["iterations"],
                        stall=solved["stall"], z=solved["z"], **_lanes(out, n=n))
    return _lanes(result, n=n, shape=shape)


@lazy_jit(static_argnames=("shape", "mode"))
def _batch_conditions(arrays: dict, gravity, initial_guess, *, shape: tuple, mode: str):
    """The batch's (n,) ``TrimConditions`` and (n, 7) starting points, n = prod(shape) (the inputs broadcast)."""
    n = math.prod(shape)
    flat = {k: jnp.broadcast_to(a, shape).reshape(n) for k, a in arrays.items()}
    cond = TrimConditions(gravity=jnp.full((n,), gravity), **flat)
    if initial_guess is None:
        z0 = jax.vmap(lambda c: _initial_guess(c, mode, gravity.dtype))(cond)
    else:
        z0 = jnp.broadcast_to(initial_guess, shape + (len(UNKNOWNS),)).reshape(n, -1)
    return cond, z0


def _padded(tree, *, size: int):
    """Every leaf (n, ...) padded to (size, ...) with copies of lane 0 (``tree`` itself when n == size)."""
    n = jax.tree_util.tree_leaves(tree)[0].shape[0]
    return tree if n == size else _pad_lanes(tree, size=size)


@lazy_jit(static_argnames=("size",))
def _pad_lanes(tree, *, size: int):
    return jax.tree_util.tree_map(
        lambda a: jnp.concatenate([a, jnp.broadcast_to(a[:1], (size - a.shape[0],) + a.shape[1:])]), tree)


@lazy_jit(static_argnames=("n", "shape"))
def _lanes(tree, *, n: int, shape: tuple | None = None):
    """The first n lanes of every leaf, reshaped to ``shape`` + its trailing axes if given."""
    cut = jax.tree_util.tree_map(lambda x: x[:n], tree)
    return cut if shape is None else jax.tree_util.tree_map(lambda x: x.reshape(shape + x.shape[1:]), cut)


def _polish(solved: dict, z0, aircraft, cond, atmosphere, tol, mode: str, max_iterations: int = 40) -> dict:
    """Re-solve the lanes that ran out of iterations with exact Jacobians (``method="newton"``).

    The secant method can crawl where the problem is nearly singular and not
    smooth: in this aircraft's coordinated turns the sideslip is weakly
    determined (the fin's angle, beta against rudder, is what counts) and
    the fin's drag has a kink at zero fin angle, right along that valley.
    Newton steps from the same start take a different path and finish such
    lanes in a few iterations. A lane takes the new answer only if its
    residual is smaller. Host-side (the stuck lanes are gathered into a small
    batch), so only for concrete inputs.
    """
    stuck = np.flatnonzero(np.asarray(solved["status"]) == TRIM_MAX_ITERATIONS)
    if stuck.size == 0:
        return solved
    m_ = int(stuck.size)
    size = batch_bucket(m_)
    take = np.concatenate([stuck, np.full(size - m_, stuck[0])])
    sub = _solve_batch(aircraft, jax.tree_util.tree_map(lambda a: a[take], cond), atmosphere, z0[take],
                       jnp.asarray(tol, solved["z"].dtype), jnp.asarray(max_iterations, jnp.int32), mode=mode,
                       method="newton")
    sub = jax.tree_util.tree_map(lambda a: a[:m_], sub)
    better = np.asarray(jnp.max(jnp.abs(sub["r"]), axis=-1) < jnp.max(jnp.abs(solved["r"][stuck]), axis=-1))
    out = {}
    for k, v in solved.items():
        new = sub[k] + solved["iterations"][stuck] if k == "iterations" else sub[k]
        pick = jnp.asarray(better).reshape((m_,) + (1,) * (v.ndim - 1))
        out[k] = v.at[stuck].set(jnp.where(pick, new, v[stuck]))
    return out


def minimum_airspeed(aircraft: Aircraft, altitude=0.0, flight_path_angle=0.0, bank_angle=0.0, flap=0.0, *,
                     low=5.0, high=150.0, rounds: int = 6, points: int = 15, atmosphere=None, method="broyden"):
    """Lowest airspeed [m/s] at which the aircraft trims, batched over conditions (host-side search).

    A k-section search on the trim status: each round trims ``points``
    airspeeds inside every bracket in one batched call and keeps the
    sub-interval where the status changes from infeasible to converged, so the
    bracket shrinks (points + 1)x per round (16^6: to about 1e-5 m/s from
    [5, 150]). It assumes one such change in the bracket (trimmable from the
    minimum speed up to ``high``), as on the front side of the power curve.
    Below the result the trim is infeasible; the returned limits say why
    (``LIMIT_STALL``: the stall speed; ``LIMIT_ELEVATOR_UP``: elevator-limited
    before the stall; ``LIMIT_THROTTLE_FULL``: power-limited).

    Args:
      altitude, flight_path_angle, bank_angle, flap: as for ``trim`` (broadcast together).
      low, high: bracket [m/s]; ``high`` must trim.
    Returns:
      (speed, limits): NumPy arrays of the broadcast shape; speed is NaN where
      ``high`` does not trim, limits are those of the fastest infeasible point found.
    """
    shape = np.broadcast_shapes(*(np.shape(v) for v in (altitude, flight_path_angle, bank_angle, flap)))
    conds = [np.broadcast_to(np.asarray(v, np.float64), shape).ravel() for v in (altitude, flight_path_angle,
                                                                                   bank_angle, flap)]
    n = conds[0].size
    lo = np.full(n, float(low))
    hi = np.full(n, float(high))
    kw = dict(atmosphere=atmosphere, method=method)
    top = trim(aircraft, hi, *conds[:2], bank_angle=conds[2], flap=conds[3], **kw)
    ok_top = np.asarray(top.converged)
    reason = np.where(ok_top, 0, np.asarray(top.limits))
    frac = np.arange(1, points + 1) / (points + 1)
    rep = [np.repeat(c, points) for c in conds]
    for _ in range(int(rounds)):
        speeds = (lo[:, None] + (hi - lo)[:, None] * frac[None, :]).ravel()
        res = trim(aircraft, speeds, *rep[:2], bank_angle=rep[2], flap=rep[3], **kw)
        ok = np.asarray(res.converged).reshape(n, points)
        lim = np.asarray(res.limits).reshape(n, points)
        grid = speeds.reshape(n, points)
        # the first converged point of each bracket; the one below it is the new low end
        first = np.where(ok.any(axis=1), np.argmax(ok, axis=1), points)
        new_hi = np.where(first < points, grid[np.arange(n), np.minimum(first, points - 1)], hi)
        below = first - 1
        new_lo = np.where(below >= 0, grid[np.arange(n), np.maximum(below, 0)], lo)
        reason = np.where((below >= 0) & ok_top, lim[np.arange(n), np.maximum(below, 0)], reason)
        lo, hi = new_lo, new_hi
    return np.where(ok_top, hi, np.nan).reshape(shape), reason.reshape(shape)

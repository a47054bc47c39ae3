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

Layout: ``trim_problem`` (the unknowns, the parametrisation and the residual
of one point), ``trim_solvers`` (the two solvers and the implicit derivative
rule) and this module (classification of each lane, batching and padding,
the polish pass, ``trim`` and ``minimum_airspeed``).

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

from jaxflight.analysis.trim_problem import (
    BANK_MAX,
    BETA_MAX,
    MODES,
    RESIDUALS,
    SATURATED,
    UNKNOWNS,
    TrimConditions,
    TrimResult,
    alpha_limits,
    describe_status,
    generic_start,
    inputs_ok,
    physical,
    rigid_body_derivative,
    steady_flight_state,
    trim_residual,
)
from jaxflight.analysis.trim_solvers import METHODS, SOLVERS, implicit_solution
from jaxflight.core import downwash, status
from jaxflight.core import vecmath as m
from jaxflight.core.aero import thrust_force
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA, STANDARD_GRAVITY
from jaxflight.core.compilation import batch_bucket, lazy_jit
from jaxflight.core.state import Controls, State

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


def _solve_point(aircraft, cond, atmosphere, z0, tol, max_iterations, *, mode, method):
    """Solve one point and classify it (no derivatives: the inputs arrive stop-gradiented)."""
    ok_in = inputs_ok(cond)
    safe = TrimConditions(
        airspeed=jnp.where(ok_in, cond.airspeed, 50.0), altitude=jnp.where(ok_in, cond.altitude, 0.0),
        flight_path_angle=jnp.where(ok_in, cond.flight_path_angle, 0.0),
        bank_angle=jnp.where(ok_in, cond.bank_angle, 0.0), turn_rate=jnp.where(ok_in, cond.turn_rate, 0.0),
        flap=jnp.where(ok_in, cond.flap, 0.0), gravity=jnp.where(ok_in, cond.gravity, STANDARD_GRAVITY))
    z0 = jnp.where(jnp.all(jnp.isfinite(z0)), z0, 0.0)
    with jax.named_scope("trim_solve"):
        z_star, r_star, stalled, iterations = SOLVERS[method]((aircraft, safe, atmosphere), z0, tol,
                                                               max_iterations, mode)
    r_max = jnp.max(jnp.abs(r_star))
    finite = jnp.isfinite(r_max) & jnp.all(jnp.isfinite(z_star))
    converged = ok_in & finite & (r_max < tol)

    t = jnp.tanh(z_star)
    bit = lambda c, b: jnp.where(c, b, 0)
    limits = (bit(t[0] > SATURATED, LIMIT_STALL) | bit(t[0] < -SATURATED, LIMIT_ALPHA_NEGATIVE)
              | bit(jnp.abs(t[1]) > SATURATED, LIMIT_SIDESLIP)
              | bit(t[2] > SATURATED, LIMIT_THROTTLE_FULL) | bit(t[2] < -SATURATED, LIMIT_THROTTLE_IDLE)
              | bit(t[3] < -SATURATED, LIMIT_ELEVATOR_UP) | bit(t[3] > SATURATED, LIMIT_ELEVATOR_DOWN)
              | bit(jnp.abs(t[4]) > SATURATED, LIMIT_AILERON) | bit(jnp.abs(t[5]) > SATURATED, LIMIT_RUDDER))
    if mode == "turn_rate":
        limits = limits | bit(jnp.abs(t[6]) > SATURATED, LIMIT_BANK)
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
    z = implicit_solution(mode, (aircraft, cond, atmosphere), z_star, converged)
    alpha, beta, throttle, elevator, aileron, rudder, bank, turn_rate = physical(aircraft, cond, z, mode)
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
    lag = downwash.with_lag(aircraft, y).lag  # the steady lag states (none for most aircraft)
    state = State(m.stack(y.position), m.stack(y.velocity), jnp.stack(y.quaternion, axis=-1), m.stack(y.omega),
                  jnp.zeros((), jnp.int32), jnp.stack(lag) if lag else None)
    zero = jnp.zeros_like(alpha)
    return dict(state=state, controls=controls, residual=jnp.max(jnp.abs(residual)), residual_vector=residual,
                alpha=alpha, beta=beta, pitch=theta, bank_angle=bank + zero, turn_rate=turn_rate + zero,
                airspeed=cond.airspeed, altitude=cond.altitude, flight_path_angle=cond.flight_path_angle,
                load_factor=jnp.where(lift[2] < 0.0, -lift_g, lift_g),
                thrust=thrust_force(aircraft, throttle, atmosphere.density(cond.altitude), v_body[0]))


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
    if method not in SOLVERS:
        raise ValueError(f"trim: method must be one of {', '.join(SOLVERS)}, got {method!r}")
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
        z0 = jax.vmap(lambda c: generic_start(c, mode, gravity.dtype))(cond)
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


__all__ = ["BANK_MAX", "BETA_MAX", "LIMIT_AILERON", "LIMIT_ALPHA_NEGATIVE", "LIMIT_BANK", "LIMIT_ELEVATOR_DOWN",
           "LIMIT_ELEVATOR_UP", "LIMIT_NAMES", "LIMIT_RUDDER", "LIMIT_SIDESLIP", "LIMIT_STALL", "LIMIT_THROTTLE_FULL",
           "LIMIT_THROTTLE_IDLE", "METHODS", "MODES", "RESIDUALS", "TRIM_CONVERGED", "TRIM_INFEASIBLE",
           "TRIM_MAX_ITERATIONS", "TRIM_NONFINITE", "TRIM_STATUS_NAMES", "UNKNOWNS", "TrimConditions", "TrimResult",
           "alpha_limits", "describe_status", "minimum_airspeed", "rigid_body_derivative", "steady_flight_state",
           "trim", "trim_residual"]

"""The trim solvers: Levenberg-Marquardt with Broyden or exact Jacobians, and the implicit derivative.

Each solver is written for ONE point: ``solver(params, z0, tol, max_iterations,
mode) -> (z, r, stall, iterations)`` with ``params = (aircraft, conditions,
atmosphere)`` and the residual of ``trim_problem``; ``trimming`` batches them.
``implicit_solution`` gives the solution its implicit-function-theorem
derivatives. See ``trimming``'s module docstring for the method.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxflight.analysis.trim_problem import physical_vector, residual_and_stall, residual_z

_LAMBDA0, _LAMBDA_MIN, _LAMBDA_MAX = 1e-6, 1e-12, 1e10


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


# --- the solvers ------------------------------------------------------------------------------

def _lm_trial(z, r, jac, lam):
    """The damped step's trial point: z + dz, (J^T J + lam diag(J^T J)) dz = -J^T r (Marquardt's scaling)."""
    jtj = jac.T @ jac
    diag = jnp.diagonal(jtj)
    damped = jtj + jnp.diag(lam * diag + 1e-14 * (1.0 + jnp.max(diag)))
    step = -_cholesky_solve(damped, jac.T @ r)
    return jnp.where(jnp.all(jnp.isfinite(step)), z + step, z)


def broyden_lm(params, z0, tol, max_iterations, mode: str):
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
    fx = functools.partial(residual_and_stall, mode=mode)
    to_x = lambda z: physical_vector(aircraft, cond, z, mode)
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


def newton_lm(params, z0, tol, max_iterations, mode: str):
    """Damped Gauss-Newton (Levenberg-Marquardt) on r(z) = 0 for one point, exact Jacobians.

    Each iteration evaluates r and dr/dz (``jax.jacfwd``) once, at the trial
    point; the trial is accepted if it lowers |r|^2 (then the damping drops
    5x, towards Gauss-Newton), else rejected (damping up 5x). The step solves
    (J^T J + lambda diag(J^T J)) dz = -J^T r (Marquardt's scaling).

    Returns:
      z (7,) best point, r (7,) its residual, stall () its stall flag, iterations () int32.
    """
    f = functools.partial(residual_z, mode=mode)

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
    _, stall = residual_and_stall(params, physical_vector(aircraft, cond, z, mode)[0], mode)
    return z, r, stall, jnp.maximum(it - 1, 0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def implicit_solution(mode, params, z_star, ok):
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
    f = functools.partial(residual_z, mode=mode)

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


implicit_solution.defjvp(_implicit_solution_jvp, symbolic_zeros=True)


SOLVERS = {"broyden": broyden_lm, "newton": newton_lm}
METHODS = tuple(SOLVERS)


__all__ = ["METHODS", "SOLVERS", "broyden_lm", "implicit_solution", "newton_lm"]

"""Time integrators for the rigid body: explicit Euler (the seed's), semi-implicit Euler, RK4.

They integrate every component of the ``Flat`` state, the lag states
(``Flat.lag``, none for most aircraft) included.

Each takes ``f(y) -> (dy/dt, aux)`` on ``Flat`` states and returns
``(y_after_dt, aux)``: the state after ``dt`` with the quaternion renormalised
to unit length, and the ``aux`` of the first evaluation, at the state at the
start of the step (the loads diagnostics of ``jaxflight.core.dynamics``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflight.core.checkpointing import remat_step
from jaxflight.core.dynamics import Flat, kinematic_rates
from jaxflight.core.vecmath import materialize, rsqrt

INTEGRATORS = ("euler", "semi_implicit", "rk4")


def _axpy(a, x, y):
    """y + a * x on matching pytrees."""
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def normalize_quaternion(y: Flat) -> Flat:
    w, x, yq, z = y.quaternion
    inv = rsqrt(w * w + x * x + yq * yq + z * z)
    return y._replace(quaternion=(w * inv, x * inv, yq * inv, z * inv))


def _finish(y: Flat) -> Flat:
    """The new state, quaternion renormalised, all 13 components computed in one XLA kernel.

    Without ``materialize`` XLA:CPU gives each component its own kernel, each
    recomputing the parts of the update it needs (see ``vecmath.materialize``).
    """
    y = normalize_quaternion(y)
    leaves, tree = jax.tree_util.tree_flatten(y)
    return jax.tree_util.tree_unflatten(tree, materialize(*leaves))


def euler(f, y: Flat, dt):
    """Explicit (forward) Euler: y + dt f(y)."""
    rate, aux = f(y)
    return _finish(_axpy(dt, rate, y)), aux


def semi_implicit(f, y: Flat, dt):
    """Semi-implicit (symplectic) Euler: velocities first, then positions with the new velocities."""
    rate, aux = f(y)
    velocity = _axpy(dt, rate.velocity, y.velocity)
    omega = _axpy(dt, rate.omega, y.omega)
    moved = y._replace(velocity=velocity, omega=omega)
    rate_new = kinematic_rates(moved)
    position = _axpy(dt, rate_new.position, y.position)
    quaternion = _axpy(dt, rate_new.quaternion, y.quaternion)
    lag = _axpy(dt, rate.lag, y.lag)  # the lag states (if any): explicit, like the velocities
    return _finish(Flat(position, velocity, quaternion, omega, lag)), aux


def rk4(f, y: Flat, dt):
    """Classical fourth-order Runge-Kutta.

    The four stages run as one ``lax.scan`` over their coefficients, so that
    the derivative f is traced and compiled once (stage one in the scan as
    well: with it outside, f was compiled twice and RK4's first call took
    about twice Euler's; unrolled, four times, for about 15 % more
    throughput). Stage i evaluates f at y + (c_i dt) k_{i-1}, c = (0, 1/2,
    1/2, 1) (stage one: y + 0 k_0 with k_0 = 0, which is y), and the increment
    is ((k1 + 2 k2) + 2 k3) + k4, over 6: the textbook arithmetic, term for
    term. The step's ``aux`` is the first stage's (the scan's output at
    index 0).

    Reverse mode: each stage is rematerialised (``checkpointing.remat_step``:
    the backward pass re-runs the stage from its input, keeping the body
    loads), whatever the rollout's policy. Saving the stages' residuals
    instead made the RK4 gradient 2.5x slower and its compile 2x longer
    (benchmarks/gradient_throughput.py, docs/gradients.md). Values and
    forward-mode derivatives do not change.
    """
    def stage(carry, coeffs):
        k_prev, acc = carry
        c, w = coeffs
        k, aux = f(_axpy(c * dt, k_prev, y))
        return (k, jax.tree_util.tree_map(lambda s, ki: s + w * ki, acc, k)), aux

    dtype = jnp.result_type(*jax.tree_util.tree_leaves(y), dt)
    zero = jax.tree_util.tree_map(lambda a: jnp.zeros(jnp.shape(a), dtype), y)
    coeffs = (jnp.array([0.0, 0.5, 0.5, 1.0], dtype), jnp.array([1.0, 2.0, 2.0, 1.0], dtype))
    (_, acc), aux = jax.lax.scan(remat_step(stage), (zero, zero), coeffs)
    aux = jax.tree_util.tree_map(lambda a: a[0], aux)
    return _finish(_axpy(dt, jax.tree_util.tree_map(lambda a: a / 6.0, acc), y)), aux


def get(name: str):
    """The integrator called ``name`` (one of ``INTEGRATORS``)."""
    table = {"euler": euler, "semi_implicit": semi_implicit, "rk4": rk4}
    if name not in table:
        raise ValueError(f"unknown integrator {name!r}; use one of {', '.join(INTEGRATORS)}")
    return table[name]

"""Derivative rules (issue 14): the element loads' custom JVP, the linear primitives, the checkpoint policies.

References: JAX's own derivative of the plain formulas (the element-vectorised loads, the unrolled
loop, ``jnp`` in place of each primitive) and central differences, in float64; at the singular
points (zero airspeed, flow along an element's normal, reverse flow, the tables' breakpoints) the
rule must agree with the formula's derivative and stay finite, and agree with the one-sided
differences where the function has a kink.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from tolerances import (
    CENTRAL_DIFFERENCE_ATOL,
    CENTRAL_DIFFERENCE_RTOL,
    CENTRAL_DIFFERENCE_SMOOTH_RTOL,
    DERIVATIVE_PATHS_ATOL,
    DERIVATIVE_PATHS_RTOL,
    F64_IDENTITY,
    F64_JACOBIAN_MODES,
    F64_LONG_CHAIN,
    F64_MOMENT_ATOL,
    F64_REORDERED,
    F64_SHORT_CHAIN,
)

import jaxflight as jf
from jaxflight.core import aero, checkpointing, element_rule, element_sums, elements
from jaxflight.core import vecmath as m
from jaxflight.core.dispersion import Dispersion

#: float64 agreement of two derivatives computed by different arithmetic (rule against formula).
RULE_TOL = dict(rtol=DERIVATIVE_PATHS_RTOL, atol=DERIVATIVE_PATHS_ATOL)
#: central differences (step 1e-6 in float64) against an exact derivative.
FD_TOL = dict(rtol=CENTRAL_DIFFERENCE_RTOL, atol=CENTRAL_DIFFERENCE_ATOL)


def _condition(v, w=(0.0, 0.0, 0.0), s=(0.1, -0.2, 0.15, 0.3), rho=1.1):
    as64 = lambda xs: tuple(jnp.asarray(x, jnp.float64) for x in xs)
    return as64(v), as64(w), as64(s), jnp.asarray(rho, jnp.float64)


def _loads(fn, params, force0=(150.0, 0.0, 0.0)):
    """(v, w, s, rho) -> the force, moment and angles of ``fn`` (the rule or a plain formula), as one vector."""
    def f(v, w, s, rho):
        force, moment, alphas, _ = fn(params, v, w, s, rho, tuple(jnp.asarray(x, jnp.float64) for x in force0))
        return jnp.concatenate([jnp.stack(force), jnp.stack(moment), jnp.stack(alphas)])
    return jax.jit(f)


def _unrolled(params, *args):
    """The unrolled loop as a plain formula (JAX differentiates the forward kernel's own code)."""
    out = element_sums.unrolled_element_sum(params, *args)
    return out[0], out[1], out[2], out[3]


def _tangents(cond, rng):
    return tuple(tuple(jnp.asarray(x) for x in rng.standard_normal(len(c))) if isinstance(c, tuple)
                 else jnp.asarray(rng.standard_normal()) for c in cond)


def _central(f, primals, tangents, h=1e-6):
    shift = lambda s: jax.tree_util.tree_map(lambda p, t: p + s * h * t, primals, tangents)
    return (f(*shift(1.0)) - f(*shift(-1.0))) / (2 * h)


def _aircraft(kind):
    if kind == "seed":
        return jf.bourg("seed")
    return jf.bourg()


#: flight conditions: body-frame air velocity [m/s] and rates [rad/s]
CONDITIONS = {
    "cruise": ((50.0, 2.0, -3.0), (0.1, -0.2, 0.05)),
    "sideslip_rates": ((40.0, -12.0, 6.0), (0.6, 0.3, -0.4)),
    "post_stall": ((20.0, 1.0, -25.0), (0.0, 0.5, 0.0)),
    "near_normal_flow": ((0.3, 0.2, -40.0), (0.0, 0.0, 0.0)),  # about 90 deg on the wing, off the kink
    "reverse_flow": ((-45.0, 3.0, 4.0), (0.05, 0.0, 0.1)),  # about 180 deg, off the branch cut
}


@pytest.mark.parametrize("kind", ["default", "seed"])
def test_element_rule_matches_formula_derivatives_and_central_differences(x64, kind):
    """All CONDITIONS at once (vmapped): the rule's JVP against JAX's JVP of the vectorised formula
    and of the unrolled loop (the forward kernel's own code), central differences of the value, and
    its VJP against the formula's VJP and against its own JVP (<ct, J t> = <J^T ct, t>)."""
    ac = _aircraft(kind)
    params = elements.element_params(ac)
    conds = [_condition(*CONDITIONS[k]) for k in CONDITIONS]
    cond = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *conds)
    rule, vectorised, unrolled = (_loads(fn, params) for fn in (element_rule.summed_element_loads,
                                                                element_sums.vectorised_element_sum, _unrolled))
    rng = np.random.default_rng(1)
    t = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.standard_normal(x.shape)), cond)
    jvp = lambda f: jax.jit(jax.vmap(lambda c, tc: jax.jvp(f, c, tc)))
    value, d_rule = jvp(rule)(cond, t)
    _, d_vec = jvp(vectorised)(cond, t)
    np.testing.assert_allclose(value, jax.vmap(unrolled)(*cond), rtol=F64_IDENTITY, atol=F64_IDENTITY)
    np.testing.assert_allclose(d_rule, d_vec, **RULE_TOL)
    if kind == "default":  # the forward kernel's own code, differentiated (slow to compile: once)
        np.testing.assert_allclose(d_rule, jvp(unrolled)(cond, t)[1], **RULE_TOL)
    np.testing.assert_allclose(d_rule, jax.vmap(lambda c, tc: _central(unrolled, c, tc))(cond, t), **FD_TOL)
    # reverse mode: the formula's VJP, and the transpose of the rule's own JVP
    ct = jnp.asarray(rng.standard_normal(value.shape))
    vjp = lambda f: jax.jit(jax.vmap(lambda c, g: jax.vjp(f, *c)[1](g)))
    back, back_formula = vjp(rule)(cond, ct), vjp(vectorised)(cond, ct)
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(back_formula)):
        np.testing.assert_allclose(a, b, **RULE_TOL)
    lhs = jnp.sum(ct * d_rule, axis=1)
    rhs = sum(x * y for x, y in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(t)))
    np.testing.assert_allclose(lhs, rhs, rtol=F64_JACOBIAN_MODES)


def test_element_rule_at_singular_points_is_finite_and_the_formulas(x64):
    """Exactly at the model's singular points (zero airspeed, flow along the wing's normal, flow
    straight from behind: the angle's branch cut) the rule equals the formula's derivative (the
    double-where guards give zero where the flow has no direction) and stays finite in both modes."""
    ac = jf.bourg()
    params = elements.element_params(ac)
    points = [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((0.0, 0.0, -40.0), (0.0, 0.0, 0.0)),
              ((-45.0, 0.0, 0.0), (0.0, 0.0, 0.0))]
    cond = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[_condition(v, w, s=(0.0,) * 4) for v, w in points])
    rule, vectorised = _loads(element_rule.summed_element_loads, params), _loads(element_sums.vectorised_element_sum, params)
    rng = np.random.default_rng(7)
    t = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.standard_normal(x.shape)), cond)
    jvp = lambda f: jax.jit(jax.vmap(lambda c, tc: jax.jvp(f, c, tc)[1]))
    d_rule = jvp(rule)(cond, t)
    assert np.all(np.isfinite(d_rule))
    np.testing.assert_allclose(d_rule, jvp(vectorised)(cond, t), **RULE_TOL)
    grads = jax.jit(jax.vmap(jax.grad(lambda *c: jnp.sum(rule(*c)[:6] ** 2), argnums=(0, 1, 2, 3))))(*cond)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in jax.tree_util.tree_leaves(grads))
    np.testing.assert_allclose(d_rule[0, :6], 0.0, atol=F64_IDENTITY)  # at rest: F ~ |v| v has zero derivative


def test_lookup_derivative_at_breakpoints_is_a_one_sided_slope(x64):
    """At a table breakpoint (a kink) the derivative is one of the two one-sided slopes."""
    from jaxflight.core.tables import coefficients

    table = jax.tree_util.tree_map(lambda x: x[0], jf.bourg().tables)
    knots = np.asarray(table.knots)
    real = knots[knots <= float(table.alpha_max) + 1e-9]
    f = jax.jit(lambda a: jnp.stack(coefficients(a, jnp.sin(jnp.radians(a)), jnp.cos(jnp.radians(a)), 0.0, table)))
    h = 1e-7
    for k in real[1:-1]:
        a = jnp.asarray(float(k))
        _, d = jax.jvp(f, (a,), (jnp.ones(()),))
        left, right = (f(a) - f(a - h)) / h, (f(a + h) - f(a)) / h
        for i in range(2):
            assert np.isfinite(float(d[i]))
            assert min(abs(float(d[i] - left[i])), abs(float(d[i] - right[i]))) < 1e-5, (k, i)


def test_element_rule_with_parameter_tangents_and_a_dispersion(x64):
    """Tangents on the element parameters (the fit's case) take the generic path; a dispersed lane
    (tuples with None and neutral floats, a CG offset) differentiates like the baked aircraft."""
    ac = jf.bourg()
    disp = Dispersion(cg_offset=(0.05, -0.01, 0.02), cl_scale=(1.05,) + (None,) * (ac.num_elements - 1),
                      cd_offset=jnp.full(ac.num_elements, 0.003), incidence_offset=jnp.linspace(-0.01, 0.01, 8))
    v, w, s, rho = _condition(*CONDITIONS["sideslip_rates"])
    f0 = (jnp.asarray(120.0), jnp.asarray(0.0), jnp.asarray(0.0))

    def make(fn):
        @jax.jit
        def f(cl, incidence, v):
            params = elements.element_params(ac.replace(tables=ac.tables.replace(cl=cl), incidence=incidence), disp)
            force, moment, alphas, _ = fn(params, v, w, s, rho, f0)
            return jnp.concatenate([jnp.stack(force), jnp.stack(moment), jnp.stack(alphas)])
        return f

    rule, plain = make(element_rule.summed_element_loads), make(element_sums.vectorised_element_sum)
    primals = (ac.tables.cl, ac.incidence, v)
    rng = np.random.default_rng(3)
    t = (jnp.asarray(rng.standard_normal(ac.tables.cl.shape)), jnp.asarray(rng.standard_normal(8) * 0.01),
         tuple(jnp.asarray(x) for x in rng.standard_normal(3)))
    _, d_rule = jax.jvp(rule, primals, t)
    np.testing.assert_allclose(d_rule, jax.jvp(plain, primals, t)[1], **RULE_TOL)
    np.testing.assert_allclose(d_rule, _central(rule, primals, t), **FD_TOL)
    # the lane's derivative with respect to the flight condition is the baked aircraft's
    baked = jf.apply_dispersion(ac, disp)
    u = jf.Controls(throttle=0.5, aileron=0.1)
    lane = jax.jacfwd(lambda v: jnp.stack(aero.body_loads(ac, v, w, u, rho, disp)[0] + aero.body_loads(
        ac, v, w, u, rho, disp)[1]))(v)
    ref = jax.jacfwd(lambda v: jnp.stack(aero.body_loads(baked, v, w, u, rho)[0] + aero.body_loads(
        baked, v, w, u, rho)[1]))(v)
    np.testing.assert_allclose(jnp.stack(lane), jnp.stack(ref), rtol=DERIVATIVE_PATHS_RTOL, atol=F64_MOMENT_ATOL)


def _two_element_aircraft():
    """A wing panel (finite wing, flap) and a rotating fin: every branch of the element model, small."""
    alpha = [-8.0, -4.0, 0.0, 4.0, 8.0, 12.0, 16.0]
    wing = {"alpha": alpha, "cl": [-0.5, -0.2, 0.2, 0.57, 0.9, 1.2, 1.3], "cd": [0.01, 0.007, 0.005, 0.009, 0.013,
                                                                                0.023, 0.05],
            "cl_down": [0.0, 0.4, 0.8, 1.0, 1.4, 1.6, 1.7], "cd_down": [0.007, 0.005, 0.006, 0.015, 0.022, 0.04,
                                                                         0.1]}
    fin = {"alpha": [0.0, 4.0, 8.0, 12.0, 16.0], "cl": [0.0, 0.4, 0.7, 0.95, 1.1],
           "cd": [0.003, 0.007, 0.01, 0.018, 0.04], "symmetric": True}
    return jf.aircraft_from_dict({
        "name": "two", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
        "propulsion": {"max_thrust": 500.0}, "tables": {"wing": wing, "fin": fin},
        "elements": [
            {"name": "wing", "mass": 50.0, "position": [0.5, 1.0, 0.1], "inertia": [1.0, 1.0, 1.0], "area": 4.0,
             "incidence": -2.0, "dihedral": 3.0, "table": "wing", "aspect_ratio": 6.0, "stall_warning": True,
             "deflection": {"flap": 1.0, "aileron": -1.0}},
            {"name": "fin", "mass": 5.0, "position": [-3.0, 0.0, 0.6], "inertia": [0.1, 0.1, 0.1], "area": 1.0,
             "dihedral": 90.0, "table": "fin", "rotation": {"rudder": -15.0}}]})


def test_check_grads_body_loads_orders_1_and_2(x64):
    ac = _two_element_aircraft()
    controls = jf.Controls(throttle=0.6, aileron=0.1, elevator=-0.2, rudder=0.15, flap=0.3)

    @jax.jit
    def f(v, w, rho, u):
        force, moment, _, _ = aero.body_loads(ac, tuple(v), tuple(w), u, rho)
        return jnp.concatenate([jnp.stack(force), jnp.stack(moment)])

    args = (jnp.array([48.0, 3.0, -4.0]), jnp.array([0.2, -0.1, 0.3]), jnp.asarray(1.05), controls)
    check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-4)
    # second order in forward mode (reverse-over-forward of this rule compiles for ~20 s even here)
    check_grads(f, args, order=2, modes=("fwd",), eps=1e-4)


# ------------------------------------------------------------------------------------ primitives


def _wide(x):
    return jnp.stack([x, 2.0 * x + 1.0, jnp.sin(x)])


@pytest.mark.parametrize("batching", ["none", "vmap0", "vmap1", "nested"])
def test_linear_primitives_against_jnp(x64, batching):
    """materialize (identity), sum_along (sum) and spread (broadcast) against their jnp formulas: values,
    and both modes to second order, under vmap along either axis."""
    def ours(x):
        a, b, c = m.materialize(*_wide(x))
        s = m.sum_along(0, a * b, jnp.cos(c))
        e = m.spread(3, s[0], s[1])
        return jnp.sum(e[0] * e[1], axis=0) * a[0]

    def reference(x):
        a, b, c = _wide(x)
        s = (jnp.sum(a * b, axis=0), jnp.sum(jnp.cos(c), axis=0))
        e = (jnp.broadcast_to(s[0], (3,) + s[0].shape), jnp.broadcast_to(s[1], (3,) + s[1].shape))
        return jnp.sum(e[0] * e[1], axis=0) * a[0]

    x = jnp.linspace(-1.0, 1.0, 8).reshape(4, 2)
    wrap = {"none": lambda f: f, "vmap0": jax.vmap, "vmap1": lambda f: jax.vmap(f, in_axes=1),
            "nested": lambda f: jax.vmap(jax.vmap(f, in_axes=1))}[batching]
    if batching == "nested":
        x = jnp.stack([x, 2.0 * x])
    np.testing.assert_allclose(wrap(ours)(x), wrap(reference)(x), rtol=F64_SHORT_CHAIN)
    check_grads(jax.jit(wrap(ours)), (x,), order=2, modes=("fwd", "rev"))
    np.testing.assert_allclose(jax.grad(lambda y: jnp.sum(wrap(ours)(y)))(x),
                               jax.grad(lambda y: jnp.sum(wrap(reference)(y)))(x), rtol=F64_IDENTITY)


def test_max_min_clip_values_and_derivatives(x64):
    x = jnp.linspace(-2.0, 2.0, 41)
    y = 0.3 * jnp.ones_like(x)
    np.testing.assert_array_equal(m.maximum(x, y), jnp.maximum(x, y))
    np.testing.assert_array_equal(m.minimum(x, y), jnp.minimum(x, y))
    np.testing.assert_array_equal(m.clip(x, -1.0, 1.0), jnp.clip(x, -1.0, 1.0))
    assert np.isnan(float(m.maximum(jnp.nan, 1.0))) and np.isnan(float(m.clip(jnp.nan, 0.0, 1.0)))
    away = np.abs(np.asarray(x) - 0.3) > 1e-9
    for ours, ref in ((m.maximum, jnp.maximum), (m.minimum, jnp.minimum)):
        g = jax.vmap(jax.grad(ours, argnums=(0, 1)))(x, y)
        g_ref = jax.vmap(jax.grad(ref, argnums=(0, 1)))(x, y)
        for a, b in zip(g, g_ref):
            np.testing.assert_array_equal(np.asarray(a)[away], np.asarray(b)[away])
        # at a tie: the first argument's derivative, no half-and-half split
        assert jax.grad(ours, argnums=(0, 1))(0.3, 0.3) == (1.0, 0.0)
    assert float(jax.grad(lambda v: m.clip(v, -1.0, 1.0))(1.0)) == 1.0


# ------------------------------------------------------------------------------------ checkpointing


@pytest.mark.parametrize("n", [1, 2, 7, 64, 100, 1000])
def test_level_sizes_cover_the_loop(n):
    for levels in (2, 3, 5):
        sizes = checkpointing.level_sizes(n, levels)
        assert math.prod(sizes) >= n and math.prod(sizes[1:]) < max(n, 2) or len(sizes) == 1
    policy = checkpointing.resolve("recursive", n)
    sizes = checkpointing.level_sizes(n, policy.levels, policy.segment) if isinstance(policy, checkpointing.Nested) \
        else (n,)
    assert math.prod(sizes) >= n and all(s <= 2 for s in sizes[1:])


def test_scan_policies_agree_with_lax_scan(x64):
    """Every policy gives lax.scan's values and gradients (a nonlinear toy loop with per-step xs and ys)."""
    def f(c, x):
        c = c + 0.05 * jnp.sin(c * x[0]) + 0.01 * x[1]
        return c, jnp.sum(c * c)

    xs = (jnp.linspace(0.5, 1.5, 37), jnp.cos(jnp.arange(37.0)))
    c0 = jnp.array([0.3, -0.7, 1.1])

    def loss(c, xs, policy):
        final, ys = checkpointing.scan(f, c, xs, checkpoint=policy)
        return jnp.sum(final ** 3) + jnp.sum(ys * jnp.arange(37.0))

    ref_value = loss(c0, xs, "none")
    ref_grad = jax.grad(loss, argnums=(0, 1))(c0, xs, "none")
    for policy in ("step", "sqrt", "recursive", checkpointing.Nested(3), checkpointing.Nested(2, segment=4), None):
        assert float(loss(c0, xs, policy)) == pytest.approx(float(ref_value), rel=F64_REORDERED)
        for a, b in zip(jax.tree_util.tree_leaves(jax.grad(loss, argnums=(0, 1))(c0, xs, policy)),
                        jax.tree_util.tree_leaves(ref_grad)):
            np.testing.assert_allclose(a, b, rtol=F64_IDENTITY)
    with pytest.raises(ValueError, match="checkpoint="):
        checkpointing.scan(f, c0, xs, checkpoint="binomial")


def test_rollout_checkpoint_policies_same_values_and_gradients(x64):
    """rollout(checkpoint=...): the same values and gradients with every policy (Euler; the nested
    ones over the records), and for RK4 the default against central differences."""
    ac = _two_element_aircraft()
    state = jf.initial_state(altitude=900.0, airspeed=50.0, angular_velocity=(0.05, 0.02, -0.03))

    def loss(elevator, policy, integrator="euler"):
        u = jf.Controls(throttle=0.5, elevator=elevator)
        final, traj = jf.rollout(ac, state, u, 0.02, 18, record_every=2, integrator=integrator, checkpoint=policy)
        return final.position[2] + 0.1 * jnp.sum(traj.velocity[:, 2])

    g = {p: jax.jit(jax.value_and_grad(lambda e, p=p: loss(e, p)))(0.05) for p in ("none", "step", "sqrt")}
    for p, (value, grad) in g.items():
        assert float(value) == float(g["none"][0]), p
        assert float(grad) == pytest.approx(float(g["none"][1]), rel=F64_LONG_CHAIN), p
    for integrator in ("euler", "rk4"):
        grad = jax.jit(jax.grad(lambda e: loss(e, "step", integrator)))(0.05)
        value = jax.jit(lambda e: loss(e, "none", integrator))
        central = (value(0.05 + 1e-4) - value(0.05 - 1e-4)) / 2e-4  # a larger step: the loss is ~1e3
        assert float(grad) == pytest.approx(float(central), rel=CENTRAL_DIFFERENCE_SMOOTH_RTOL)
    with pytest.raises(ValueError, match="checkpoint="):
        jf.rollout(ac, state, jf.Controls(), 0.01, 4, checkpoint="all")


def test_loads_kernels_agree_in_values_and_gradients(x64):
    """rollout(loads_kernel="vectorised") (the fit's and trim's choice) flies the same aircraft as the
    default unrolled kernel: the same states and state Jacobians with respect to the elevator, with a
    dispersion (RK4 evaluates the same loads function at each stage)."""
    ac = jf.bourg()
    state = jf.initial_state(altitude=900.0, airspeed=50.0, roll=0.2, angular_velocity=(0.05, 0.02, -0.03))
    disp = Dispersion(mass_scale=1.03, cg_offset=(0.02, 0.0, -0.01), thrust_scale=0.95)

    def final(elevator, kernel, steps=20):
        u = jf.Controls(throttle=0.55, elevator=elevator, aileron=0.05)
        s, _ = jf.rollout(ac, state, u, 0.02, steps, dispersion=disp, loads_kernel=kernel,
                          record_every=steps)
        return jnp.concatenate([s.position, s.velocity, s.quaternion, s.angular_velocity])

    a, b = (final(-0.05, k) for k in ("unrolled", "vectorised"))
    np.testing.assert_allclose(a, b, rtol=F64_IDENTITY, atol=F64_LONG_CHAIN)
    ja, jb = (jax.jacfwd(lambda e, k=k: final(e, k))(-0.05) for k in ("unrolled", "vectorised"))
    np.testing.assert_allclose(ja, jb, **RULE_TOL)
    with pytest.raises(ValueError, match="kernel="):
        jf.rollout(ac, state, jf.Controls(), 0.01, 4, loads_kernel="looped")


def test_nested_policies_keep_less_memory_through_rollout():
    """XLA's temp buffer of a 2048-step rollout gradient (one record of all the steps, where the
    nesting must reach inside the record): "sqrt" keeps under a third of what "step" keeps and
    "recursive" under half (measured: 124, 28 and 60 kB, of which ~20 kB do not depend on the steps)."""
    ac = _two_element_aircraft()
    state = jf.initial_state(altitude=900.0, airspeed=50.0)

    def temp_bytes(policy, steps=2048):
        def loss(elevator):
            u = jf.Controls(throttle=0.5, elevator=elevator)
            final, _ = jf.rollout(ac, state, u, 0.01, steps, record_every=steps, checkpoint=policy)
            return final.position[2]
        compiled = jax.jit(jax.grad(loss)).lower(jnp.float32(0.05)).compile()
        return compiled.memory_analysis().temp_size_in_bytes

    temp = {p: temp_bytes(p) for p in ("step", "sqrt", "recursive")}
    assert temp["sqrt"] < temp["step"] / 3 and temp["recursive"] < temp["step"] / 2, temp

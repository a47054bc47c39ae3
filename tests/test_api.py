"""Public API contracts: batching, recompilation, gradients, controls modes, status flags, attitude."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from tolerances import F64_IDENTITY, F64_REORDERED, F64_SHORT_CHAIN

import jaxflight as jf
from jaxflight.core import api as sim
from jaxflight.core import vecmath


def random_states(key, n):
    k = jax.random.split(key, 5)
    return jf.State(
        position=jnp.stack([jnp.zeros(n), jnp.zeros(n), 500.0 + 2000.0 * jax.random.uniform(k[0], (n,))], -1),
        velocity=jnp.array([50.0, 0.0, 0.0]) + 8.0 * jax.random.normal(k[1], (n, 3)),
        quaternion=jf.quaternion_from_euler(*(0.3 * jax.random.normal(k[2], (3, n)))),
        angular_velocity=0.3 * jax.random.normal(k[3], (n, 3)),
    )


def test_vmap_over_1000_states_equals_unbatched(x64):
    aircraft = jf.bourg()
    states = random_states(jax.random.PRNGKey(0), 1000)
    controls = jf.Controls(throttle=0.6, elevator=-0.1, rudder=0.2)
    batched = jax.vmap(lambda s: jf.step(aircraft, s, controls, 0.01, integrator="semi_implicit"))(states)
    for i in (0, 17, 999):
        lane = jax.tree_util.tree_map(lambda x: x[i], states)
        single = jf.step(aircraft, lane, controls, 0.01, integrator="semi_implicit")
        for a, b in zip(jax.tree_util.tree_leaves(single), jax.tree_util.tree_leaves(batched)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[i], rtol=F64_SHORT_CHAIN, atol=F64_SHORT_CHAIN)
    loads = jax.vmap(lambda s: jf.loads(aircraft, s, controls))(states)
    assert loads.force.shape == (1000, 3) and loads.alpha_deg.shape == (1000, 8) and loads.stall.shape == (1000,)


def test_vmap_over_aircraft(x64):
    base = jf.bourg()
    scales = jnp.array([0.9, 1.0, 1.1])
    fleet = jax.vmap(lambda s: base.replace(element_mass=base.element_mass * s).with_mass_properties())(scales)
    state = jf.initial_state(altitude=1000.0, airspeed=50.0)
    out = jax.vmap(lambda a: jf.loads(a, state, jf.Controls()))(fleet)
    weight = -np.asarray(out.force[:, 2] - out.force_body[:, 2])  # world z of aero is body z here (level)
    np.testing.assert_allclose(weight, float(base.mass) * 9.80665 * np.asarray(scales), rtol=F64_IDENTITY)


def test_second_call_with_new_values_does_not_recompile():
    aircraft = jf.bourg()
    f = jax.jit(jax.vmap(lambda s: jf.rollout(aircraft, s, jf.Controls(throttle=0.5), 0.01, 20)[0]))
    f(random_states(jax.random.PRNGKey(1), 64))
    f(random_states(jax.random.PRNGKey(2), 64))
    assert f._cache_size() == 1
    state = jf.initial_state()
    jf.step(aircraft, state, jf.Controls(throttle=0.3), 0.01)
    before = sim._step_impl._cache_size()
    jf.step(aircraft, state.replace(velocity=state.velocity * 1.1), jf.Controls(throttle=0.7), 0.02)
    assert sim._step_impl._cache_size() == before


def test_float32_by_default_float64_with_x64():
    out = jf.step(jf.bourg(), jf.initial_state(), jf.Controls(), 0.01)
    assert out.position.dtype == jnp.float32
    with jax.enable_x64(True):
        out = jf.step(jf.bourg(), jf.initial_state(), jf.Controls(), 0.01)
        assert out.position.dtype == jnp.float64


def _generic_state():
    return jf.State(jnp.array([10.0, -5.0, 800.0]), jnp.array([48.0, 3.0, -2.0]),
                    jf.quaternion_from_euler(0.1, 0.05, 0.3), jnp.array([0.05, -0.03, 0.02]))


def test_check_grads_loads(bourg64):
    controls = jf.Controls(throttle=0.6, aileron=0.1, elevator=-0.2, rudder=0.15, flap=0.3)
    state = _generic_state()
    f_state = lambda s: jf.loads(bourg64, s, controls).force
    check_grads(f_state, (state,), order=1, modes=("fwd", "rev"), eps=1e-6)
    f_controls = lambda c: jf.loads(bourg64, state, c).moment
    check_grads(f_controls, (controls,), order=1, modes=("fwd", "rev"), eps=1e-6)

    def f_params(area, incidence, cl, mass):
        a = bourg64.replace(area=area, incidence=incidence, tables=bourg64.tables.replace(cl=cl),
                            element_mass=mass).with_mass_properties()
        out = jf.loads(a, state, controls)
        return jnp.concatenate([out.force, out.moment])

    check_grads(f_params, (bourg64.area, bourg64.incidence, bourg64.tables.cl, bourg64.element_mass),
                order=1, modes=("fwd", "rev"), eps=1e-6)


def test_check_grads_rollout(bourg64):
    controls = jf.Controls(throttle=0.6, elevator=-0.1)

    @jax.jit  # one compilation per transformation that check_grads applies
    def final_position(state, throttle, mass):
        a = bourg64.replace(element_mass=mass).with_mass_properties()
        s, _ = jf.rollout(a, state, controls.replace(throttle=throttle), 0.01, 100, integrator="semi_implicit",
                          record_every=100)
        return jnp.concatenate([s.position, s.velocity, s.angular_velocity])

    check_grads(final_position, (_generic_state(), 0.6, bourg64.element_mass), order=1, modes=("rev",), eps=1e-6)


def test_no_nan_gradient_at_zero_airspeed(bourg64):
    state = jf.State(jnp.array([0.0, 0.0, 100.0]), jnp.zeros(3), jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(3))

    def f(s, c):
        final, _ = jf.rollout(bourg64, s, c, 0.01, 10, record_every=10)
        return jnp.sum(final.velocity ** 2) + jnp.sum(jf.loads(bourg64, s, c).force)

    g_state, g_controls = jax.grad(f, argnums=(0, 1))(state, jf.Controls(throttle=0.5))
    for leaf in jax.tree_util.tree_leaves((g_state, g_controls)):
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_controls_constant_schedule_and_function_agree(bourg64):
    state, n = jf.initial_state(altitude=1000.0, airspeed=50.0), 40
    const = jf.Controls(throttle=0.5, elevator=-0.1)
    a, _ = jf.rollout(bourg64, state, const, 0.01, n)
    sched = jax.tree_util.tree_map(lambda x: jnp.full((n,), x), const)
    b, _ = jf.rollout(bourg64, state, sched, 0.01, n)
    c, _ = jf.rollout(bourg64, state, lambda t, s: const, 0.01, n)
    for other in (b, c):
        np.testing.assert_allclose(np.asarray(other.position), np.asarray(a.position), rtol=F64_REORDERED)
    # A schedule really is applied step by step: elevator up for the second half only.
    half = jf.Controls(throttle=jnp.full((n,), 0.5), elevator=jnp.where(jnp.arange(n) < n // 2, 0.0, -1.0))
    fn = lambda t, s: jf.Controls(throttle=0.5, elevator=jnp.where(t < (n // 2) * 0.01 - 1e-9, 0.0, -1.0))
    d, _ = jf.rollout(bourg64, state, half, 0.01, n)
    e, _ = jf.rollout(bourg64, state, fn, 0.01, n)
    np.testing.assert_allclose(np.asarray(d.angular_velocity), np.asarray(e.angular_velocity), rtol=F64_IDENTITY)


def test_record_every_and_trajectory_times(bourg64):
    state = jf.initial_state(altitude=1000.0, airspeed=50.0)
    final, traj = jf.rollout(bourg64, state, jf.Controls(throttle=0.5), 0.01, 60, record_every=20)
    assert traj.position.shape == (3, 3)
    _, every = jf.rollout(bourg64, state, jf.Controls(throttle=0.5), 0.01, 60)
    np.testing.assert_allclose(np.asarray(traj.position), np.asarray(every.position)[19::20], rtol=F64_SHORT_CHAIN)
    np.testing.assert_allclose(np.asarray(final.position), np.asarray(every.position)[-1], rtol=F64_SHORT_CHAIN)
    with pytest.raises(ValueError, match="multiple of record_every"):
        jf.rollout(bourg64, state, jf.Controls(), 0.01, 50, record_every=20)


def test_eager_calls_reject_bad_dt_and_nonfinite_state():
    aircraft, state = jf.bourg(), jf.initial_state()
    with pytest.raises(ValueError, match="dt must be"):
        jf.step(aircraft, state, jf.Controls(), 0.0)
    with pytest.raises(ValueError, match="dt must be"):
        jf.rollout(aircraft, state, jf.Controls(), -0.01, 10)
    with pytest.raises(ValueError, match="velocity is not finite"):
        jf.step(aircraft, state.replace(velocity=jnp.array([jnp.nan, 0.0, 0.0])), jf.Controls(), 0.01)
    with pytest.raises(ValueError, match="unknown integrator"):
        jf.step(aircraft, state, jf.Controls(), 0.01, integrator="leapfrog")


def test_inside_jit_bad_lanes_are_flagged_and_isolated():
    aircraft = jf.bourg()
    states = random_states(jax.random.PRNGKey(3), 8)
    poisoned = states.replace(velocity=states.velocity.at[3, 0].set(jnp.nan))
    run = jax.jit(jax.vmap(lambda s, dt: jf.rollout(aircraft, s, jf.Controls(throttle=0.5), dt, 50, record_every=10)[0]))
    dts = jnp.full((8,), 0.01).at[5].set(-1.0)
    clean = run(states, jnp.full((8,), 0.01))
    out = run(poisoned, dts)
    status = np.asarray(out.status)
    assert status[3] & jf.STATUS_NONFINITE_INPUT and status[5] & jf.STATUS_INVALID_DT
    assert np.count_nonzero(status) == 2
    good = [i for i in range(8) if i not in (3, 5)]
    np.testing.assert_array_equal(np.asarray(out.position)[good], np.asarray(clean.position)[good])
    for leaf in jax.tree_util.tree_leaves(out):  # the NaN given in lane 3 stays there, flagged; no new NaN
        assert np.all(np.isfinite(np.delete(np.asarray(leaf), 3, axis=0)))
    np.testing.assert_array_equal(np.asarray(out.position)[5], np.asarray(states.position)[5])  # not advanced


def test_diverging_lane_is_frozen_at_last_finite_state():
    aircraft = jf.bourg()
    states = random_states(jax.random.PRNGKey(4), 4)
    # A huge spin rate makes explicit Euler blow up within a few steps.
    states = states.replace(angular_velocity=states.angular_velocity.at[2].set(jnp.array([1e18, 1e18, 1e18])))
    final, traj = jax.vmap(lambda s: jf.rollout(aircraft, s, jf.Controls(), 0.5, 40, record_every=4))(states)
    status = np.asarray(final.status)
    assert status[2] & jf.STATUS_NONFINITE and np.count_nonzero(status) == 1
    for leaf in jax.tree_util.tree_leaves((final, traj)):
        assert np.all(np.isfinite(np.asarray(leaf)))


@pytest.mark.parametrize("roll,pitch,heading", [(0.3, 0.0, 0.0), (0.0, 0.4, 0.0), (0.0, 0.0, 0.5),
                                                (-0.7, 0.2, 2.9), (1.2, -1.0, -2.0)])
def test_attitude_conversion_round_trip_and_meaning(x64, roll, pitch, heading):
    q = jf.quaternion_from_euler(roll, pitch, heading)
    np.testing.assert_allclose(jf.euler_from_quaternion(q), (roll, pitch, heading), atol=F64_IDENTITY)
    nose = np.asarray(vecmath.stack(vecmath.quat_rotate(tuple(q), (1.0, 0.0, 0.0))))
    left_wing = np.asarray(vecmath.stack(vecmath.quat_rotate(tuple(q), (0.0, 1.0, 0.0))))
    assert nose[2] == pytest.approx(math.sin(pitch))  # pitch up: nose up
    assert math.atan2(-nose[1], nose[0]) == pytest.approx(heading)  # heading right: towards world -y
    if pitch == 0.0:
        assert left_wing[2] == pytest.approx(math.sin(roll))  # roll right: left wing up

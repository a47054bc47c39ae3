"""The stepping layer: dispersions applied inside the step, first-evaluation diagnostics, the Flight loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import (
    F32_SHORT_CHAIN,
    F64_IDENTITY,
    F64_LOADS_ATOL,
    F64_LONG_CHAIN,
    F64_ROLLOUT,
    F64_ROLLOUT_POSITION_ATOL,
)

import jaxflight as jf
from jaxflight.core import stepping
from jaxflight.core.dispersion import Dispersion, apply_dispersion
from jaxflight.core.dynamics import derivative, flatten_state

#: float64 agreement of two orderings of the same arithmetic.
TOL64 = dict(rtol=F64_LONG_CHAIN, atol=F64_LOADS_ATOL)


def _dispersion(ac, key=0):
    """A dispersion touching every field, mixing arrays, tuples with None and neutral floats."""
    r = np.random.default_rng(key)
    e = ac.num_elements
    cl = tuple(float(x) for x in 1.0 + 0.1 * r.standard_normal(e))
    return Dispersion(mass_scale=1.07, inertia_scale=0.93, cg_offset=(0.05, -0.02, 0.03), thrust_scale=1.1,
                      cl_scale=cl, cl_offset=jnp.asarray(0.02 * r.standard_normal(e)),
                      cd_scale=(1.3,) + (None,) * (e - 1), cd_offset=jnp.asarray(0.01 * np.abs(r.standard_normal(e))),
                      incidence_offset=jnp.asarray(np.radians(0.5 * r.standard_normal(e))))


@pytest.mark.parametrize("sideslip", [0.0, 0.3])
def test_dispersion_in_the_step_equals_the_baked_aircraft(x64, sideslip):
    ac = jf.bourg()
    d = _dispersion(ac)
    baked = apply_dispersion(ac, d)
    state = jf.initial_state(altitude=800.0, airspeed=50.0, pitch=0.1, roll=0.2, angular_velocity=(0.1, -0.2, 0.05))
    state = state.replace(velocity=state.velocity + jnp.array([0.0, -50.0 * sideslip, 1.0]))
    u = jf.Controls(throttle=0.4, aileron=0.2, elevator=-0.1, rudder=0.3, flap=0.5)
    wind = (1.0, -2.0, 0.5)
    y = flatten_state(state)
    rate_a, diag_a = derivative(ac, y, u, jf.ISA(), wind, dispersion=d)
    rate_b, diag_b = derivative(baked, y, u, jf.ISA(), wind)
    for a, b in zip(jax.tree_util.tree_leaves((rate_a, diag_a)), jax.tree_util.tree_leaves((rate_b, diag_b))):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), **TOL64)
    # and it is not the nominal aircraft
    rate_n, _ = derivative(ac, y, u, jf.ISA(), wind)
    assert abs(float(rate_n.omega[1]) - float(rate_a.omega[1])) > 1e-3
    la = jf.loads(ac, state, u, wind=jnp.asarray(wind), dispersion=d)
    lb = jf.loads(baked, state, u, wind=jnp.asarray(wind))
    np.testing.assert_allclose(la.force, lb.force, **TOL64)


@pytest.mark.parametrize("integrator", ["euler", "semi_implicit", "rk4"])
def test_advance_reports_the_loads_at_the_start_of_the_step(x64, integrator):
    ac = jf.bourg()
    state = jf.initial_state(altitude=1000.0, airspeed=55.0, pitch=0.05, angular_velocity=(0.2, 0.1, -0.1))
    u = jf.Controls(throttle=0.3, elevator=0.2, aileron=0.1)
    y_next, diag = stepping.advance(ac, flatten_state(state), u, 0.01, integrator=integrator)
    ref = jf.loads(ac, state, u)
    np.testing.assert_allclose(jnp.stack(diag.force_body), ref.force_body, **TOL64)
    np.testing.assert_allclose(jnp.stack(diag.alpha_deg), ref.alpha_deg, **TOL64)
    np.testing.assert_allclose(diag.airspeed, 55.0, rtol=F64_IDENTITY)
    np.testing.assert_allclose(diag.load_factor, ref.force_body[2] / (ac.mass * 9.80665), **TOL64)
    # the step itself is the public step's
    ref_next = jf.step(ac, state, u, 0.01, integrator=integrator)
    np.testing.assert_allclose(jnp.stack(y_next.position), ref_next.position, **TOL64)


def test_rollout_with_dispersion_equals_rollout_of_the_baked_aircraft(x64):
    ac = jf.bourg()
    d = _dispersion(ac, key=3)
    state = jf.initial_state(altitude=1000.0, airspeed=55.0)
    u = jf.Controls(throttle=0.05, elevator=0.25)
    a, _ = jf.rollout(ac, state, u, 0.01, 200, dispersion=d, integrator="rk4")
    b, _ = jf.rollout(apply_dispersion(ac, d), state, u, 0.01, 200, integrator="rk4")
    np.testing.assert_allclose(a.position, b.position, rtol=F64_ROLLOUT, atol=F64_ROLLOUT_POSITION_ATOL)
    np.testing.assert_allclose(a.quaternion, b.quaternion, rtol=F64_ROLLOUT, atol=F64_ROLLOUT)


def test_a_fleet_is_one_aircraft_plus_per_lane_dispersions():
    """vmap over dispersions only: lanes differ, each equals its own baked aircraft (float32)."""
    ac = jf.bourg()
    n = 4
    d = Dispersion(mass_scale=jnp.linspace(0.9, 1.1, n), cg_offset=(jnp.linspace(-0.05, 0.05, n), jnp.zeros(n), jnp.zeros(n)))
    state = jf.initial_state(altitude=1000.0, airspeed=55.0)
    u = jf.Controls(throttle=0.05, elevator=0.25)
    fleet = jax.jit(jax.vmap(lambda dd: jf.rollout(ac, state, u, 0.01, 100, dispersion=dd)[0].position[2]))(d)
    for i in range(n):
        di = jax.tree_util.tree_map(lambda x: x[i], d)
        one = jf.rollout(apply_dispersion(ac, di), state, u, 0.01, 100)[0].position[2]
        np.testing.assert_allclose(float(fleet[i]), float(one), rtol=F32_SHORT_CHAIN)
    assert len(set(np.round(np.asarray(fleet), 3).tolist())) == n


def test_the_monte_carlo_lane_flies_the_dispersion_it_drew(x64):
    """A drawn Monte Carlo lane (autopilot, wind, gust, turbulence, dispersion) flies as the baked aircraft does.

    The lane's ``Flight`` applies its ``Dispersion`` inside the step; the same flight with the
    aircraft of ``apply_dispersion`` (tables scaled, mass properties replaced) and no dispersion
    is an independent computation of the same physics: 2 s of flight agree to float64 rounding.
    """
    from jaxflight import montecarlo as mc
    from jaxflight.montecarlo.engine import LaneModel

    model = LaneModel(mc.default_scenario())
    p, carry = model.init(jax.random.PRNGKey(0), jnp.int32(5))
    d = p.dispersion
    assert d.mass_scale is not None and d.incidence_offset is not None and d.cl_scale is not None
    flight = model.flight(p)
    baked = flight.replace(aircraft=apply_dispersion(model.aircraft, d), dispersion=None)
    fly = jax.jit(lambda f: stepping.fly_steps(f, carry, 0, 200)[0].y)
    a, b = fly(flight), fly(baked)
    moved = float(jnp.hypot(a.position[0] - carry.y.position[0], a.position[1] - carry.y.position[1]))
    assert moved > 50.0  # it flew (about 110 m in 2 s)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), **TOL64)
    # and the comparison tells aircraft apart: the same lane on the nominal plane flies elsewhere
    nominal = fly(flight.replace(dispersion=None))
    gap = max(abs(float(u) - float(v)) for u, v in zip(nominal.position, a.position))
    assert gap > 0.1, gap  # [m]

def test_sample_dispersion_draws_the_spec_distributions():
    """``sample_dispersion``'s draws have the spec's distributions (scipy's truncated normal and uniform)."""
    from scipy import stats

    from jaxflight.core.dispersion import DispersionSpec, Distribution, ElementGroupSpec, sample_dispersion

    ac = jf.bourg()
    wing = ("port flap", "starboard flap")
    # one group: a later group holding the same elements would reset these fields (see sample_dispersion)
    spec = DispersionSpec(mass_scale=Distribution("normal", 1.0, 0.04, 0.85, 1.15),
                          thrust_scale=Distribution("uniform", 0.9, 1.1),
                          elements=(ElementGroupSpec(wing, cd_scale=Distribution("normal", 1.0, 0.1),
                                                     incidence_deg=Distribution("normal", 0.0, 0.2)),))
    n = 4096
    d = jax.jit(jax.vmap(lambda k: sample_dispersion(k, spec, ac)))(jax.random.split(jax.random.PRNGKey(3), n))
    assert d.inertia_scale is None and d.cg_offset is None  # constant and neutral: not dispersed
    members = [ac.element_names.index(e) for e in wing]
    assert all(np.all(np.asarray(d.cl_scale[e]) == 1.0) for e in members)  # a group's unset fields are neutral
    for ref, x in ((stats.truncnorm(-3.75, 3.75, loc=1.0, scale=0.04), d.mass_scale),
                   (stats.uniform(0.9, 0.2), d.thrust_scale),
                   (stats.norm(1.0, 0.1), d.cd_scale[members[0]]),
                   (stats.norm(0.0, np.radians(0.2)), d.incidence_offset[members[1]])):
        x = np.asarray(x, np.float64)
        assert abs(x.mean() - ref.mean()) < 4.0 * ref.std() / np.sqrt(n)
        assert abs(x.std() / ref.std() - 1.0) < 4.0 * np.sqrt(0.5 / n) * 1.5  # kurtosis margin
        assert stats.kstest(x, ref.cdf).pvalue > 1e-3
    assert not np.array_equal(np.asarray(d.cd_scale[members[0]]), np.asarray(d.cd_scale[members[1]]))
    assert not np.array_equal(np.asarray(d.incidence_offset[members[0]]), np.asarray(d.incidence_offset[members[1]]))
    others = [e for e in range(ac.num_elements) if e not in members]
    assert all(d.cl_scale[e] is None and d.cd_scale[e] is None and d.incidence_offset[e] is None for e in others)


def test_element_groups_compose():
    """Two groups over the same elements both act: scales multiply, offsets map through, incidences add.

    The shipped scenario has a wing C_L / C_D group and a panel-incidence group over the same
    panels; a lane must fly both (an earlier version let the second reset the first).
    """
    from jaxflight.core.dispersion import DispersionSpec, Distribution, ElementGroupSpec, sample_dispersion

    ac = jf.bourg()
    wing = ("port aileron", "starboard aileron")
    c = lambda v: Distribution("normal", v, 0.0)  # noqa: E731 - a constant draw
    spec = DispersionSpec(elements=(
        ElementGroupSpec(elements=wing, cl_scale=c(1.1), cl_offset=c(0.02), incidence_deg=c(0.5), shared=True),
        ElementGroupSpec(elements=wing, cl_scale=c(0.9), cl_offset=c(-0.01), incidence_deg=c(0.25)),
    ))
    d = sample_dispersion(jax.random.PRNGKey(0), spec, ac)
    for e, name in enumerate(ac.element_names):
        if name in wing:
            np.testing.assert_allclose(d.cl_scale[e], 1.1 * 0.9, rtol=F64_IDENTITY)
            np.testing.assert_allclose(d.cl_offset[e], 0.9 * 0.02 - 0.01, rtol=F64_IDENTITY)
            np.testing.assert_allclose(d.incidence_offset[e], np.radians(0.75), rtol=F64_IDENTITY)
        else:
            assert d.cl_scale[e] is None and d.incidence_offset[e] is None
    # the default scenario's wing C_L and C_D draws survive its incidence group
    from jaxflight import montecarlo as mc
    from jaxflight.montecarlo.engine import LaneModel

    p, _ = LaneModel(mc.default_scenario()).init(jax.random.PRNGKey(0), jnp.int32(1))
    wing_e = [ac.element_names.index(n) for n in ("port aileron", "port flap")]
    for field in ("cl_scale", "cd_scale"):
        values = [float(getattr(p.dispersion, field)[e]) for e in wing_e]
        assert values[0] == values[1] != 1.0, (field, values)  # one shared wing-wide draw, not reset to 1

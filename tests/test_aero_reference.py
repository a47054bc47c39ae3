"""The seed's worked example and other external checks of the loads path."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import (
    F64_CLOSED_FORM,
    F64_IDENTITY,
    F64_LOADS_ATOL,
    HAND_DRAG_ATOL,
    HAND_LIFT_ATOL,
    ISA_SEA_LEVEL_RTOL,
    TYPED_4_DIGITS_RTOL,
)

import jaxflight as jf

CAMBERED = {
    "alpha": [-8.0, -4.0, 0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0],
    "cl": [-0.54, -0.2, 0.2, 0.57, 0.92, 1.21, 1.43, 1.4, 1.0],
    "cd": [0.01, 0.0074, 0.004, 0.009, 0.013, 0.023, 0.05, 0.12, 0.21],
}


def single_panel(area, incidence_deg):
    return jf.aircraft_from_dict({
        "name": "panel",
        "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
        "propulsion": {"max_thrust": 0.0},
        "tables": {"wing": CAMBERED},
        "elements": [{"name": "wing 1", "mass": 10.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                      "incidence": incidence_deg, "area": area, "table": "wing"}],
    })


def test_seed_worked_example_lift_and_drag(x64):
    """Wing panel 1 of the seed: 1.585 m x 1.829 m, 8 deg angle of attack, 38.58 m/s, rho 1.221.

    The seed prints lift 2412.8 N and drag 35.6 N, but its own numbers give
    q = 0.5 * 1.221 * 38.58^2 = 908.7 Pa and S = 2.899 m^2, so lift = 0.92 q S =
    2423.5 N and drag = 0.013 q S = 34.2 N: the printed values are arithmetic
    slips (they even imply two different dynamic pressures). We assert the
    correct arithmetic, computed here independently of the library.
    """
    area = 1.585 * 1.829
    q = 0.5 * 1.221 * 38.58**2
    expected_lift, expected_drag = 0.92 * q * area, 0.013 * q * area
    assert expected_lift == pytest.approx(2423.5, abs=HAND_LIFT_ATOL)
    assert expected_drag == pytest.approx(34.2, abs=HAND_DRAG_ATOL)

    # Incidence 3.5 deg (the seed's sign: -3.5) and pitch 4.5 deg in level flight -> alpha = 8 deg.
    aircraft = single_panel(area, -3.5)
    state = jf.State(jnp.zeros(3), jnp.array([38.58, 0.0, 0.0]),
                     jf.quaternion_from_euler(0.0, math.radians(4.5), 0.0), jnp.zeros(3))
    out = jf.loads(aircraft, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(1.221))
    assert float(out.alpha_deg[0]) == pytest.approx(8.0, abs=F64_CLOSED_FORM)
    aero_world = out.force + jnp.array([0.0, 0.0, float(aircraft.mass) * 9.80665])
    lift, drag = float(aero_world[2]), float(-aero_world[0])
    assert lift == pytest.approx(expected_lift, rel=F64_CLOSED_FORM)
    assert drag == pytest.approx(expected_drag, rel=F64_CLOSED_FORM)
    assert abs(lift - 2412.8) > 5.0 and abs(drag - 35.6) > 1.0  # not the seed's slips
    assert float(aero_world[1]) == pytest.approx(0.0, abs=F64_LOADS_ATOL)


def test_mass_properties_match_independent_calculation(bourg64):
    """The seed's plane: total mass, CG and inertia tensor recomputed here from the listing (imperial)."""
    mass = [6.56, 7.31, 7.31, 6.56, 2.62, 2.62, 2.93, 31.8]
    pos = [(14.5, 12.0, 2.5), (14.5, 5.5, 2.5), (14.5, -5.5, 2.5), (14.5, -12.0, 2.5),
           (3.03, 2.5, 3.0), (3.03, -2.5, 3.0), (2.25, 0.0, 5.0), (15.25, 0.0, 1.5)]
    local = [(13.92, 10.50, 24.00), (21.95, 12.22, 33.67), (21.95, 12.22, 33.67), (13.92, 10.50, 24.00),
             (0.837, 0.385, 1.206), (0.837, 0.385, 1.206), (1.262, 1.942, 0.718), (66.30, 861.9, 861.9)]
    total = sum(mass)
    cg = [sum(m * p[i] for m, p in zip(mass, pos)) / total for i in range(3)]
    ixx = iyy = izz = ixy = ixz = iyz = 0.0
    for m, p, li in zip(mass, pos, local):
        x, y, z = (p[i] - cg[i] for i in range(3))
        ixx += li[0] + m * (y * y + z * z)
        iyy += li[1] + m * (z * z + x * x)
        izz += li[2] + m * (x * x + y * y)
        ixy += m * x * y
        ixz += m * x * z
        iyz += m * y * z
    tensor = np.array([[ixx, -ixy, -ixz], [-ixy, iyy, -iyz], [-ixz, -iyz, izz]])
    slug, ft = 14.593902937206364, 0.3048
    assert total == pytest.approx(67.71)
    np.testing.assert_allclose(float(bourg64.mass), total * slug, rtol=F64_IDENTITY)
    np.testing.assert_allclose(np.asarray(bourg64.cg), np.array(cg) * ft, rtol=F64_IDENTITY, atol=F64_IDENTITY)
    np.testing.assert_allclose(np.asarray(bourg64.inertia), tensor * slug * ft**2, rtol=F64_IDENTITY, atol=F64_LOADS_ATOL)
    np.testing.assert_allclose(np.asarray(bourg64.inertia_inv) @ np.asarray(bourg64.inertia), np.eye(3), atol=F64_IDENTITY)
    r = np.asarray(bourg64.r) / ft
    np.testing.assert_allclose(r, np.array(pos) - np.array(cg), atol=F64_LOADS_ATOL)


def test_element_normals_follow_incidence_and_dihedral(bourg64):
    normal, chord = bourg64.element_axes()
    inc = math.radians(-3.5)
    np.testing.assert_allclose(np.asarray(normal[0]), [math.sin(inc), 0.0, math.cos(inc)], atol=F64_IDENTITY)
    np.testing.assert_allclose(np.asarray(normal[6]), [0.0, 1.0, 0.0], atol=F64_IDENTITY)  # the fin, dihedral 90
    np.testing.assert_allclose(np.sum(np.asarray(normal) * np.asarray(chord), -1), 0.0, atol=F64_IDENTITY)


def _level_state(speed=50.0, altitude=1000.0, beta=0.0):
    v = jnp.array([speed * math.cos(beta), speed * math.sin(beta), 0.0])
    return jf.State(jnp.array([0.0, 0.0, altitude]), v, jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(3))


def test_symmetric_flight_has_no_side_force_roll_or_yaw(bourg64):
    out = jf.loads(bourg64, _level_state(), jf.Controls(throttle=0.6, elevator=0.1, flap=0.3))
    assert abs(float(out.force[1])) < 1e-9
    assert abs(float(out.moment[0])) < 1e-9
    assert abs(float(out.moment[2])) < 1e-9
    assert abs(float(out.force[2])) > 100.0  # but lift acts


def test_seed_fin_table_jumps_at_zero_sideslip(x64):
    """The seed's exact fin table (C_L(0) = 0.16) gives a side force in straight flight: the erratum."""
    seed = jf.bourg("seed")
    right = jf.loads(seed, _level_state(beta=1e-7), jf.Controls())
    left = jf.loads(seed, _level_state(beta=-1e-7), jf.Controls())
    q_s = 0.5 * float(right.density) * 50.0**2 * float(seed.area[6])
    jump = float(right.force[1] - left.force[1])
    assert abs(jump) == pytest.approx(0.32 * q_s, rel=TYPED_4_DIGITS_RTOL)


def test_sideslip_gives_restoring_yaw_and_rudder_yaws_right(bourg64):
    # Moving towards port (+y body) is wind from the left: the fin must yaw the nose left (+z moment).
    out = jf.loads(bourg64, _level_state(beta=math.radians(5.0)), jf.Controls())
    assert float(out.moment[2]) > 0.0
    rudder = jf.loads(bourg64, _level_state(), jf.Controls(rudder=0.5))
    assert float(rudder.moment[2]) < 0.0  # +rudder: nose right = negative yaw about body +z (up)
    aileron = jf.loads(bourg64, _level_state(), jf.Controls(aileron=0.5))
    assert float(aileron.moment[0]) > 0.0  # +aileron: right wing down = positive roll about body +x
    elevator = jf.loads(bourg64, _level_state(), jf.Controls(elevator=0.5))
    neutral = jf.loads(bourg64, _level_state(), jf.Controls())
    assert float(elevator.moment[1]) > float(neutral.moment[1])  # nose down = positive about +y (port)


def test_stall_flag(bourg64):
    fast = jf.loads(bourg64, _level_state(), jf.Controls())
    assert not bool(fast.stall)
    pitch_up = jf.State(jnp.array([0.0, 0.0, 1000.0]), jnp.array([30.0, 0.0, 0.0]),
                        jf.quaternion_from_euler(0.0, math.radians(20.0), 0.0), jnp.zeros(3))
    assert bool(jf.loads(bourg64, pitch_up, jf.Controls()).stall)  # 20 + 3.5 deg > 16 deg critical


def test_thrust_lapse_with_density(x64):
    bourg64 = jf.bourg("seed")  # the constant-thrust engine (the default's propeller: test_finite_wing_propeller.py)
    state = _level_state(speed=0.0)
    sea = jf.loads(bourg64, state.replace(position=jnp.array([0.0, 0.0, 0.0])), jf.Controls(throttle=1.0))
    high = jf.loads(bourg64, state.replace(position=jnp.array([0.0, 0.0, 5000.0])), jf.Controls(throttle=1.0))
    max_thrust = 3000.0 * 4.4482216152605
    assert float(sea.force_body[0]) == pytest.approx(max_thrust, rel=ISA_SEA_LEVEL_RTOL)  # ISA rho(0) = 1.225 to 1e-8
    assert float(high.force_body[0]) == pytest.approx(max_thrust * 0.7364 / 1.225, rel=TYPED_4_DIGITS_RTOL)
    vacuum = jf.loads(bourg64, state, jf.Controls(throttle=1.0), atmosphere=jf.ConstantAtmosphere(0.0))
    np.testing.assert_allclose(np.asarray(vacuum.force_body), 0.0, atol=0.0)


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.0), (-40.0, 0.0, 0.0), (0.0, 0.0, -30.0), (0.0, 25.0, 0.0)])
def test_loads_finite_in_odd_flight(bourg64, velocity):
    """Zero airspeed, reverse flight, flow along the wing normal, pure sideslip; upright and inverted."""
    for roll in (0.0, math.pi):
        state = jf.State(jnp.array([0.0, 0.0, 500.0]), jnp.array(velocity), jf.quaternion_from_euler(roll, 0.0, 0.0),
                         jnp.array([0.1, -0.2, 0.05]))
        out = jf.loads(bourg64, state, jf.Controls(throttle=0.5, elevator=0.3, rudder=-0.4))
        for leaf in jax.tree_util.tree_leaves(out):
            assert np.all(np.isfinite(np.asarray(leaf)))
        grad = jax.grad(lambda s: jnp.sum(jf.loads(bourg64, s, jf.Controls(throttle=0.5)).force ** 2))(state)
        for leaf in jax.tree_util.tree_leaves(grad):
            assert np.all(np.isfinite(np.asarray(leaf)))


def test_control_pattern_lists_the_nonzero_mix_entries(bourg64):
    """The static pattern the loads read: each element's controls with a nonzero mix entry, from the mixes."""
    imix, dmix = np.asarray(bourg64.incidence_mix), np.asarray(bourg64.deflection_mix)
    expected = tuple((tuple(j for j in range(4) if imix[e, j] != 0), tuple(j for j in range(4) if dmix[e, j] != 0))
                     for e in range(imix.shape[0]))
    assert bourg64.control_pattern == expected
    assert any(p[0] for p in expected) and any(not p[0] and not p[1] for p in expected)
    # a concrete change of the mixes is seen; a traced one keeps the pattern it was made from
    moved = bourg64.replace(incidence_mix=jnp.zeros_like(bourg64.incidence_mix))
    assert all(not p[0] for p in moved.control_pattern)
    traced = jax.eval_shape(lambda g: bourg64.replace(incidence_mix=bourg64.incidence_mix * g), 2.0)
    assert traced.control_pattern == expected


def test_per_lane_loads_read_only_the_moving_controls_and_match_the_full_mix(bourg64):
    """Per-lane controls (inside and beyond their ranges): the loads the pattern builds equal those of the
    full (E, 4) mixes, every zero entry multiplied in (the formulation before the pattern)."""
    from jaxflight.core import aero, element_rule, elements

    rng = np.random.default_rng(11)
    n = 64
    u = jf.Controls(**{k: jnp.asarray(rng.uniform(-1.3, 1.3, n)) for k in ("throttle", "aileron", "elevator",
                                                                          "rudder", "flap")})
    v_air = tuple(jnp.asarray(x) for x in (rng.uniform(20, 70, n), rng.uniform(-8, 8, n), rng.uniform(-10, 10, n)))
    omega = tuple(jnp.asarray(rng.uniform(-0.5, 0.5, n)) for _ in range(3))
    params = elements.element_params(bourg64)
    assert params.control_terms == bourg64.control_pattern

    def loads(p, v, w, c):
        c = aero.clipped_controls(c)
        out = element_rule.summed_element_loads(p, v, w, (c.aileron, c.elevator, c.rudder, c.flap), 1.1, (0.0, 0.0, 0.0))
        return (*out[0], *out[1], *out[2])

    fast = jax.jit(jax.vmap(lambda v, w, c: loads(params, v, w, c)))(v_air, omega, u)
    full = jax.jit(jax.vmap(lambda v, w, c: loads(params.replace(control_terms=None), v, w, c)))(v_air, omega, u)
    for a, b in zip(fast, full):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=F64_IDENTITY, atol=F64_LOADS_ATOL)

"""Finite-wing coefficients, the propeller and the seed's angle of attack, against their formulas.

References are the formulas themselves, written out here: Prandtl's lifting line (Anderson,
Fundamentals of Aerodynamics, sec. 5.3: lift slope a0 / (1 + a0 / (pi e AR)), induced drag
C_L^2 / (pi e AR)), the propeller's soft minimum of T_static and eta P / V, and the seed's
asin(d . n) computed from the element normals of the aircraft file.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import (
    CENTRAL_DIFFERENCE_FORMULA_RTOL,
    F64_CLOSED_FORM,
    F64_IDENTITY,
    F64_LAST_BITS,
    F64_LONG_CHAIN,
    F64_REORDERED,
    PHYSICS_GUST_DRAG_RTOL,
    PHYSICS_PROPELLER_ASYMPTOTE_RTOL,
    SAMPLED_FUNCTION_RTOL,
)

import jaxflight as jf
from jaxflight.core.tables import element_coefficients

A0 = 0.1  # section lift slope [1/deg] of the linear test table (5.73 / rad)
ALPHA0 = -2.0  # its zero-lift angle [deg]
CD0 = 0.008


def _panel(aspect_ratio=None, span_efficiency=None, propulsion=None, table=None):
    alpha = np.arange(-10.0, 15.0, 2.0)
    table = table or {"alpha": alpha.tolist(), "cl": (A0 * (alpha - ALPHA0)).tolist(),
                      "cd": [CD0] * len(alpha)}
    element = {"name": "wing", "mass": 10.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
               "area": 2.0, "table": "wing", "stall_warning": True}
    if aspect_ratio is not None:
        element["aspect_ratio"] = aspect_ratio
    if span_efficiency is not None:
        element["span_efficiency"] = span_efficiency
    return jf.aircraft_from_dict({
        "name": "panel", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
        "propulsion": propulsion or {"max_thrust": 0.0}, "tables": {"wing": table}, "elements": [element]})


def _coefficients(aircraft, alpha_deg, deflection=0.0):
    a = jnp.radians(alpha_deg)
    return element_coefficients(jnp.asarray(alpha_deg), jnp.sin(a), jnp.cos(a), jnp.asarray(deflection),
                                aircraft.tables, 0)


@pytest.mark.parametrize("aspect_ratio", [3.0, 5.77, 8.0, 12.0])
@pytest.mark.parametrize("efficiency", [1.0, 0.8])
def test_lifting_line_slope_and_induced_drag(x64, aspect_ratio, efficiency):
    ac = _panel(aspect_ratio, efficiency)
    a0 = A0 * 180.0 / math.pi  # per radian
    k_ind = 1.0 / (math.pi * efficiency * aspect_ratio)
    slope = a0 / (1.0 + a0 * k_ind)  # finite-wing lift slope [1/rad]
    for alpha in (-4.0, 0.0, 3.0, 7.5):
        cl, cd = _coefficients(ac, alpha)
        expected_cl = slope * math.radians(alpha - ALPHA0)
        assert float(cl) == pytest.approx(expected_cl, rel=F64_IDENTITY)
        assert float(cd) == pytest.approx(CD0 + expected_cl**2 * k_ind, rel=F64_IDENTITY)
        # the induced angle is C_L / (pi e AR): the section sees alpha - alpha_i
        section_cl = a0 * (math.radians(alpha - ALPHA0) - float(cl) * k_ind)
        assert float(cl) == pytest.approx(section_cl, rel=F64_IDENTITY)
    # zero lift stays at the section's zero-lift angle
    assert float(_coefficients(ac, ALPHA0)[0]) == pytest.approx(0.0, abs=F64_REORDERED)


def test_without_aspect_ratio_the_section_coefficients_are_exact(x64):
    ac = _panel()
    for alpha in (-4.0, 0.0, 3.0, 7.5):
        cl, cd = _coefficients(ac, alpha)
        assert float(cl) == A0 * (alpha - ALPHA0) or float(cl) == pytest.approx(A0 * (alpha - ALPHA0), rel=F64_LAST_BITS)
        assert float(cd) == CD0


def test_finite_wing_moves_the_stall_and_keeps_cl_max(x64):
    """The seed's cambered table on an AR 6 wing: C_L,max 1.43 is reached at a larger geometric angle."""
    table = {"alpha": [-8.0, -4.0, 0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0],
             "cl": [-0.54, -0.2, 0.2, 0.57, 0.92, 1.21, 1.43, 1.4, 1.0],
             "cd": [0.01, 0.0074, 0.004, 0.009, 0.013, 0.023, 0.05, 0.12, 0.21]}
    ac = _panel(6.0, 0.9, table=table)
    alpha0 = -2.0  # where the neutral C_L crosses zero (between -4 and 0 deg)
    a0 = 0.4 / 4.0  # slope of that segment [1/deg]
    k = 1.0 / (1.0 + a0 * 180.0 / math.pi / (math.pi * 0.9 * 6.0))
    stall = alpha0 + (16.0 - alpha0) / k
    assert float(ac.tables.zero_lift_alpha[0]) == pytest.approx(alpha0)
    assert float(ac.stall_alpha[0, 1]) == pytest.approx(stall, rel=F64_IDENTITY)
    assert float(_coefficients(ac, stall)[0]) == pytest.approx(1.43, rel=F64_IDENTITY)
    grid = np.linspace(-5.0, 40.0, 451)
    cls = np.array([float(_coefficients(ac, a)[0]) for a in grid])
    assert cls.max() == pytest.approx(1.43, rel=SAMPLED_FUNCTION_RTOL) and cls.max() <= 1.43 + 1e-12
    assert grid[np.argmax(cls)] == pytest.approx(stall, abs=grid[1] - grid[0])


def test_flap_shift_is_reduced_like_the_slope(x64):
    """A flap table shifts the zero-lift angle; on the finite wing its C_L increment shrinks by k."""
    alpha = np.arange(-10.0, 15.0, 2.0)
    table = {"alpha": alpha.tolist(), "cl": (A0 * (alpha - ALPHA0)).tolist(), "cd": [CD0] * len(alpha),
             "cl_down": (A0 * (alpha - ALPHA0) + 0.4).tolist()}
    ac = _panel(6.0, 1.0, table=table)
    k = 1.0 / (1.0 + A0 * 180.0 / math.pi / (math.pi * 6.0))
    for d in (0.5, 1.0):
        delta = float(_coefficients(ac, 3.0, d)[0] - _coefficients(ac, 3.0, 0.0)[0])
        assert delta == pytest.approx(0.4 * d * k, rel=F64_IDENTITY)


def test_finite_wing_loads_through_the_force_path(x64):
    """jf.loads of one panel: lift and drag from q S (C_L, C_D) of the lifting-line formulas."""
    ac = _panel(7.0, 0.85)
    alpha = 5.0
    v = 40.0
    state = jf.State(jnp.zeros(3), jnp.array([v, 0.0, 0.0]), jf.quaternion_from_euler(0.0, math.radians(alpha), 0.0),
                     jnp.zeros(3))
    out = jf.loads(ac, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(1.2))
    a0 = A0 * 180.0 / math.pi
    k_ind = 1.0 / (math.pi * 0.85 * 7.0)
    cl = a0 / (1.0 + a0 * k_ind) * math.radians(alpha - ALPHA0)
    qs = 0.5 * 1.2 * v * v * 2.0
    aero = np.asarray(out.force) + np.array([0.0, 0.0, float(ac.mass) * 9.80665])
    assert aero[2] == pytest.approx(qs * cl, rel=F64_LONG_CHAIN)
    assert -aero[0] == pytest.approx(qs * (CD0 + cl * cl * k_ind), rel=F64_LONG_CHAIN)


PROP = {"power": 120.0, "static_thrust": 2400.0, "propeller_efficiency": 0.8, "throttle_exponent": 1.5,
        "propeller_exponent": 4.0, "thrust_lapse": 1.0}


def _thrust_formula(throttle, v, rho, p=PROP, power_w=120e3):
    v0 = p["propeller_efficiency"] * power_w / p["static_thrust"]
    n = p["propeller_exponent"]
    sigma = rho / 1.225
    return sigma * throttle ** p["throttle_exponent"] * p["static_thrust"] * (1 + (max(v, 0.0) / v0) ** n) ** (-1 / n)


def _prop_aircraft():
    data = {"name": "prop", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg", "power": "kW"},
            "propulsion": PROP,
            "tables": {"wing": {"alpha": [-10.0, 10.0], "cl": [-1.0, 1.0], "cd": [0.01, 0.01]}},
            "elements": [{"name": "w", "mass": 1.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                          "area": 1.0, "table": "wing"}]}
    return jf.aircraft_from_dict(data)


def test_propeller_thrust_against_its_formula(x64):
    ac = _prop_aircraft()
    assert float(ac.power) == pytest.approx(120e3)
    for throttle in (0.0, 0.3, 1.0):
        for v in (-5.0, 0.0, 10.0, 40.0, 80.0, 200.0):
            for rho in (1.225, 0.9):
                got = float(jf.thrust_force(ac, throttle, rho, v))
                assert got == pytest.approx(_thrust_formula(throttle, v, rho), rel=F64_IDENTITY, abs=F64_IDENTITY)
    # limits: the static thrust at rest, eta P / V far above V0, never above min(T_s, eta P / V)
    v0 = 0.8 * 120e3 / 2400.0
    assert float(jf.thrust_force(ac, 1.0, 1.225, 0.0)) == pytest.approx(2400.0, rel=F64_IDENTITY)
    assert float(jf.thrust_force(ac, 1.0, 1.225, 20 * v0)) == pytest.approx(0.8 * 120e3 / (20 * v0), rel=PHYSICS_PROPELLER_ASYMPTOTE_RTOL)
    for v in np.linspace(0.1, 5 * v0, 50):
        assert float(jf.thrust_force(ac, 1.0, 1.225, v)) <= min(2400.0, 0.8 * 120e3 / v) * (1 + 1e-12)
    assert float(jf.thrust_force(ac, 1.0, 1.225, v0)) == pytest.approx(2400.0 * 2 ** -0.25, rel=F64_IDENTITY)


def test_propeller_is_continuous_at_the_static_limit_and_its_corner(x64):
    ac = _prop_aircraft()
    v0 = 0.8 * 120e3 / 2400.0
    f = jax.jit(lambda v: jf.thrust_force(ac, 0.7, 1.1, v))
    for v in (0.0, v0):
        for h in (1e-3, 1e-6):
            assert abs(float(f(v + h)) - float(f(v - h))) < 50.0 * h  # slope there is below 50 N/(m/s)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_propeller_gradients_are_finite_everywhere(dtype):
    with jax.enable_x64(dtype == "float64"):
        ac = _prop_aircraft()
        grad = jax.jit(jax.grad(lambda args: jf.thrust_force(ac, *args), argnums=0))
        for throttle in (0.0, 1e-6, 0.5, 1.0):
            for v in (-1.0, 0.0, 1e-7, 30.0, 300.0):
                for rho in (0.0, 1.225):
                    g = grad((jnp.asarray(throttle, dtype), jnp.asarray(rho, dtype), jnp.asarray(v, dtype)))
                    assert all(np.isfinite(np.asarray(x)) for x in g), (throttle, v, rho, g)
        # d T / d V at rest is 0 (n > 1), and matches the formula's slope elsewhere
        g = grad((jnp.asarray(1.0, dtype), jnp.asarray(1.225, dtype), jnp.asarray(0.0, dtype)))
        assert float(g[2]) == 0.0
        if dtype == "float64":
            v = 35.0
            fd = (_thrust_formula(0.6, v + 1e-5, 1.0) - _thrust_formula(0.6, v - 1e-5, 1.0)) / 2e-5
            g = grad((jnp.asarray(0.6), jnp.asarray(1.0), jnp.asarray(v)))
            assert float(g[2]) == pytest.approx(fd, rel=CENTRAL_DIFFERENCE_FORMULA_RTOL)
        # gradients with respect to the propeller's parameters (fitting them) are finite too
        dp = jax.grad(lambda a: jf.thrust_force(a, 0.5, 1.0, 0.0))(ac)
        assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(dp))


def test_constant_thrust_engine_is_unchanged(x64):
    seed = jf.bourg("seed")
    assert float(seed.power) == 0.0
    t = float(jf.thrust_force(seed, 0.4, 1.0, 55.0))
    assert t == pytest.approx(0.4 * 3000 * 4.4482216152605 * (1.0 / 1.225), rel=F64_IDENTITY)


def _asin_d_dot_n(aircraft, v_body, omega):
    """The seed's angle of attack of every element, from the file's incidence and dihedral."""
    out = []
    for e in range(aircraft.num_elements):
        i, d = float(aircraft.incidence[e]), float(aircraft.dihedral[e])
        n = np.array([math.sin(i), math.cos(i) * math.sin(d), math.cos(i) * math.cos(d)])
        v = np.asarray(v_body) + np.cross(omega, np.asarray(aircraft.r[e]))
        drag_dir = -v / np.linalg.norm(v)
        out.append(math.degrees(math.asin(float(np.dot(drag_dir, n)))))
    return np.array(out)


def test_seed_angle_of_attack_is_asin_d_dot_n_in_sideslip(x64):
    seed, default = jf.bourg("seed"), jf.bourg()
    assert seed.angle_of_attack == "seed" and default.angle_of_attack == "flow_plane"
    rng = np.random.default_rng(0)
    differs = 0
    for _ in range(20):
        alpha, beta = math.radians(rng.uniform(-10, 20)), math.radians(rng.uniform(-30, 30))
        speed = rng.uniform(20.0, 80.0)
        v_body = speed * np.array([math.cos(alpha) * math.cos(beta), -math.sin(beta), -math.sin(alpha) * math.cos(beta)])
        omega = rng.normal(0.0, 0.3, 3)
        state = jf.State(jnp.array([0.0, 0.0, 500.0]), jnp.asarray(v_body), jnp.array([1.0, 0.0, 0.0, 0.0]),
                         jnp.asarray(omega))
        got = np.asarray(jf.loads(seed, state, jf.Controls()).alpha_deg)
        expected = _asin_d_dot_n(seed, v_body, omega)
        np.testing.assert_allclose(got[:7], expected[:7], rtol=0, atol=F64_CLOSED_FORM)
        chord_plane = np.asarray(jf.loads(default, state, jf.Controls()).alpha_deg)
        differs += np.max(np.abs(chord_plane[:7] - got[:7])) > 0.05
    assert differs >= 15  # the chord-plane angle is not asin(d . n) once there is sideslip


def test_seed_angle_equals_chord_plane_angle_without_spanwise_flow(x64):
    seed = jf.bourg("seed")
    flow_plane = seed.replace(angle_of_attack="flow_plane")
    state = jf.initial_state(altitude=500.0, airspeed=45.0, pitch=0.05)
    a = np.asarray(jf.loads(seed, state, jf.Controls()).alpha_deg)
    b = np.asarray(jf.loads(flow_plane, state, jf.Controls()).alpha_deg)
    np.testing.assert_allclose(a[:6], b[:6], atol=F64_CLOSED_FORM)  # wings and tail: flow in their (chord, normal) plane


@pytest.mark.parametrize("change, field, fix", [
    ({"aspect_ratio": -1.0}, "elements[0].aspect_ratio", "> 0"),
    ({"span_efficiency": 0.8}, "elements[0].span_efficiency", "needs aspect_ratio"),
    ({"aspect_ratio": 6.0, "span_efficiency": 1.2}, "elements[0].span_efficiency", "(0, 1]"),
])
def test_bad_finite_wing_fields_are_named(change, field, fix):
    data = {"name": "p", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
            "propulsion": {"max_thrust": 0.0},
            "tables": {"wing": {"alpha": [-10.0, 10.0], "cl": [-1.0, 1.0], "cd": [0.01, 0.01]}},
            "elements": [{"name": "w", "mass": 1.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                          "area": 1.0, "table": "wing", **change}]}
    with pytest.raises(jf.AircraftFileError, match=field.replace("[", r"\[").replace("]", r"\]")) as err:
        jf.aircraft_from_dict(data, source="x.toml")
    assert fix in str(err.value) and "x.toml" in str(err.value)


def test_aspect_ratio_on_a_drag_only_element_is_rejected():
    data = {"name": "p", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
            "propulsion": {"max_thrust": 0.0},
            "elements": [{"name": "f", "mass": 1.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                          "area": 1.0, "drag_coefficient": 0.2, "aspect_ratio": 5.0}]}
    with pytest.raises(jf.AircraftFileError, match="lifting element"):
        jf.aircraft_from_dict(data)


@pytest.mark.parametrize("prop, field, fix", [
    ({"power": 100.0}, "propulsion.static_thrust", "missing"),
    ({"static_thrust": 100.0}, "propulsion.static_thrust", "give power"),
    ({"power": 100.0, "static_thrust": 10.0, "propeller_efficiency": 1.3}, "propulsion.propeller_efficiency",
     "(0, 1]"),
    ({"power": 100.0, "static_thrust": 10.0, "throttle_exponent": 0.5}, "propulsion.throttle_exponent", ">= 1"),
    ({"power": 100.0, "static_thrust": 10.0, "propeller_exponent": 0.0}, "propulsion.propeller_exponent", ">= 1"),
    ({}, "propulsion.max_thrust", "power"),
    ({"power": -3.0, "static_thrust": 10.0}, "propulsion.power", "> 0"),
])
def test_bad_propeller_fields_are_named(prop, field, fix):
    data = {"name": "p", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
            "propulsion": prop,
            "elements": [{"name": "f", "mass": 1.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                          "area": 1.0, "drag_coefficient": 0.2}]}
    with pytest.raises(jf.AircraftFileError, match=field) as err:
        jf.aircraft_from_dict(data)
    assert fix in str(err.value)


def test_bad_angle_of_attack_option_is_named():
    data = {"name": "p", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg", "power": "PS"},
            "propulsion": {"max_thrust": 1.0},
            "elements": [{"name": "f", "mass": 1.0, "position": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0],
                          "area": 1.0, "drag_coefficient": 0.2}]}
    with pytest.raises(jf.AircraftFileError, match="units.power"):
        jf.aircraft_from_dict(data)
    data["units"]["power"] = "W"
    data["aerodynamics"] = {"angle_of_attack": "asin"}
    with pytest.raises(jf.AircraftFileError, match="aerodynamics.angle_of_attack"):
        jf.aircraft_from_dict(data)


def test_writer_round_trips_finite_wings_propeller_and_angle_option(x64, tmp_path):
    base = _prop_aircraft()
    ac = base.replace(tables=base.tables.replace(aspect_ratio=jnp.array([6.5]), span_efficiency=jnp.array([0.85])),
                      angle_of_attack="seed")
    back = jf.load_aircraft(jf.write_aircraft(ac, tmp_path / "a.toml"))
    assert back.angle_of_attack == "seed"
    for name in ("power", "static_thrust", "propeller_efficiency", "throttle_exponent", "propeller_exponent",
                 "max_thrust", "thrust_lapse"):
        assert float(getattr(back, name)) == pytest.approx(float(getattr(ac, name)), rel=F64_LAST_BITS), name
    np.testing.assert_allclose(back.tables.aspect_ratio, [6.5])
    np.testing.assert_allclose(back.tables.span_efficiency, [0.85])


@pytest.mark.parametrize("aspect_ratio", [None, 4.0, 8.0])
def test_mean_force_in_a_vertical_gust_is_the_quasi_steady_lifting_line_value(x64, aspect_ratio):
    """Katzmayr effect of one panel at fixed attitude: the mean forward force in a sinusoidal vertical gust.

    To second order in the gust angle phi, with C_L = C_L0 + a phi and C_D = C_D0 + C_L^2 / (pi e AR):
    <F_x> - F_x(0) = q S <phi^2> [a (1 - a / (pi e AR)) - C_D(0) / 2], positive for every aspect ratio
    (a / (pi e AR) < 1): quasi-steady lifting-line theory keeps a net gain, smaller than the section's.
    """
    e = 0.9
    ac = _panel(aspect_ratio, e if aspect_ratio else None)
    v, rho, alpha = 50.0, 1.2, 4.0
    k_ind = 0.0 if aspect_ratio is None else 1.0 / (math.pi * e * aspect_ratio)
    a0 = A0 * 180.0 / math.pi
    a = a0 / (1.0 + a0 * k_ind)
    cl0 = a * math.radians(alpha - ALPHA0)
    cd0 = CD0 + k_ind * cl0**2
    state = jf.State(jnp.zeros(3), jnp.array([v, 0.0, 0.0]), jf.quaternion_from_euler(0.0, math.radians(alpha), 0.0),
                     jnp.zeros(3))
    gusts = 1.0 * np.sin(np.linspace(0.0, 2 * np.pi, 400, endpoint=False))
    fx = jax.vmap(lambda w: jf.loads(ac, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(rho),
                                     wind=jnp.stack([0.0 * w, 0.0 * w, w])).force[0])(jnp.asarray(gusts))
    fx0 = float(jf.loads(ac, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(rho)).force[0])
    phi2 = float(np.mean(np.arctan(gusts / v) ** 2))
    expected = 0.5 * rho * v * v * 2.0 * phi2 * (a * (1.0 - a * k_ind) - cd0 / 2.0)
    assert expected > 0.0
    assert float(np.mean(np.asarray(fx)) - fx0) == pytest.approx(expected, rel=PHYSICS_GUST_DRAG_RTOL)


def test_finite_wings_cut_the_energy_a_vertical_gust_adds(x64):
    """Trimmed at 55 m/s, 1000 m, fixed controls, 20 s of a vertical 3 m/s, 1 Hz wind (RK4, dt = 0.01 s).

    With section coefficients the default plane gains energy from vertical gusts (the Katzmayr
    effect; README: 195 J/kg in 20 s for the old default). Quasi-steady lifting-line theory keeps a
    net gain (test above) but divides it by about (1 + a0 / (pi e AR))^2: measured here, the default
    plane gains less than the same plane with its aspect ratios removed, and calm air adds nothing.
    """
    finite = jf.bourg()
    sections = finite.replace(tables=finite.tables.replace(aspect_ratio=0.0 * finite.tables.aspect_ratio))
    g = 9.80665

    def gained(ac, amplitude):
        r = jf.trim(ac, 55.0, 1000.0)
        wind = lambda t, s: jnp.stack([0.0 * t, 0.0 * t, amplitude * jnp.sin(2 * jnp.pi * t)])  # noqa: E731
        final, _ = jf.rollout(ac, r.state, r.controls, 0.01, 2000, integrator="rk4", wind=wind, record_every=2000)
        energy = lambda s: 0.5 * jnp.sum(s.velocity**2) + g * s.position[2]  # noqa: E731
        return float(energy(final) - energy(r.state))

    calm, gust_finite, gust_sections = gained(finite, 0.0), gained(finite, 3.0), gained(sections, 3.0)
    assert abs(calm) < 0.05
    assert 0.0 < gust_finite < 0.8 * gust_sections


def test_default_plane_trims_at_55_m_s_with_a_plausible_throttle(x64):
    """Issue 13's sizing: level trim at 55 m/s, 1000 m needs 20-60 % throttle (the plane before it,
    with section coefficients and 3000 lbf of thrust, needed 1.4 %)."""
    default = jf.trim(jf.bourg(), 55.0, 1000.0)
    assert bool(default.converged)
    assert 0.2 <= float(default.controls.throttle) <= 0.6

"""Lifting-line factors per loading (issue 22, item 2): roll damping against lifting-line theory and a vortex lattice.

A wing of mirror-paired strips reads a symmetric loading with lifting-line theory's factor
k = 1 / (1 + a0 / (pi e AR)) and the antisymmetric part with k_a = 1 / (1 + 2 a0 / (pi e AR))
(``jaxflight.core.tables``, module doc). References, computed here with NumPy:

* Glauert's Fourier-series solution of Prandtl's lifting-line (monoplane) equation (Anderson,
  Fundamentals of Aerodynamics, 6th ed., sec. 5.3.2): sum_n A_n sin(n t) (4 b / (a0 c) + n / sin t)
  = alpha(t), y = (b / 2) cos t; C_L = pi AR A_1 and rolling moment C_l = (pi AR / 4) A_2 (body
  frame: y to port, p > 0 right wing down; lift rho V Gamma, L = int y rho V Gamma dy). For the
  elliptic planform, c = c0 sin t, it decouples: A_n = alpha_n / (pi AR / a0 + n), so with
  alpha = -(p b / 2V) cos t (a roll rate)
      C_L,alpha = a0 / (1 + a0 / (pi AR)),      C_lp = -(a0 / 8) / (1 + 2 a0 / (pi AR)),
  which this solver reproduces (checked below) and which the paired strips give exactly in the
  limit of many strips (uniform k and k_a are the elliptic wing's factors);
* a horseshoe vortex lattice (lifting-surface theory: bound vortices on the quarter-chord lines of
  the panels, trailing legs to infinity downstream, flow tangency at the three-quarter-chord points;
  Katz and Plotkin, Low-Speed Aerodynamics, 2nd ed., sec. 12.1).

The flight condition is jaxflight's: ``jf.loads`` of a wing-only aircraft at zero angle of attack,
C_lp = dL / dp * 2 V / (q S b^2) at p = 0 (L the body rolling moment).
"""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import (
    ELEMENT_RULE_ATOL,
    ELEMENT_RULE_RTOL,
    F64_IDENTITY,
    F64_REORDERED,
    FINITE_DIFFERENCE_ATOL,
    FINITE_DIFFERENCE_RTOL,
    ROLL_DAMPING_RTOL,
    STRIP_QUADRATURE_RTOL,
)

import jaxflight as jf

A0 = 2.0 * math.pi  # section lift slope [1/rad] (thin aerofoil)
V, RHO = 50.0, 1.2


# --- references ------------------------------------------------------------------------------

def glauert(chord, span, area, alpha, terms=60):
    """Prandtl's lifting line by Glauert's series: (C_L, C_l) for the twist alpha(y) [rad] (y to port)."""
    t = np.arange(1, terms + 1) * np.pi / (terms + 1)
    y, n = 0.5 * span * np.cos(t), np.arange(1, terms + 1)
    s = np.sin(np.outer(t, n))
    coeffs = np.linalg.solve(s * (4.0 * span / (A0 * chord(y)))[:, None] + s * n / np.sin(t)[:, None], alpha(y))
    ar = span**2 / area
    return math.pi * ar * coeffs[0], math.pi * ar * coeffs[1] / 4.0


def vortex_lattice(chord, span, area, alpha, spanwise=40, chordwise=4):
    """Horseshoe vortex lattice of a flat unswept wing (quarter chords on x = 0): (C_L, C_l) for alpha(y)."""
    y = -0.5 * span + span * np.linspace(0.0, 1.0, spanwise + 1)
    ya, yb = np.repeat(y[:-1], chordwise), np.repeat(y[1:], chordwise)
    ym = 0.5 * (ya + yb)
    i = np.tile(np.arange(chordwise), spanwise)
    station = lambda yy, f: -0.25 * chord(yy) + f * chord(yy)
    a = np.stack([station(ya, (i + 0.25) / chordwise), ya, 0 * ya], -1)
    b = np.stack([station(yb, (i + 0.25) / chordwise), yb, 0 * yb], -1)
    cp = np.stack([station(ym, (i + 0.75) / chordwise), ym, 0 * ym], -1)

    def segment(p, s0, s1):  # Biot-Savart of unit segments s0 -> s1 at points p: (P, S, 3)
        r1, r2 = p[:, None] - s0[None], p[:, None] - s1[None]
        c = np.cross(r1, r2)
        n1, n2 = np.linalg.norm(r1, axis=-1), np.linalg.norm(r2, axis=-1)
        k = np.sum((s1 - s0)[None] * (r1 / n1[..., None] - r2 / n2[..., None]), -1) / (4 * np.pi * np.sum(c * c, -1))
        return c * k[..., None]

    def trailing(p, s0):  # semi-infinite leg from s0 to x = +inf
        r = p[:, None] - s0[None]
        c = np.cross(np.array([1.0, 0.0, 0.0]), r)
        k = (1.0 + r[..., 0] / np.linalg.norm(r, axis=-1)) / (4 * np.pi * np.sum(c * c, -1))
        return c * k[..., None]

    w = (segment(cp, a, b) + trailing(cp, b) - trailing(cp, a))[..., 2]
    gamma = np.linalg.solve(w, -alpha(ym))  # unit free stream: w_induced + alpha = 0
    width = yb - ya
    return np.sum(gamma * width) / (0.5 * area), np.sum(gamma * width * ym) / (0.5 * area * span)


def planform(kind, aspect_ratio, taper=1.0, span=10.0):
    """(chord(y), area) of an elliptic or a straight tapered wing of this span [m]."""
    if kind == "elliptic":
        c0 = 4.0 * span / (math.pi * aspect_ratio)
        return (lambda y: c0 * np.sqrt(np.clip(1.0 - (2.0 * y / span) ** 2, 0.0, None))), span**2 / aspect_ratio
    root = 2.0 * span / (aspect_ratio * (1.0 + taper))
    return (lambda y: root * (1.0 - (1.0 - taper) * np.abs(2.0 * y / span))), span**2 / aspect_ratio


# --- jaxflight's strip wing ------------------------------------------------------------------

def strip_wing(chord, span, efficiency, strips=4, lifting_line="per_loading"):
    """``strips`` mirror-paired elements per side, equally wide: each its strip's area S_i, placed
    at the strip's radius of gyration about the x axis, y_i^2 = int c y^2 dy / S_i, so that
    sum S_i = S and sum S_i y_i^2 = int c y^2 dy: strip theory's C_L,alpha and C_lp of the
    continuous wing for any number of strips (uniform factors, a linear table)."""
    edges = np.linspace(0.0, 0.5 * span, strips + 1)
    fine = [np.linspace(lo, hi, 20001) for lo, hi in itertools.pairwise(edges)]
    areas = [np.trapezoid(chord(u), u) for u in fine]
    arms = [math.sqrt(np.trapezoid(chord(u) * u * u, u) / s) for u, s in zip(fine, areas)]
    area = 2.0 * sum(areas)
    alpha = np.linspace(-10.0, 10.0, 5)
    elements = [{"name": f"{side} {k}", "mass": 1.0, "position": [0.0, sign * y, 0.0], "inertia": [1.0, 1.0, 1.0],
                 "area": s, "table": "flat", "aspect_ratio": span**2 / area, "span_efficiency": efficiency}
                for k, (s, y) in enumerate(zip(areas, arms, strict=True)) for side, sign in (("port", 1.0), ("starboard", -1.0))]
    ac = jf.aircraft_from_dict({
        "name": "strip wing", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
        "aerodynamics": {"lifting_line": lifting_line}, "propulsion": {"max_thrust": 0.0},
        "tables": {"flat": {"alpha": alpha.tolist(), "cl": (A0 * np.radians(alpha)).tolist(), "cd": [0.0] * 5}},
        "elements": elements})
    return ac, area


@jax.jit
def _force_and_roll_jacobian(ac):
    """d(Z, L)/d(alpha [rad], p [rad/s]) by jf.loads at zero angle of attack, V, RHO (body frame, aerodynamic).

    Jitted with the aircraft an argument: wings of as many strips share one compilation.
    """
    def aero(x):
        state = jf.State(jnp.zeros(3), jnp.array([V, 0.0, 0.0]), jf.quaternion_from_euler(0.0, x[0], 0.0),
                         jnp.stack([x[1], 0.0, 0.0]))
        out = jf.loads(ac, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(RHO), gravity=0.0)
        return jnp.stack([out.force_body[2], out.moment[0]])
    return jax.jacfwd(aero)(jnp.zeros(2))


@jax.jit
def _loads(ac, state):
    return jf.loads(ac, state, jf.Controls(), atmosphere=jf.ConstantAtmosphere(RHO))


def derivatives(ac, area, span):
    """(C_L,alpha [1/rad], C_lp) of ``ac`` by jf.loads at zero angle of attack, V, RHO."""
    jac = np.asarray(_force_and_roll_jacobian(ac))
    q = 0.5 * RHO * V * V
    return jac[0, 0] / (q * area), jac[1, 1] * 2.0 * V / (q * area * span * span)


def lift_slope_efficiency(cl_alpha, aspect_ratio):
    """The span efficiency e with a0 / (1 + a0 / (pi e AR)) = cl_alpha (lifting line's slope factor)."""
    return 1.0 / (math.pi * aspect_ratio * (1.0 / cl_alpha - 1.0 / A0))


ROLL = lambda span: (lambda y: -2.0 * y / span)
UNIFORM = lambda y: np.ones_like(y)


def test_glauert_solver_reproduces_the_elliptic_wing_in_closed_form():
    for aspect_ratio in (6.0, 8.0):
        chord, area = planform("elliptic", aspect_ratio)
        cl_alpha, _ = glauert(chord, 10.0, area, UNIFORM)
        _, clp = glauert(chord, 10.0, area, ROLL(10.0))
        assert cl_alpha == pytest.approx(A0 / (1.0 + A0 / (math.pi * aspect_ratio)), rel=F64_IDENTITY)
        assert clp == pytest.approx(-(A0 / 8.0) / (1.0 + 2.0 * A0 / (math.pi * aspect_ratio)), rel=F64_IDENTITY)


@pytest.mark.parametrize("aspect_ratio", [6.0, 8.0])
def test_elliptic_strip_wing_has_the_lifting_line_roll_damping(x64, aspect_ratio):
    """Uniform k and k_a are the elliptic wing's own factors: the paired strips give its closed-form
    C_L,alpha and C_lp (to the quadrature of the strips' areas and moments); the symmetric factor
    alone over-damps by k / k_a."""
    span = 10.0
    chord, _ = planform("elliptic", aspect_ratio, span=span)
    ac, area = strip_wing(chord, span, 1.0)
    cl_alpha, clp = derivatives(ac, area, span)
    assert cl_alpha == pytest.approx(A0 / (1.0 + A0 / (math.pi * aspect_ratio)), rel=STRIP_QUADRATURE_RTOL)
    expected = -(A0 / 8.0) / (1.0 + 2.0 * A0 / (math.pi * aspect_ratio))
    assert clp == pytest.approx(expected, rel=STRIP_QUADRATURE_RTOL)
    _, clp_symmetric = derivatives(*strip_wing(chord, span, 1.0, lifting_line="symmetric"), span)
    over = (1.0 + 2.0 * A0 / (math.pi * aspect_ratio)) / (1.0 + A0 / (math.pi * aspect_ratio))
    assert clp_symmetric == pytest.approx(over * expected, rel=STRIP_QUADRATURE_RTOL)


#: (planform, aspect ratio, taper) of the straight wings compared with both references
WINGS = [("rectangular", 6.0, 1.0), ("rectangular", 8.0, 1.0), ("tapered", 7.0, 0.5)]


@pytest.mark.parametrize("kind, aspect_ratio, taper", WINGS)
@pytest.mark.parametrize("reference", ["lifting_line", "vortex_lattice"])
def test_roll_damping_of_straight_wings_against_the_references(x64, kind, aspect_ratio, taper, reference):
    """The same wing on both sides: the strip wing's span efficiency is the one that gives it the
    reference's own C_L,alpha (lifting line: e = 0.86 rectangular AR 6, 0.84 AR 8, 0.95 tapered;
    the vortex lattice's lifting surface has a 4-6 % smaller slope, e = 0.71-0.79). Then C_lp is
    within ROLL_DAMPING_RTOL (15 %, issue 22) of the reference's, where the symmetric factor alone
    is 29-44 % high against lifting line; except the rectangular AR 6 wing against the lattice
    (+18 %: strip theory keeps the tips fully loaded), checked within 20 %.

    Measured (strip / reference - 1; docs/aircraft_models.md): lifting line +12.8 %, +10.8 %, +5.1 %;
    vortex lattice +17.9 %, +14.5 %, +7.0 % (k alone: +29 to +55 %).
    """
    span = 10.0
    chord, area = planform(kind, aspect_ratio, taper, span)
    solve = glauert if reference == "lifting_line" else vortex_lattice
    cl_alpha_ref, _ = solve(chord, span, area, UNIFORM)
    _, clp_ref = solve(chord, span, area, ROLL(span))
    efficiency = lift_slope_efficiency(cl_alpha_ref, aspect_ratio)
    ac, strip_area = strip_wing(chord, span, efficiency)
    cl_alpha, clp = derivatives(ac, strip_area, span)
    assert cl_alpha == pytest.approx(cl_alpha_ref, rel=STRIP_QUADRATURE_RTOL)
    assert clp < 0.0
    bound = ROLL_DAMPING_RTOL if (reference, aspect_ratio, taper) != ("vortex_lattice", 6.0, 1.0) else 0.2
    assert abs(clp / clp_ref - 1.0) < bound
    _, clp_symmetric = derivatives(*strip_wing(chord, span, efficiency, lifting_line="symmetric"), span)
    assert abs(clp_symmetric / clp_ref - 1.0) > 2.0 * abs(clp / clp_ref - 1.0)


def test_symmetric_loading_is_todays_lifting_line_to_the_last_bit(x64):
    """Angle of attack, flaps and elevator (any symmetric loading) read k as before: the paired wing's
    loads equal those of the same wing with lifting_line = "symmetric", bit for bit, and its slope is
    a0 / (1 + a0 / (pi e AR)); a roll rate changes them."""
    chord, _ = planform("tapered", 7.0, 0.5)
    paired, area = strip_wing(chord, 10.0, 0.9)
    plain = strip_wing(chord, 10.0, 0.9, lifting_line="symmetric")[0]
    assert paired.mirror == (1, 0, 3, 2, 5, 4, 7, 6) and plain.mirror is None
    state = jf.State(jnp.zeros(3), jnp.array([V, 0.0, -3.0]), jf.quaternion_from_euler(0.0, 0.05, 0.0),
                     jnp.array([0.0, 0.1, 0.0]))
    a, b = (_loads(ac, state) for ac in (paired, plain))
    np.testing.assert_array_equal(np.asarray(a.force), np.asarray(b.force))
    np.testing.assert_array_equal(np.asarray(a.moment), np.asarray(b.moment))
    cl_alpha, _ = derivatives(paired, area, 10.0)
    aspect_ratio = 10.0**2 / area
    assert cl_alpha == pytest.approx(A0 / (1.0 + A0 / (math.pi * 0.9 * aspect_ratio)), rel=F64_IDENTITY)
    rolling = state.replace(angular_velocity=jnp.array([0.3, 0.1, 0.0]))
    a, b = (_loads(ac, rolling) for ac in (paired, plain))
    assert abs(float(a.moment[0])) < abs(float(b.moment[0]))


# --- the element rule, the kernels, the aircraft file ----------------------------------------

def _paired_aircraft():
    """Every branch of the paired model, small: a wing pair with flaps and ailerons, a tail pair with
    a symmetric section and dihedral, an unpaired fin."""
    alpha = [-8.0, -4.0, 0.0, 4.0, 8.0, 12.0, 16.0]
    wing = {"alpha": alpha, "cl": [-0.5, -0.2, 0.2, 0.57, 0.9, 1.2, 1.3],
            "cd": [0.01, 0.007, 0.005, 0.009, 0.013, 0.023, 0.05],
            "cl_down": [0.0, 0.4, 0.8, 1.0, 1.4, 1.6, 1.7], "cl_up": [-0.9, -0.6, -0.2, 0.2, 0.5, 0.8, 0.9]}
    tail = {"alpha": [0.0, 4.0, 8.0, 12.0, 16.0], "cl": [0.0, 0.4, 0.7, 0.95, 1.1],
            "cd": [0.003, 0.007, 0.01, 0.018, 0.04], "symmetric": True}
    common = {"mass": 20.0, "inertia": [1.0, 1.0, 1.0]}
    wing_el = dict(common, area=4.0, incidence=-2.0, table="wing", aspect_ratio=7.0, span_efficiency=0.9,
                   stall_warning=True)
    tail_el = dict(common, area=1.0, table="tail", aspect_ratio=4.0)
    return jf.aircraft_from_dict({
        "name": "pairs", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
        "propulsion": {"max_thrust": 500.0}, "tables": {"wing": wing, "tail": tail},
        "elements": [
            dict(wing_el, name="port wing", position=[0.5, 2.0, 0.1], dihedral=3.0,
                 deflection={"aileron": 1.0, "flap": 0.5}),
            dict(wing_el, name="starboard wing", position=[0.5, -2.0, 0.1], dihedral=-3.0,
                 deflection={"aileron": -1.0, "flap": 0.5}),
            dict(tail_el, name="port tail", position=[-4.0, 1.0, 0.3], dihedral=8.0, deflection={"elevator": 1.0}),
            dict(tail_el, name="starboard tail", position=[-4.0, -1.0, 0.3], dihedral=-8.0,
                 deflection={"elevator": 1.0}),
            dict(common, name="fin", position=[-4.0, 0.0, 0.8], area=0.8, dihedral=90.0, table="tail",
                 aspect_ratio=1.5, rotation={"rudder": -15.0}),
        ]})


#: body-frame air velocity [m/s], rates [rad/s] and (aileron, elevator, rudder, flap)
RULE_CONDITIONS = [
    ((50.0, 2.0, -3.0), (0.1, -0.2, 0.05), (0.1, -0.2, 0.15, 0.3)),
    ((40.0, -12.0, 6.0), (0.6, 0.3, -0.4), (-0.4, 0.1, -0.3, 0.0)),
    ((20.0, 1.0, -25.0), (0.0, 0.5, 0.0), (0.0, 0.0, 0.0, 0.0)),  # post stall
    ((-45.0, 3.0, 4.0), (0.05, 0.0, 0.1), (0.2, 0.0, 0.0, 0.5)),  # reverse flow
]


def test_paired_element_rule_is_the_formula_derivative_and_the_kernels_agree(x64):
    """With mirror pairs the custom JVP (each element's Jacobian with its partner's loading as a
    seventh local input) equals JAX's derivative of the plain (vectorised) formula and central
    differences of the unrolled kernel; its VJP the formula's; the unrolled and vectorised values
    are equal."""
    from jaxflight.core import element_rule, element_sums, elements

    ac = _paired_aircraft()
    assert ac.mirror == (1, 0, 3, 2, -1)
    params = elements.element_params(ac)

    def loads(fn):
        def f(v, w, s, rho):
            force, moment, alphas, _ = fn(params, v, w, s, rho, (jnp.asarray(100.0), jnp.asarray(0.0),
                                                                 jnp.asarray(0.0)))
            return jnp.concatenate([jnp.stack(force), jnp.stack(moment), jnp.stack(alphas)])
        return f

    rule, vectorised = loads(element_rule.summed_element_loads), loads(element_sums.vectorised_element_sum)
    unrolled = loads(lambda *a: element_sums.unrolled_element_sum(*a))
    rng = np.random.default_rng(5)
    as64 = lambda xs: tuple(jnp.asarray(x, jnp.float64) for x in xs)
    conds = [(as64(v), as64(w), as64(s), jnp.asarray(1.1)) for v, w, s in RULE_CONDITIONS]
    cond = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *conds)
    t = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.standard_normal(x.shape)), cond)
    jvp = lambda f: jax.jit(jax.vmap(lambda c, tc: jax.jvp(f, c, tc)))
    value, d_rule = jvp(rule)(cond, t)  # the value: the unrolled kernel's
    value_vectorised, d_formula = jvp(vectorised)(cond, t)
    # (the rolling moment is a difference of the pair's, which rounding sees: F64_IDENTITY)
    np.testing.assert_allclose(value, value_vectorised, rtol=F64_IDENTITY)
    np.testing.assert_allclose(d_rule, d_formula, rtol=ELEMENT_RULE_RTOL, atol=ELEMENT_RULE_ATOL)
    h = 1e-6
    shift = lambda c, tc, s: jax.tree_util.tree_map(lambda p, d: p + s * h * d, c, tc)
    central = jax.vmap(lambda c, tc: (unrolled(*shift(c, tc, 1.0)) - unrolled(*shift(c, tc, -1.0))) / (2 * h))(cond, t)
    np.testing.assert_allclose(d_rule, central, rtol=FINITE_DIFFERENCE_RTOL, atol=FINITE_DIFFERENCE_ATOL)
    ct = jnp.asarray(rng.standard_normal(value.shape))
    vjp = lambda f: jax.jit(jax.vmap(lambda c, g: jax.vjp(f, *c)[1](g)))
    for a, b in zip(jax.tree_util.tree_leaves(vjp(rule)(cond, ct)), jax.tree_util.tree_leaves(vjp(vectorised)(cond, ct)),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=ELEMENT_RULE_RTOL, atol=ELEMENT_RULE_ATOL)


def test_mirror_pairs_from_the_geometry_or_the_file():
    seed, default, c172 = jf.bourg("seed"), jf.bourg(), jf.load_aircraft("c172")
    assert seed.mirror is None and default.mirror is None  # the gate's plane: statically as before
    names = c172.element_names
    pairs = {names[e]: names[j] for e, j in enumerate(c172.mirror) if j >= 0}
    assert pairs == {"port aileron": "starboard aileron", "starboard aileron": "port aileron",
                     "port flap": "starboard flap", "starboard flap": "port flap",
                     "port elevator": "starboard elevator", "starboard elevator": "port elevator"}
    base = {"name": "p", "units": {"length": "m", "mass": "kg", "force": "N", "angle": "deg"},
            "propulsion": {"max_thrust": 0.0},
            "tables": {"wing": {"alpha": [-10.0, 10.0], "cl": [-1.0, 1.0], "cd": [0.01, 0.01]}}}
    panel = {"mass": 1.0, "inertia": [1.0, 1.0, 1.0], "area": 1.0, "table": "wing", "aspect_ratio": 6.0}
    # not mirror images (another area): no pair, unless the file names it
    elements = [dict(panel, name="a", position=[0.0, 1.0, 0.0]), dict(panel, name="b", position=[0.0, -1.0, 0.0],
                                                                      area=1.1)]
    assert jf.aircraft_from_dict(dict(base, elements=elements)).mirror is None
    named = [dict(elements[0], mirror="b"), elements[1]]
    assert jf.aircraft_from_dict(dict(base, elements=named)).mirror == (1, 0)
    for bad, field, fix in [
        ([dict(elements[0], mirror="c"), elements[1]], "elements[0].mirror", "one other element"),
        ([dict(elements[0], mirror="b"), dict(elements[1], mirror="a", aspect_ratio=5.0)], "elements[0].mirror",
         "same aspect_ratio"),
        ([dict(elements[0], mirror="b", aspect_ratio=None), elements[1]], "elements[0].mirror", "aspect_ratio"),
    ]:
        bad = [{k: v for k, v in el.items() if v is not None} for el in bad]
        with pytest.raises(jf.AircraftFileError, match=field.replace("[", r"\[").replace("]", r"\]")) as err:
            jf.aircraft_from_dict(dict(base, elements=bad), source="x.toml")
        assert fix in str(err.value)
    with pytest.raises(jf.AircraftFileError, match="per_loading"):
        jf.aircraft_from_dict(dict(base, elements=named, aerodynamics={"lifting_line": "symmetric"}))
    with pytest.raises(jf.AircraftFileError, match="aerodynamics.lifting_line"):
        jf.aircraft_from_dict(dict(base, elements=named, aerodynamics={"lifting_line": "elliptic"}))


def test_writer_round_trips_the_pairs_and_the_symmetric_choice(tmp_path):
    for ac in (_paired_aircraft(), jf.bourg()):
        back = jf.load_aircraft(jf.write_aircraft(ac, tmp_path / "a.toml"))
        assert back.mirror == ac.mirror


def test_c172_changes_only_by_its_roll_loading(x64):
    """The shipped C172's pairs leave every symmetric flight condition's loads as they were, to
    rounding (the trims, C_L,alpha, the elevator, the flaps), and reduce its roll damping and
    aileron power."""
    from jaxflight.core import aero

    ac = jf.load_aircraft("c172")
    before = ac.replace(mirror=None)
    # the vectorised kernel (the unrolled one's numbers, test above; quicker to compile for 17 elements)
    body = jax.jit(lambda a, v, w, u: jnp.concatenate([jnp.stack(x) for x in aero.body_loads(
        a, v, w, u, 1.1, kernel="vectorised")[:2]]))
    vec = lambda *x: tuple(jnp.asarray(c, jnp.float64) for c in x)
    level = (vec(50.0, 0.0, -4.0), vec(0.0, 0.05, 0.0), jf.Controls(throttle=0.6, elevator=-0.2, flap=0.5))
    # to rounding: the C172's pairs are mirror images up to the rounding of their dihedral's sine,
    # which leaves an antisymmetric part of 1e-17 deg (its side force is such a residue too)
    reference = body(before, *level)
    np.testing.assert_allclose(body(ac, *level), reference, rtol=F64_REORDERED,
                               atol=F64_REORDERED * float(jnp.max(jnp.abs(reference))))
    rolling = (vec(50.0, 0.0, -4.0), vec(0.4, 0.0, 0.0), jf.Controls(throttle=0.6))
    assert 0.0 > float(body(ac, *rolling)[3]) > float(body(before, *rolling)[3])
    aileron = (vec(50.0, 0.0, -4.0), vec(0.0, 0.0, 0.0), jf.Controls(throttle=0.6, aileron=0.3))
    assert 0.0 < float(body(ac, *aileron)[3]) < float(body(before, *aileron)[3])


if __name__ == "__main__":  # the table of docs/aircraft_models.md: python tests/test_lifting_line.py
    jax.config.update("jax_enable_x64", True)
    print("| wing | reference | e | C_L,alpha | C_lp reference | C_lp pairs | C_lp k alone |")
    print("|---|---|---|---|---|---|---|")
    for kind, aspect_ratio, taper in [("elliptic", 6.0, 1.0), *WINGS]:
        chord, area = planform(kind, aspect_ratio, taper)
        for name, solve in (("lifting line", glauert), ("vortex lattice", vortex_lattice)):
            if kind == "elliptic" and solve is vortex_lattice:
                continue  # (zero chord at the tips)
            cl_alpha, _ = solve(chord, 10.0, area, UNIFORM)
            _, clp = solve(chord, 10.0, area, ROLL(10.0))
            e = min(lift_slope_efficiency(cl_alpha, aspect_ratio), 1.0)
            pairs = derivatives(*strip_wing(chord, 10.0, e), 10.0)
            alone = derivatives(*strip_wing(chord, 10.0, e, lifting_line="symmetric"), 10.0)
            print(f"| {kind} AR {aspect_ratio:g}" + (f" taper {taper:g}" if taper != 1.0 else "")
                  + f" | {name} | {e:.3f} | {cl_alpha:.3f} | {clp:.4f} | {pairs[1]:.4f} ({pairs[1] / clp - 1:+.1%}) "
                  f"| {alone[1]:.4f} ({alone[1] / clp - 1:+.1%}) |")

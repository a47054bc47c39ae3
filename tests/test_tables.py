"""Coefficient tables: breakpoints, deflection blend, post-stall continuity."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import CENTRAL_DIFFERENCE_SMOOTH_ATOL, CENTRAL_DIFFERENCE_SMOOTH_RTOL, F64_IDENTITY

import jaxflight as jf
from jaxflight.core.tables import element_coefficients

# The seed's tables as read in docs/model.md (independent copy for the test).
ALPHA = [-8, -4, 0, 4, 8, 12, 16, 20, 24]
CL = {"neutral": [-0.54, -0.2, 0.2, 0.57, 0.92, 1.21, 1.43, 1.4, 1.0],
      "down": [0.0, 0.45, 0.85, 1.02, 1.39, 1.65, 1.75, 1.38, 1.17],
      "up": [-0.74, -0.4, 0.0, 0.27, 0.63, 0.92, 1.03, 1.1, 0.78]}
CD = {"neutral": [0.01, 0.0074, 0.004, 0.009, 0.013, 0.023, 0.05, 0.12, 0.21],
      "down": [0.0065, 0.0043, 0.0055, 0.0153, 0.0221, 0.0391, 0.1, 0.195, 0.3],
      "up": [0.005, 0.0043, 0.0055, 0.02601, 0.03757, 0.06647, 0.13, 0.18, 0.25]}
FIN_ALPHA = [0, 4, 8, 12, 16, 20, 24]
FIN_CL = [0.16, 0.456, 0.736, 0.968, 1.144, 1.12, 0.8]
FIN_CD = [0.0032, 0.0072, 0.0104, 0.0184, 0.04, 0.096, 0.168]
DEFLECTION = {"neutral": 0.0, "down": 1.0, "up": -1.0}


def sections(aircraft):
    """The aircraft with section coefficients (no finite-wing correction): the tables as written."""
    return aircraft.replace(tables=aircraft.tables.replace(aspect_ratio=0.0 * aircraft.tables.aspect_ratio))


def coeffs(aircraft, e, alpha_deg, deflection=0.0):
    a = jnp.asarray(alpha_deg, dtype=jnp.float64)
    rad = a * math.pi / 180
    return element_coefficients(a, jnp.sin(rad), jnp.cos(rad), deflection, aircraft.tables, e)


@pytest.mark.parametrize("state", ["neutral", "down", "up"])
def test_wing_table_reproduces_seed_at_every_breakpoint(x64, state):
    seed = jf.bourg("seed")
    for e in (0, 4):  # a wing panel and an elevator
        cl, cd = jax.vmap(lambda a, e=e: coeffs(seed, e, a, DEFLECTION[state]))(jnp.array(ALPHA, float))
        np.testing.assert_allclose(np.asarray(cl), CL[state], atol=F64_IDENTITY)
        np.testing.assert_allclose(np.asarray(cd), CD[state], atol=F64_IDENTITY)


def test_fin_table_seed_and_default(x64):
    seed, default = jf.bourg("seed"), sections(jf.bourg())
    for sign in (1.0, -1.0):
        cl, cd = jax.vmap(lambda a: coeffs(seed, 6, a))(sign * jnp.array(FIN_ALPHA[1:], float))
        np.testing.assert_allclose(np.asarray(cl), sign * np.array(FIN_CL[1:]), atol=F64_IDENTITY)
        np.testing.assert_allclose(np.asarray(cd), FIN_CD[1:], atol=F64_IDENTITY)
    assert float(coeffs(seed, 6, 0.0)[0]) == pytest.approx(0.16)  # the seed's value at zero
    # The default is continuous and odd through zero.
    for a in (1e-6, 0.5, 2.0):
        assert float(coeffs(default, 6, a)[0]) == pytest.approx(-float(coeffs(default, 6, -a)[0]), abs=F64_IDENTITY)
    assert abs(float(coeffs(default, 6, 1e-6)[0])) < 1e-6
    assert float(coeffs(default, 6, 4.0)[0]) == pytest.approx(0.456)


def test_linear_interpolation_between_breakpoints(x64):
    a = sections(jf.bourg())
    for lo, hi in zip(range(8), range(1, 9)):
        mid = 0.5 * (ALPHA[lo] + ALPHA[hi])
        cl, cd = coeffs(a, 0, mid)
        assert float(cl) == pytest.approx(0.5 * (CL["neutral"][lo] + CL["neutral"][hi]), abs=F64_IDENTITY)
        assert float(cd) == pytest.approx(0.5 * (CD["neutral"][lo] + CD["neutral"][hi]), abs=F64_IDENTITY)


def test_deflection_is_a_linear_blend(x64):
    a = sections(jf.bourg())
    for d in (0.25, 0.5, -0.3, -0.8):
        target = "down" if d > 0 else "up"
        i = ALPHA.index(8)
        cl, cd = coeffs(a, 0, 8.0, d)
        assert float(cl) == pytest.approx(CL["neutral"][i] + abs(d) * (CL[target][i] - CL["neutral"][i]), abs=F64_IDENTITY)
        assert float(cd) == pytest.approx(CD["neutral"][i] + abs(d) * (CD[target][i] - CD["neutral"][i]), abs=F64_IDENTITY)
    # Deflections beyond the range are clipped.
    assert float(coeffs(a, 0, 8.0, 3.0)[0]) == pytest.approx(CL["down"][ALPHA.index(8)])


def test_post_stall_is_continuous_to_180_and_flat_plate_there(x64):
    a = jf.bourg()
    grid = jnp.linspace(-180.0, 180.0, 72001)  # 0.005 deg steps
    for e in (0, 6):
        cl, cd = jax.vmap(lambda x, e=e: coeffs(a, e, x))(grid)
        cl, cd = np.asarray(cl), np.asarray(cd)
        assert np.all(np.isfinite(cl)) and np.all(np.isfinite(cd))
        # Largest slope seen, |dC/dalpha| per degree, stays within a smooth bound (no jumps).
        assert np.max(np.abs(np.diff(cl))) / 0.005 < 0.2
        assert np.max(np.abs(np.diff(cd))) / 0.005 < 0.2
        assert np.all(cd > 0.0)
    # Far from the table: the flat plate (cd90 = 1.2, cd0 = 0.02).
    for alpha in (60.0, 90.0, 135.0, -120.0, 179.0):
        cl, cd = coeffs(a, 0, alpha)
        r = math.radians(alpha)
        assert float(cl) == pytest.approx(1.2 * math.sin(r) * math.cos(r), abs=F64_IDENTITY)
        assert float(cd) == pytest.approx(0.02 + 1.2 * math.sin(r) ** 2, abs=F64_IDENTITY)


def test_seed_variant_keeps_the_cliff(x64):
    seed = jf.bourg("seed")
    cl, cd = coeffs(seed, 0, 30.0)
    assert float(cl) == 0.0 and float(cd) == 0.5


def test_piecewise_linear_against_numpy_interp(x64):
    knots = np.array([-3.0, -1.0, 0.5, 2.0, 7.0])
    values = np.array([1.0, -2.0, 0.3, 4.0, 4.5])
    x = np.linspace(-5, 9, 1001)
    np.testing.assert_allclose(np.asarray(jf.piecewise_linear(jnp.asarray(x), knots, values)),
                               np.interp(x, knots, values), atol=F64_IDENTITY)


def test_lookup_custom_jvp_matches_finite_differences_and_autodiff(x64):
    """The table lookup's hand-written JVP against central differences and against JAX differentiating
    the formula, for every tangent direction (angle, flap down/up, table values, breakpoints)."""
    from jaxflight.core.tables import _blended_lookup

    tab = jf.bourg().tables
    rng = np.random.default_rng(3)
    for e in (0, 4, 6):  # a wing panel (flap), the elevator, the fin
        knots, rows = tab.knots[e], tab.cl[e]
        lo, hi = float(tab.alpha_min[e]), float(tab.alpha_max[e])
        for _ in range(20):
            xc = rng.uniform(lo, hi)
            d = rng.uniform(-1, 1)
            primals = (jnp.asarray(xc), jnp.asarray(max(d, 0.0)), jnp.asarray(max(-d, 0.0)), knots, rows)
            tangents = (1.0, 0.7, -0.4, 0.0 * knots, jnp.asarray(rng.standard_normal(rows.shape)))
            tangents = tuple(jnp.asarray(t, jnp.float64) for t in tangents)
            _, custom = jax.jvp(_blended_lookup, primals, tangents)
            _, formula = jax.jvp(_blended_lookup.fun, primals, tangents)
            h = 1e-6
            plus = _blended_lookup(*(p + h * t for p, t in zip(primals, tangents)))
            minus = _blended_lookup(*(p - h * t for p, t in zip(primals, tangents)))
            central = (plus - minus) / (2 * h)
            np.testing.assert_allclose(float(custom), float(formula), rtol=F64_IDENTITY, atol=F64_IDENTITY)
            if min(abs(xc - k) for k in np.asarray(knots)) > 1e-3:  # central differences straddle no kink
                np.testing.assert_allclose(float(custom), float(central), rtol=CENTRAL_DIFFERENCE_SMOOTH_RTOL, atol=CENTRAL_DIFFERENCE_SMOOTH_ATOL)
            # breakpoint tangents take the fallback (the formula's derivative)
            with_knots = tangents[:3] + (jnp.asarray(rng.standard_normal(knots.shape)),) + tangents[4:]
            _, custom_k = jax.jvp(_blended_lookup, primals, with_knots)
            _, formula_k = jax.jvp(_blended_lookup.fun, primals, with_knots)
            np.testing.assert_allclose(float(custom_k), float(formula_k), rtol=F64_IDENTITY, atol=F64_IDENTITY)
    # reverse mode with only the angle and the flap differentiated (the rollout-gradient case)
    knots, rows = tab.knots[0], tab.cl[0]
    g = jax.grad(lambda x, dn: _blended_lookup(x, dn, 0.0, knots, rows), argnums=(0, 1))(5.3, 0.2)
    g_ref = jax.grad(lambda x, dn: _blended_lookup.fun(x, dn, 0.0, knots, rows), argnums=(0, 1))(5.3, 0.2)
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=F64_IDENTITY)

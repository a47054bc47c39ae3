"""ISA against the published U.S. Standard Atmosphere 1976 tables (geometric altitude)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import ISA_TABLE_DENSITY_RTOL, ISA_TABLE_PRESSURE_RTOL, ISA_TABLE_TEMPERATURE_ATOL, TYPED_DIGITS_RTOL

import jaxflight as jf

# (geometric altitude m, T K, p Pa, rho kg/m^3) from the U.S. Standard Atmosphere, 1976 tables.
US1976 = [
    (0.0, 288.150, 101325.0, 1.2250),
    (1000.0, 281.651, 89876.0, 1.1117),
    (5000.0, 255.676, 54048.0, 0.73643),
    (11000.0, 216.774, 22700.0, 0.36480),
    (15000.0, 216.650, 12111.0, 0.19476),
    (20000.0, 216.650, 5529.3, 0.088910),
    (30000.0, 226.509, 1197.0, 0.018410),
]


@pytest.mark.parametrize("h,t,p,rho", US1976)
def test_isa_matches_us1976(x64, h, t, p, rho):
    isa = jf.ISA()
    assert float(isa.temperature(h)) == pytest.approx(t, abs=ISA_TABLE_TEMPERATURE_ATOL)
    assert float(isa.pressure(h)) == pytest.approx(p, rel=ISA_TABLE_PRESSURE_RTOL)
    assert float(isa.density(h)) == pytest.approx(rho, rel=ISA_TABLE_DENSITY_RTOL)


def test_isa_is_batched_differentiable_and_continuous(x64):
    isa = jf.ISA()
    h = jnp.linspace(-1000.0, 40000.0, 40001)
    rho = np.asarray(isa.density(h))
    assert rho.shape == h.shape and np.all(np.diff(rho) < 0)
    grad = jax.vmap(jax.grad(isa.density))(h)
    assert np.all(np.isfinite(np.asarray(grad))) and np.all(np.asarray(grad) < 0)


def test_constant_atmosphere_and_vacuum():
    atm = jf.ConstantAtmosphere(0.0023769 * 515.378818)  # the seed's slug/ft^3 in kg/m^3
    assert float(atm.density(1234.0)) == pytest.approx(1.225, rel=TYPED_DIGITS_RTOL)
    assert float(jf.ConstantAtmosphere(0.0).density(100.0)) == 0.0
    assert jf.ConstantAtmosphere(1.0).pressure(jnp.zeros(5)).shape == (5,)

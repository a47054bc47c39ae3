"""Atmosphere models (the 1976 US Standard / ISA atmosphere and a constant one) and standard gravity.

Part of the core (the ground floor): it imports nothing above ``jaxflight.core``.

Every model exposes ``density(h)``, ``pressure(h)`` and ``temperature(h)`` for
geometric altitude ``h`` [m] (any shape), returning SI values (kg/m^3, Pa, K)
of the same shape. Models are pytrees, so their parameters can be traced,
batched (``jax.vmap``) and differentiated like any other input.

Reference: U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562), layers 0-4
(geopotential altitude 0 to 47 km); above that the top layer is extended.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxflight.core.pytree import pytree_dataclass

#: Sea-level standard values (ISA).
SEA_LEVEL_DENSITY = 1.225  # kg/m^3
SEA_LEVEL_PRESSURE = 101325.0  # Pa
SEA_LEVEL_TEMPERATURE = 288.15  # K
GAS_CONSTANT_AIR = 287.05287  # J/(kg K)
STANDARD_GRAVITY = 9.80665  # m/s^2
EARTH_RADIUS = 6356766.0  # m, the 1976 standard's effective radius

# Layer bases in geopotential metres and lapse rates [K/m] (US 1976, first 5 layers).
_LAYER_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0])
_LAPSE = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0])


def _layer_tables():
    """Base temperature and pressure of each layer, integrated from sea level."""
    t_base = [SEA_LEVEL_TEMPERATURE]
    p_base = [SEA_LEVEL_PRESSURE]
    for i in range(len(_LAYER_BASE) - 1):
        dh = _LAYER_BASE[i + 1] - _LAYER_BASE[i]
        t0, p0, lapse = t_base[-1], p_base[-1], _LAPSE[i]
        t1 = t0 + lapse * dh
        if lapse == 0.0:
            p1 = p0 * np.exp(-STANDARD_GRAVITY * dh / (GAS_CONSTANT_AIR * t0))
        else:
            p1 = p0 * (t1 / t0) ** (-STANDARD_GRAVITY / (GAS_CONSTANT_AIR * lapse))
        t_base.append(t1)
        p_base.append(p1)
    return np.array(t_base), np.array(p_base)


_T_BASE, _P_BASE = _layer_tables()


def geopotential_altitude(h):
    """Geopotential altitude [m] for geometric altitude ``h`` [m]."""
    return EARTH_RADIUS * h / (EARTH_RADIUS + h)


@pytree_dataclass
class ISA:
    """International Standard Atmosphere (US 1976 up to 47 km geopotential).

    Attributes:
      temperature_offset: () added to the standard temperature profile [K]
        (``ISA(temperature_offset=15.0)`` is "ISA+15"). Pressure keeps the
        standard profile; density follows the ideal-gas law.

    Below sea level the troposphere formula is extended; above 47 km the
    isothermal top layer is extended. Altitude is clipped to [-5 km, 80 km].
    """

    temperature_offset: float = 0.0

    def _layer_values(self, h):
        """Geopotential altitude and the base values of its layer.

        Layer selection is a chain of elementwise selects (no gather), so the
        model fuses into the simulator step on every backend.
        """
        h = jnp.asarray(h, dtype=jnp.result_type(h, float))
        hg = geopotential_altitude(jnp.clip(h, -5000.0, 80000.0))
        base, t0, p0, lapse = (jnp.full_like(hg, v[0]) for v in (_LAYER_BASE, _T_BASE, _P_BASE, _LAPSE))
        for k in range(1, len(_LAYER_BASE)):
            above = hg >= _LAYER_BASE[k]
            base = jnp.where(above, _LAYER_BASE[k], base)
            t0 = jnp.where(above, _T_BASE[k], t0)
            p0 = jnp.where(above, _P_BASE[k], p0)
            lapse = jnp.where(above, _LAPSE[k], lapse)
        return hg - base, t0, p0, lapse

    def temperature(self, h):
        """Static temperature [K] at geometric altitude ``h`` [m]."""
        dh, t0, _, lapse = self._layer_values(h)
        return t0 + lapse * dh + self.temperature_offset

    def pressure(self, h):
        """Static pressure [Pa] at geometric altitude ``h`` [m] (hydrostatic, standard profile)."""
        dh, t0, p0, lapse = self._layer_values(h)
        g_over_r = STANDARD_GRAVITY / GAS_CONSTANT_AIR
        isothermal = lapse == 0.0
        safe_lapse = jnp.where(isothermal, 1.0, lapse)
        ratio = jnp.maximum(1.0 + lapse * dh / t0, 1e-6)
        p_gradient = p0 * jnp.exp((-g_over_r / safe_lapse) * jnp.log(ratio))
        p_isothermal = p0 * jnp.exp(-g_over_r * dh / t0)
        return jnp.where(isothermal, p_isothermal, p_gradient)

    def density(self, h):
        """Air density [kg/m^3] at geometric altitude ``h`` [m]."""
        return self.pressure(h) / (GAS_CONSTANT_AIR * self.temperature(h))


@pytree_dataclass
class ConstantAtmosphere:
    """Air of the same density at every altitude (the seed's model).

    Attributes:
      density_value: () air density [kg/m^3]; 0 is vacuum (no aerodynamic
        force, no thrust). The seed uses 0.0023769 slug/ft^3 = 1.225 kg/m^3.
      temperature_value: () [K], reported only; pressure follows the ideal gas.
    """

    density_value: float = SEA_LEVEL_DENSITY
    temperature_value: float = SEA_LEVEL_TEMPERATURE

    def density(self, h):
        """Density [kg/m^3], the constant, broadcast to the shape of ``h``."""
        h = jnp.asarray(h, dtype=jnp.result_type(h, float))
        return jnp.zeros_like(h) + self.density_value

    def temperature(self, h):
        """Temperature [K], the constant, broadcast to the shape of ``h``."""
        h = jnp.asarray(h, dtype=jnp.result_type(h, float))
        return jnp.zeros_like(h) + self.temperature_value

    def pressure(self, h):
        """Pressure [Pa] from the ideal gas law, rho * R * T."""
        return self.density(h) * GAS_CONSTANT_AIR * self.temperature(h)

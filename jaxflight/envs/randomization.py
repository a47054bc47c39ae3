"""Domain randomisation: one ``Dispersion`` per environment lane, drawn at reset.

The dispersions are the Monte Carlo ones (mass / inertia scale, CG shift, thrust
scale, per-element lift/drag table scale and offset, incidence), drawn by the
same pure function (``jaxflight.core.dispersion.sample_dispersion``, which the
Monte Carlo lane calls too), so an environment lane flies exactly the aircraft a
Monte Carlo lane with the same draws would. The result is a small
``jaxflight.core.dispersion.Dispersion`` pytree carried in the environment state
(``state.info["dispersion"]``) and applied inside the step to the one shared
nominal aircraft (whose tables stay compile-time constants); brax's wrappers
vmap it like any other leaf.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflight.core.aircraft import Aircraft
from jaxflight.core.dispersion import Dispersion, DispersionSpec, ElementGroupSpec, group_members, sample_dispersion
from jaxflight.core.dispersion import Distribution as D

MAIN_WING = ("port aileron", "port flap", "starboard flap", "starboard aileron")


def default_dispersions() -> DispersionSpec:
    """The dispersions of the shipped Monte Carlo scenario (jaxflight/data/default_scenario.toml).

    mass x N(1, 0.04) in [0.85, 1.15], inertia x N(1, 0.05) in [0.8, 1.2], CG shift
    x N(0, 0.03 m), z N(0, 0.02 m), thrust x N(1, 0.03) in [0.9, 1.1], main-wing C_L
    x N(1, 0.03) and C_D x N(1, 0.10) in [0.5, 1.5] (shared over the wing), incidence of
    each main-wing panel + N(0, 0.1 deg).
    """
    n = lambda mean, std, low=-float("inf"), high=float("inf"): D("normal", mean, std, low, high)
    return DispersionSpec(
        mass_scale=n(1.0, 0.04, 0.85, 1.15), inertia_scale=n(1.0, 0.05, 0.8, 1.2),
        cg_shift_x=n(0.0, 0.03), cg_shift_z=n(0.0, 0.02), thrust_scale=n(1.0, 0.03, 0.9, 1.1),
        elements=(ElementGroupSpec(elements=MAIN_WING, cl_scale=n(1.0, 0.03), cd_scale=n(1.0, 0.10, 0.5, 1.5),
                                   shared=True),
                  ElementGroupSpec(elements=MAIN_WING, incidence_deg=n(0.0, 0.1), shared=False)))


class DispersionSampler:
    """Draws per-lane dispersions (host-side configuration, pure traced sampling).

    Args:
      aircraft: the nominal ``Aircraft``.
      dispersions: a ``DispersionSpec`` or any object with its fields, such as
        ``jaxflight.montecarlo.Dispersions`` (``DispersionSpec()`` = none).
    """

    def __init__(self, aircraft: Aircraft, dispersions):
        self.aircraft = aircraft
        self.dispersions = dispersions
        self.spec = DispersionSpec.of(dispersions)
        for group in self.spec.elements:  # unknown element names fail here, not while tracing
            group_members(group, aircraft.element_names)

    def __call__(self, key: jax.Array) -> Dispersion:
        """One lane's ``Dispersion`` for ``key`` (a PRNG key); vmap over keys for a batch.

        The draws of Monte Carlo lane 0 of a run keyed ``key`` (``fold_in(key, 0)``).
        """
        dispersion = sample_dispersion(jax.random.fold_in(key, 0), self.spec, self.aircraft)
        # Constant entries become arrays so that every lane's pytree has the same structure.
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), dispersion)

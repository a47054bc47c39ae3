"""Domain randomisation: one ``Dispersion`` per environment lane, drawn at reset.

The dispersions are the Monte Carlo ones (``jaxflight.montecarlo.Dispersions``:
mass / inertia scale, CG shift, thrust scale, per-element lift/drag table scale
and offset, incidence), drawn by the same code
(``jaxflight.montecarlo.engine.LaneModel.dispersion``), so an environment
lane flies exactly the aircraft a Monte Carlo lane with the same draws would.
The result is a small ``jaxflight.core.dispersion.Dispersion`` pytree carried
in the environment state (``state.info["dispersion"]``) and applied inside the
step to the one shared nominal aircraft (whose tables stay compile-time
constants); brax's wrappers vmap it like any other leaf.
"""

from __future__ import annotations

import jax

from jaxflight.core.aircraft import Aircraft
from jaxflight.core.dispersion import Dispersion
from jaxflight.montecarlo.engine import LaneModel
from jaxflight.montecarlo.scenario import ControlSpec, Dispersions, Dist, ElementDispersion, Scenario

MAIN_WING = ("port aileron", "port flap", "starboard flap", "starboard aileron")


def default_dispersions() -> Dispersions:
    """The dispersions of the shipped Monte Carlo scenario (jaxflight/data/default_scenario.toml).

    mass x N(1, 0.04) in [0.85, 1.15], inertia x N(1, 0.05) in [0.8, 1.2], CG shift
    x N(0, 0.03 m), z N(0, 0.02 m), thrust x N(1, 0.03) in [0.9, 1.1], main-wing C_L
    x N(1, 0.03) and C_D x N(1, 0.10) in [0.5, 1.5] (shared over the wing), incidence of
    each main-wing panel + N(0, 0.1 deg).
    """
    n = Dist.normal
    return Dispersions(
        mass_scale=n(1.0, 0.04, 0.85, 1.15), inertia_scale=n(1.0, 0.05, 0.8, 1.2),
        cg_shift_x=n(0.0, 0.03), cg_shift_z=n(0.0, 0.02), thrust_scale=n(1.0, 0.03, 0.9, 1.1),
        elements=(ElementDispersion(elements=MAIN_WING, cl_scale=n(1.0, 0.03), cd_scale=n(1.0, 0.10, 0.5, 1.5),
                                    shared=True),
                  ElementDispersion(elements=MAIN_WING, incidence_deg=n(0.0, 0.1), shared=False)))


class DispersionSampler:
    """Draws per-lane dispersions (host-side configuration, pure traced sampling).

    Args:
      aircraft: the nominal ``Aircraft``.
      dispersions: a ``jaxflight.montecarlo.Dispersions`` (``Dispersions()`` = none).
    """

    def __init__(self, aircraft: Aircraft, dispersions: Dispersions):
        self.aircraft = aircraft
        self.dispersions = dispersions
        scenario = Scenario(dispersions=dispersions, controls=ControlSpec(mode="constant", constant=()))
        self._model = LaneModel(scenario.validate("<env dispersions>"), aircraft=aircraft)

    def __call__(self, key: jax.Array) -> Dispersion:
        """One lane's ``Dispersion`` for ``key`` (a PRNG key); vmap over keys for a batch."""
        model = self._model
        lane_params, _ = model.init(key, 0)
        dispersion = model.dispersion(model.params(lane_params))
        # Constant entries become arrays so that every lane's pytree has the same structure.
        return jax.tree_util.tree_map(lambda x: jax.numpy.asarray(x, jax.numpy.float32), dispersion)

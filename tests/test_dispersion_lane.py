"""A Monte Carlo lane flies the aircraft it drew: its per-lane ``Dispersion`` inside the step and the
same dispersion baked into a plain ``Aircraft`` (``apply_dispersion``) fly the same flight."""

import jax
import jax.numpy as jnp
import numpy as np
from tolerances import DISPERSED_AGAINST_BAKED_RTOL

from jaxflight import montecarlo as mc
from jaxflight.core import stepping
from jaxflight.core.dynamics import unflatten_state
from jaxflight.core.state import STATUS_OK
from jaxflight.montecarlo.engine import LaneModel

STEPS, RECORD_EVERY = 300, 50  # 3 s of the default scenario (dt 0.01 s): autopilot, wind, gust, turbulence


def _fly(flight, carry):
    """The lane's states after each record: position (R, 3) [m], velocity (R, 3) [m/s], quaternion (R, 4)."""
    run = jax.jit(lambda f, c: stepping.fly(f, c, STEPS, record_every=RECORD_EVERY,
                                            record=lambda cc: unflatten_state(cc.y, cc.status)))
    final, traj, _ = run(flight, carry)
    return final, traj


def test_a_drawn_lane_flies_as_its_baked_aircraft():
    lane = 3
    model = LaneModel(mc.default_scenario())
    p, carry = model.init(jax.random.PRNGKey(7), jnp.int32(lane))
    flight = model.flight(p, jax.random.fold_in(jax.random.PRNGKey(7), lane))
    d = flight.dispersion
    # the default scenario disperses mass, inertia, CG and every element's C_L: the lane is not the nominal plane
    assert d.mass_scale is not None and d.cl_scale is not None and d.incidence_offset is not None

    baked = model.lane_aircraft(p)
    final_d, traj_d = _fly(flight, carry)
    final_b, traj_b = _fly(flight.replace(aircraft=baked, dispersion=None), carry)
    final_n, traj_n = _fly(flight.replace(dispersion=None), carry)  # the nominal aircraft, same lane otherwise

    for f in (final_d, final_b):
        assert int(f.status) == STATUS_OK
    for name in ("position", "velocity", "quaternion", "angular_velocity"):
        dispersed, baked_v = np.asarray(getattr(traj_d, name)), np.asarray(getattr(traj_b, name))
        scale = np.max(np.abs(baked_v)) + 1.0
        np.testing.assert_allclose(dispersed, baked_v, rtol=0, atol=DISPERSED_AGAINST_BAKED_RTOL * scale,
                                   err_msg=name)
    # and the comparison can tell aircraft apart: the nominal plane flies measurably differently
    gap = np.max(np.abs(np.asarray(traj_n.position) - np.asarray(traj_b.position)))
    agree = np.max(np.abs(np.asarray(traj_d.position) - np.asarray(traj_b.position)))
    assert gap > 100 * agree and gap > 0.1, (gap, agree)  # [m]

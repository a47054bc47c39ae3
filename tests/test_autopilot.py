"""The PID autopilot: loop signs, anti-windup, and 10 minutes of calm-air altitude hold."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import F32_ANGLE, F32_IDENTITY, PHYSICS_SETTLED_PITCH_DEG, TRIM_SOLVER_TOL

import jaxflight as jf
from jaxflight.analysis.trim_cache import trimmed_gains
from jaxflight.control.autopilot import (
    AutopilotState,
    AutopilotTargets,
    autopilot,
    autopilot_rollout,
    flight_angles,
)
from jaxflight.core.dispersion import Dispersion, apply_dispersion

G = trimmed_gains(jf.bourg(), 55.0, 1000.0)
T = AutopilotTargets(altitude=1000.0, airspeed=55.0, heading=0.0)
LEVEL = {"altitude": 1000.0, "vertical_speed": 0.0, "airspeed": 55.0, "roll": 0.0, "pitch": G.trim_pitch,
         "heading": 0.0, "p": 0.0, "q": 0.0, "r": 0.0, "dt": 0.01}


def _controls(**changes):
    u, _ = autopilot(G, AutopilotState(), T, **{**LEVEL, **changes})
    return u


def test_trim_point_gives_trim_controls():
    u = _controls()
    np.testing.assert_allclose(float(u.elevator), G.trim_elevator, atol=F32_IDENTITY)
    np.testing.assert_allclose(float(u.throttle), G.trim_throttle, atol=F32_IDENTITY)
    assert float(u.aileron) == 0.0 and float(u.rudder) == 0.0


def test_feed_forward_is_the_solvers_trim_of_the_aircraft_at_hand(x64):
    """No typed trim: the feed-forward follows the aircraft (here 10 % heavier) through ``jaxflight.trim``."""
    heavy = apply_dispersion(jf.bourg(), Dispersion(mass_scale=1.1))
    gains = trimmed_gains(heavy, 55.0, 1000.0)
    ref = jf.trim(heavy, 55.0, 1000.0)
    assert bool(ref.converged)
    np.testing.assert_allclose(gains.trim_throttle, float(ref.controls.throttle), rtol=TRIM_SOLVER_TOL)
    np.testing.assert_allclose(gains.trim_elevator, float(ref.controls.elevator), rtol=TRIM_SOLVER_TOL)
    np.testing.assert_allclose(gains.trim_pitch, float(ref.pitch), rtol=TRIM_SOLVER_TOL)
    # more weight at the same speed: more lift, so a higher angle of attack and more drag
    assert gains.trim_pitch > G.trim_pitch + math.radians(0.1) and gains.trim_throttle > G.trim_throttle


def test_loop_signs():
    # below the target: nose up = elevator toward -1 (+1 is trailing edge down, nose down)
    assert float(_controls(altitude=990.0).elevator) < G.trim_elevator
    assert float(_controls(altitude=1010.0).elevator) > G.trim_elevator
    assert float(_controls(airspeed=50.0).throttle) > G.trim_throttle
    # right wing down (roll > 0): aileron toward -1 (rolls left)
    assert float(_controls(roll=0.2).aileron) < 0.0
    # yawing right (r > 0): rudder left
    assert float(_controls(r=0.1).rudder) < 0.0
    # all within range
    u = _controls(altitude=0.0, airspeed=0.0, roll=3.0, r=5.0)
    for v in (u.throttle, u.elevator, u.aileron, u.rudder):
        assert -1.0 <= float(v) <= 1.0


def test_anti_windup_holds_integrator_while_saturated():
    state = AutopilotState(0.0, 0.0)
    # far too slow: throttle saturates at 1, so the airspeed integrator must not grow
    u, new = autopilot(G, state, T, **{**LEVEL, "airspeed": 0.0})
    assert float(u.throttle) == 1.0
    assert float(new.airspeed_integral) == 0.0
    # unsaturated: it integrates the error
    _, new = autopilot(G, state, T, **{**LEVEL, "airspeed": 54.0})
    np.testing.assert_allclose(float(new.airspeed_integral), 1.0 * 0.01, rtol=F32_IDENTITY)


def test_flight_angles_match_euler():
    roll, pitch, heading = 0.3, -0.2, 2.5
    q = jf.quaternion_from_euler(roll, pitch, heading)
    got = flight_angles(tuple(q[i] for i in range(4)))
    np.testing.assert_allclose([float(x) for x in got], [roll, pitch, heading], atol=F32_ANGLE)


@pytest.fixture(scope="module")
def ten_minutes():
    """Six perturbed starts flown for 600 s in calm air (dt = 0.01 s, explicit Euler)."""
    ac = jf.bourg()
    h0 = jnp.array([980.0, 1020.0, 1000.0, 1000.0, 1000.0, 1010.0])
    v0 = jnp.array([55.0, 55.0, 48.0, 62.0, 55.0, 52.0])
    r0 = jnp.radians(jnp.array([0.0, 0.0, 0.0, 0.0, 15.0, -20.0]))
    s = jf.initial_state(altitude=h0, airspeed=v0, roll=r0, heading=0.3)
    targets = AutopilotTargets(altitude=1000.0, airspeed=55.0, heading=0.0)
    fly = jax.jit(jax.vmap(lambda st: autopilot_rollout(ac, st, G, targets, 0.01, 60000, record_every=100)))
    final, traj, controls = fly(s)
    return final, traj, controls


def test_holds_altitude_for_ten_minutes_in_calm_air(ten_minutes):
    final, traj, _ = ten_minutes
    assert np.all(np.asarray(final.status) == 0)
    h = np.asarray(traj.position[..., 2])  # (6, 600), one record per second
    # stated band: within 25 m at all times (the starts are up to 20 m off), and within
    # 2 m of the target from 60 s to 600 s
    assert np.max(np.abs(h - 1000.0)) < 25.0
    assert np.max(np.abs(h[:, 60:] - 1000.0)) < 2.0
    speed = np.linalg.norm(np.asarray(traj.velocity), axis=-1)
    assert np.max(np.abs(speed[:, 60:] - 55.0)) < 0.5
    roll = np.degrees(np.asarray(jf.euler_from_quaternion(traj.quaternion)[0]))
    assert np.max(np.abs(roll[:, 60:])) < 0.5
    # it settles at the level-flight trim it was given as feed-forward
    pitch = np.degrees(np.asarray(jf.euler_from_quaternion(final.quaternion)[1]))
    np.testing.assert_allclose(pitch, math.degrees(G.trim_pitch), atol=PHYSICS_SETTLED_PITCH_DEG)

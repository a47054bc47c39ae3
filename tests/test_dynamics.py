"""Rigid-body checks: NASA check case Atmos 02, conservation laws, closed forms."""

import csv
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from tolerances import CHECKCASE_TIME_ATOL, F64_IDENTITY, F64_ROLLOUT

import jaxflight as jf

# NASA NESC check case Atmos 02, kept in the repository (source and licence: tests/data/README.md).
CHECKCASES = Path(__file__).resolve().parent / "data" / "nasa_atmos_02_tumbling_brick"


def point_mass(mass, inertia, units="slug"):
    """A body without aerodynamics (one element at the origin)."""
    length = "ft" if units == "slug" else "m"
    return jf.aircraft_from_dict({
        "name": "brick",
        "units": {"length": length, "mass": units, "force": "lbf" if units == "slug" else "N", "angle": "deg"},
        "propulsion": {"max_thrust": 0.0},
        "elements": [{"name": "brick", "mass": mass, "position": [0.0, 0.0, 0.0], "inertia": list(inertia),
                      "table": "none"}],
    })


def read_rates(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time"]) for r in rows])
    pqr = np.array([[float(r[f"bodyAngularRateWrtEi_deg_s_{k}"]) for k in ("Roll", "Pitch", "Yaw")] for r in rows])
    return t, pqr


def simulate_brick(integrator, dt=0.01, seconds=30.0):
    brick = point_mass(0.155404754, (0.001894220, 0.006211019, 0.007194665))
    # NASA's body axes are FRD; ours are FLU: (p, q, r) -> (p, -q, -r).
    omega0 = np.radians([10.0, -20.0, -30.0])
    state = jf.State(jnp.array([0.0, 0.0, 9144.0]), jnp.zeros(3), jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.asarray(omega0))
    steps = int(round(seconds / dt))
    _, traj = jf.rollout(brick, state, jf.Controls(), dt, steps, integrator=integrator,
                         atmosphere=jf.ConstantAtmosphere(0.0))
    t = dt * np.arange(1, steps + 1)
    pqr = np.degrees(np.asarray(traj.angular_velocity)) * np.array([1.0, -1.0, -1.0])
    return np.concatenate([[0.0], t]), np.concatenate([np.degrees(omega0)[None] * [1, -1, -1], pqr])


def test_nasa_atmos02_tumbling_brick_body_rates(x64, capsys):
    assert CHECKCASES.exists(), f"NASA check-case data expected at {CHECKCASES} (see tests/data/README.md)"
    t_rk4, rk4 = simulate_brick("rk4")
    _, eul = simulate_brick("euler")
    files = sorted(CHECKCASES.glob("Atmos_02_sim_*.csv"))
    assert len(files) == 5
    worst_rk4 = worst_euler = 0.0
    for path in files:
        t_ref, ref = read_rates(path)
        idx = np.rint(t_ref / 0.01).astype(int)
        assert np.allclose(t_rk4[idx], t_ref, atol=CHECKCASE_TIME_ATOL)
        err_rk4 = np.max(np.abs(rk4[idx] - ref))
        err_eul = np.max(np.abs(eul[idx] - ref))
        assert err_rk4 < 0.005, f"{path.name}: RK4 body rates off by {err_rk4:.2e} deg/s"
        if path.name in ("Atmos_02_sim_01.csv", "Atmos_02_sim_04.csv"):
            # These two agree with each other to ~1e-10 deg/s; so must we (same step, 4th order).
            assert err_rk4 < 1e-6, f"{path.name}: RK4 body rates off by {err_rk4:.2e} deg/s"
        worst_rk4, worst_euler = max(worst_rk4, err_rk4), max(worst_euler, err_eul)
    with capsys.disabled():
        print(f"\n[Atmos 02] max |body rate error| over 30 s at dt = 0.01 s: RK4 {worst_rk4:.2e} deg/s, "
              f"explicit Euler {worst_euler:.2e} deg/s")
    assert worst_euler > worst_rk4  # Euler is first order: far worse at the same step


def test_torque_free_rotation_conserves_momentum_and_energy(bourg64):
    state = jf.State(jnp.array([0.0, 0.0, 1000.0]), jnp.zeros(3), jf.quaternion_from_euler(0.3, -0.2, 1.0),
                     jnp.array([0.7, -0.4, 1.1]))
    _, traj = jf.rollout(bourg64, state, jf.Controls(), 0.002, 10000, integrator="rk4", record_every=100,
                             atmosphere=jf.ConstantAtmosphere(0.0))
    inertia = np.asarray(bourg64.inertia)

    def invariants(s):
        q, w = np.atleast_2d(np.asarray(s.quaternion)), np.atleast_2d(np.asarray(s.angular_velocity))
        h_body = w @ inertia.T
        # World-frame angular momentum R(q) I omega, with R from the quaternion written out here.
        qw, qx, qy, qz = q.T
        rot = np.stack([
            np.stack([1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)], -1),
            np.stack([2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)], -1),
            np.stack([2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)], -1)], 1)
        h_world = np.einsum("nij,nj->ni", rot, h_body)
        energy = 0.5 * np.einsum("ni,ni->n", w, h_body)
        return h_world, energy

    h0, e0 = invariants(state)
    h, e = invariants(traj)
    assert np.max(np.linalg.norm(h - h0, axis=-1)) / np.linalg.norm(h0) < 1e-9  # stated tolerance
    assert np.max(np.abs(e - e0)) / e0[0] < 1e-9
    assert np.max(np.abs(np.linalg.norm(np.asarray(traj.quaternion), axis=-1) - 1.0)) < 1e-12


@pytest.mark.parametrize("integrator", ["rk4", "semi_implicit", "euler"])
def test_ballistic_flight_matches_closed_form(bourg64, integrator):
    p0, v0, g, dt, n = np.array([0.0, 0.0, 2000.0]), np.array([30.0, -5.0, 20.0]), 9.80665, 0.01, 500
    state = jf.State(jnp.asarray(p0), jnp.asarray(v0), jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(3))
    final, _ = jf.rollout(bourg64, state, jf.Controls(), dt, n, integrator=integrator,
                          atmosphere=jf.ConstantAtmosphere(0.0))
    t = n * dt
    gvec = np.array([0.0, 0.0, -g])
    # Exact discrete solutions: RK4 is exact for a quadratic; Euler lags by g dt t / 2; semi-implicit leads by it.
    offset = {"rk4": 0.0, "euler": -0.5, "semi_implicit": 0.5}[integrator] * dt * t
    expected = p0 + v0 * t + gvec * (0.5 * t * t + offset)
    np.testing.assert_allclose(np.asarray(final.position), expected, rtol=F64_IDENTITY, atol=F64_ROLLOUT)
    np.testing.assert_allclose(np.asarray(final.velocity), v0 + gvec * t, rtol=F64_IDENTITY, atol=F64_ROLLOUT)


def test_rk4_converges_at_fourth_order(bourg64):
    """Halving dt cuts the RK4 error of a flown (aerodynamic) trajectory by about 16."""
    state = jf.initial_state(altitude=1000.0, airspeed=50.0, pitch=0.05)
    controls = jf.Controls(throttle=0.5, elevator=-0.1, aileron=0.1)

    def fly(dt, n):  # one compiled step (dt is traced), n eager calls
        s = state
        for _ in range(n):
            s = jf.step(bourg64, s, controls, dt, integrator="rk4")
        return np.asarray(s.position)

    # 4 s at dt = 0.08 and 0.04 s: with the finite-wing, propeller plane the 0.02 s error (~1e-6 m)
    # is already down at the level of the model's C1 blends (smoothstep post-stall), so larger steps
    ref = fly(0.005, 800)
    errors = [np.linalg.norm(fly(dt, n) - ref) for dt, n in ((0.08, 50), (0.04, 100))]
    assert 10.0 < errors[0] / errors[1] < 22.0

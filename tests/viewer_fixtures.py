"""Small recorded flights for the export and viewer tests (imported by test_export.py and test_viewer.py).

``make_montecarlo_folder`` writes a folder shaped like a ``jaxflight montecarlo`` output with the
sampled-lane keys the replay reads (``sample_lane``, ``sample_time``, ``sample_state`` (T, S, 13),
``sample_events``, ``sample_status``), from a real batched simulation of four lanes chosen to end
differently (cruise, a stall, a dive into the ground, a hard pull); their events are computed from
the simulation itself, as the Monte Carlo engine defines them (ground: z < 0; stall: the stall
flag; load factor outside [-1.5, 3.5] g), and a lane that reaches the ground stops there.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxflight as jf

DT, RECORD_EVERY, DURATION = 0.01, 10, 4.0
LANE_IDS = np.array([0, 5, 9, 12])
LOAD_LIMITS = (-1.5, 3.5)


def simulate_lanes():
    """(times (T,), states (T, S, 13) float64, stall (S, T), load_factor (S, T), airspeed (S, T))."""
    aircraft = jf.bourg()
    deg = math.radians
    state = jf.initial_state(altitude=jnp.array([1000.0, 1000.0, 40.0, 1000.0]),
                             airspeed=jnp.array([55.0, 30.0, 55.0, 80.0]),
                             pitch=jnp.array([0.0, deg(25.0), deg(-30.0), 0.0]),
                             flight_path_angle=jnp.array([0.0, 0.0, deg(-30.0), 0.0]),
                             roll=jnp.array([0.0, 0.0, 0.0, deg(10.0)]))
    controls = jf.Controls(throttle=jnp.array([0.35, 0.0, 0.35, 0.5]), elevator=jnp.array([0.05, -0.6, 0.05, -1.0]),
                           aileron=jnp.array([0.0, 0.0, 0.0, 0.1]), rudder=jnp.zeros(4), flap=jnp.zeros(4))
    steps = round(DURATION / DT)

    def lane(s, c):
        _, traj = jf.rollout(aircraft, s, c, DT, steps, integrator="rk4", record_every=RECORD_EVERY)
        traj = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), s, traj)
        out = jax.vmap(lambda x: jf.loads(aircraft, x, c))(traj)
        nz = out.force_body[:, 2] / (aircraft.mass * 9.80665)
        flat = jnp.concatenate([traj.position, traj.velocity, traj.quaternion, traj.angular_velocity], axis=-1)
        return flat, out.stall, nz, out.airspeed, traj.status

    flat, stall, nz, airspeed, status = (np.array(x) for x in jax.jit(jax.vmap(lane))(state, controls))
    times = np.arange(flat.shape[1]) * DT * RECORD_EVERY
    # a lane that reaches the ground stops there (the Monte Carlo "stop" action): hold its state
    for i in range(flat.shape[0]):
        below = np.nonzero(flat[i, :, 2] < 0.0)[0]
        if below.size:
            k = below[0]
            flat[i, k:] = flat[i, k]
            for a in (stall, nz, airspeed, status):
                a[i, k:] = a[i, k]
    return times, np.transpose(flat, (1, 0, 2)), stall, nz, airspeed, status


def make_montecarlo_folder(folder: Path) -> dict:
    """Write results.npz + scenario.toml into folder; returns the arrays written (and ``expected`` outcomes)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    times, states, stall, nz, airspeed, status = simulate_lanes()
    bits = jf.montecarlo.EVENT_BITS
    events = np.zeros(states.shape[1], np.int64)
    events |= np.where(np.any(states[:, :, 2] < 0.0, axis=0), bits["ground"], 0)
    events |= np.where(np.any(stall, axis=1), bits["stall"], 0)
    events |= np.where(np.any((nz < LOAD_LIMITS[0]) | (nz > LOAD_LIMITS[1]), axis=1), bits["load_factor"], 0)
    arrays = {
        "sample_lane": LANE_IDS, "sample_time": times, "sample_state": states.astype(np.float32),
        "sample_events": events, "sample_status": status[:, -1].astype(np.int64),
        # the summary outputs of the sampled lanes at the record ends, as results.npz has them
        "times": times[1:], "outputs": np.array(["altitude", "airspeed", "load_factor"]),
        "sample": np.stack([states[1:, :, 2].T, airspeed[:, 1:], nz[:, 1:]], axis=-1).astype(np.float32),
        "event_names": np.array(list(bits)),
    }
    np.savez(folder / "results.npz", **arrays)
    (folder / "scenario.toml").write_text(jf.montecarlo.default_scenario().to_toml())
    return arrays

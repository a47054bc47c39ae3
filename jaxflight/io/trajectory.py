"""Trajectory tables for output: flat NumPy arrays with units, and CSV writing.

A table maps column names to (lanes, records) arrays; ``time`` is (records,).
"""

from __future__ import annotations

import csv
from pathlib import Path

import jax
import numpy as np

from jaxflight.core.api import loads
from jaxflight.core.state import euler_from_quaternion

#: Column -> unit, in the order written to CSV.
COLUMNS = {
    "x": "m", "y": "m", "altitude": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "airspeed": "m/s",
    "roll_deg": "deg", "pitch_deg": "deg", "heading_deg": "deg", "p": "rad/s", "q": "rad/s", "r": "rad/s",
    "alpha_deg": "deg", "stall": "bool", "status": "bits",
}


def trajectory_table(aircraft, traj, controls, times, *, atmosphere=None, wind=None) -> dict:
    """Flatten a batched trajectory (State with leaves (lanes, records, ...)) into named columns.

    ``alpha_deg`` is the mean angle of attack of the stall-watched (main wing)
    elements, or of all elements if none is watched.
    """
    flat = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:]), traj)
    lanes, records = traj.position.shape[:2]
    out = jax.jit(jax.vmap(lambda s: loads(aircraft, s, controls, atmosphere=atmosphere, wind=wind)))(flat)
    roll, pitch, heading = euler_from_quaternion(flat.quaternion)
    watch = np.asarray(aircraft.stall_check) > 0.5
    alpha = np.asarray(out.alpha_deg)
    alpha = alpha[:, watch].mean(axis=1) if watch.any() else alpha.mean(axis=1)
    pos, vel, omega = (np.asarray(v) for v in (flat.position, flat.velocity, flat.angular_velocity))
    cols = {
        "x": pos[:, 0], "y": pos[:, 1], "altitude": pos[:, 2], "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2],
        "airspeed": np.asarray(out.airspeed), "roll_deg": np.degrees(np.asarray(roll)),
        "pitch_deg": np.degrees(np.asarray(pitch)), "heading_deg": np.degrees(np.asarray(heading)),
        "p": omega[:, 0], "q": omega[:, 1], "r": omega[:, 2], "alpha_deg": alpha,
        "stall": np.asarray(out.stall), "status": np.asarray(flat.status),
    }
    table = {k: v.reshape(lanes, records) for k, v in cols.items()}
    table["time"] = np.asarray(times, dtype=np.float64)
    return table


def write_csv(path: Path, table: dict, lanes: int | None = None) -> None:
    """Long-format CSV: one row per (lane, time), header with units."""
    n = table["x"].shape[0] if lanes is None else min(lanes, table["x"].shape[0])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["lane", "time [s]"] + [f"{c} [{u}]" for c, u in COLUMNS.items()])
        for lane in range(n):
            block = np.stack([table[c][lane].astype(np.float64) for c in COLUMNS], axis=1)
            for t, row in zip(table["time"], block):
                w.writerow([lane, f"{t:.6g}"] + [f"{v:.9g}" for v in row])

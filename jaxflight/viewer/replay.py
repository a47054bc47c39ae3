"""What the replay page gets from a recording (``jaxflight view``): lanes, states and HUD series as JSON.

HUD series come from the recording where it has them (``airspeed``, ``alpha_deg``, ``stall``,
``load_factor`` channels), otherwise from the recorded motion itself: ground speed for airspeed,
body-axis angle of attack and sideslip of the ground velocity, and the load factor from the
specific force of the recorded velocities; ``sources`` says which.
"""

from __future__ import annotations

import math

import numpy as np

from ..export.kinematics import air_angles, euler
from ..export.recording import OUTCOMES, Recording

#: At most this many (lane, record) pairs go to the page; longer recordings are thinned in time.
MAX_SAMPLES = 400_000


def _round(a, decimals):
    a = np.round(np.asarray(a, np.float64), decimals)
    return np.where(np.isfinite(a), a, np.nan)


def _tolist(a):
    """Nested lists with NaN as None (JSON has no NaN)."""
    a = np.asarray(a, np.float64)
    return np.where(np.isfinite(a), a, None).tolist()


def replay_data(recording: Recording, geometry: dict | None = None, title: str = "") -> dict:
    """The JSON-ready replay of a recording (optionally with the aircraft drawing).

    Returns:
      {"mode": "view", "title", "kind", "time" (T,) [s], "lanes": [{"index", "lane", "outcome",
      "events", "status"}], "outcomes": counts per outcome, "position" (S, T, 3) [m],
      "quaternion" (S, T, 4), "hud": name -> (S, T) series, "sources": name -> "recorded" |
      "kinematic", "stride": records kept (every k-th), "geometry"}.
    """
    rec = recording
    s, t = rec.lanes, rec.time.size
    stride = max(1, math.ceil(s * t / MAX_SAMPLES))
    keep = np.arange(0, t, stride)
    if keep[-1] != t - 1:
        keep = np.append(keep, t - 1)
    q = rec.quaternion[:, keep]
    vel = rec.velocity[:, keep]
    roll, pitch, heading = (np.degrees(a) for a in euler(q))
    alpha_k, beta_k, speed = air_angles(q, vel)
    ch = {k: v[:, keep] for k, v in rec.channels.items()}
    force = rec.specific_force()[:, keep]
    hud = {"altitude": rec.position[:, keep, 2], "vertical_speed": vel[..., 2], "roll_deg": roll,
           "pitch_deg": pitch, "heading_deg": np.mod(heading, 360.0),
           "yaw_rate_dps": -np.degrees(rec.angular_velocity[:, keep, 2]), "beta_deg": np.degrees(beta_k)}
    sources = {"beta_deg": "kinematic"}
    for name, recorded, fallback in (("airspeed", ch.get("airspeed"), speed),
                                     ("alpha_deg", ch.get("alpha_deg"), np.degrees(alpha_k)),
                                     ("load_factor", ch.get("load_factor"), force[..., 2] / 9.80665)):
        use = recorded is not None and np.any(np.isfinite(recorded))
        hud[name] = np.where(np.isfinite(recorded), recorded, fallback) if use else fallback
        sources[name] = "recorded" if use else "kinematic"
    if "stall" in ch:
        hud["stall"] = ch["stall"]
        sources["stall"] = "recorded"
    decimals = {"altitude": 2, "vertical_speed": 2, "airspeed": 2, "load_factor": 3}
    lanes = [{"index": i, "lane": int(rec.lane[i]), "outcome": rec.outcome(i), "events": rec.event_names(i),
              "status": int(rec.status[i])} for i in range(s)]
    counts = {o: sum(1 for lane in lanes if lane["outcome"] == o) for o in OUTCOMES}
    return {"mode": "view", "title": title, "kind": rec.kind, "time": _round(rec.time[keep], 4).tolist(),
            "lanes": lanes, "outcomes": counts, "stride": stride,
            "position": _tolist(_round(rec.position[:, keep], 3)), "quaternion": _tolist(_round(q, 6)),
            "hud": {k: _tolist(_round(v, decimals.get(k, 2))) for k, v in hud.items()}, "sources": sources,
            "geometry": geometry}

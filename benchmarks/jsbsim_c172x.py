"""JSBSim's Cessna 172 (``c172x``) as a reference: trims, manoeuvres, thrust map and linear modes.

JSBSim (``pip install jsbsim``, the ``bench`` extra) ships c172x in its wheel and runs offline.
The driving code follows ``benchmarks/fit_jsbsim.py`` (trim with ``simulation/do_simple_trim``,
the 120 Hz loop, the control mapping checked there by pulses), generalised to any speed and
altitude and to multi-axis inputs.

Control mapping to jaxflight (``Controls``, see ``controls``): throttle = throttle command; the
surfaces from their positions on the scales of c172x's commands (elevator +1 = 23 deg trailing
edge down, -1 = 28 deg up; aileron +15 / -20 deg; rudder +-16 deg, sign flipped: JSBSim's + yaws
left, jaxflight's right), which jaxflight's c172.toml uses too. Inputs are added to the commands.

Frames: JSBSim's body axes are x forward, y right, z down; jaxflight's x forward, y left, z up
(v and w, q and r change sign).
"""

from __future__ import annotations

import math
import tempfile

import numpy as np

import jsbsim

FT = 0.3048
LBF = 4.4482216152605
DT_SIM = 1.0 / 120.0  # JSBSim's default rate
MODEL = "c172x"
_SCRATCH = tempfile.mkdtemp(prefix="jsbsim-out-")


def new_fdm(model: str = MODEL):
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.set_output_path(_SCRATCH)  # c172x asks for a CSV file (JSBout172B.csv): not in the working directory
    if not fdm.load_model(model):
        raise RuntimeError(f"JSBSim could not load {model}")
    fdm.disable_output()  # c172x asks for a CSV file (JSBout172B.csv) in the working directory
    return fdm


def trimmed(airspeed: float, altitude: float, model: str = MODEL):
    """JSBSim trimmed in level flight at true airspeed [m/s] and altitude [m] (engine running)."""
    fdm = new_fdm(model)
    fdm["ic/h-sl-ft"] = altitude / FT
    fdm["ic/vt-fps"] = airspeed / FT
    fdm["ic/psi-true-deg"] = 0.0
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["simulation/do_simple_trim"] = 1
    return fdm


def controls(fdm, lateral_trim=(0.0, 0.0)) -> np.ndarray:
    """jaxflight (throttle, aileron, elevator, rudder, flap) of JSBSim's current surface positions.

    The surfaces' positions, not the pilot's commands: c172x's elevator actuator has a 0.05 rad
    hysteresis band and its ailerons a rate limit, which would otherwise count as airframe
    differences (an elevator doublet of +-2 deg leaves the elevator 0.8 deg up). Scales: elevator
    +23 deg down / -28 deg up per unit, aileron (left surface) +15 / -20 deg, rudder +-16 deg with
    the sign flipped (JSBSim + yaws left). ``lateral_trim`` (aileron, rudder; jaxflight units and
    signs) is subtracted: jaxflight's element model has no propeller torque or p-factor, and the
    c172 model's CG is on the centreline (``benchmarks/c172_model.py``); JSBSim's trimmed aileron
    and rudder balance those.
    """
    elev = math.degrees(fdm["fcs/elevator-pos-rad"])
    ail = math.degrees(fdm["fcs/left-aileron-pos-rad"])
    rud = math.degrees(fdm["fcs/rudder-pos-rad"])
    return np.array([fdm["fcs/throttle-cmd-norm"], (ail / 15.0 if ail > 0 else ail / 20.0) - lateral_trim[0],
                     elev / 23.0 if elev > 0 else elev / 28.0, -rud / 16.0 - lateral_trim[1], 0.0])


def lateral_trim(fdm):
    """The trimmed aileron and rudder in jaxflight's units and signs."""
    u = controls(fdm)
    return (float(u[1]), float(u[3]))


#: outputs recorded, in the channels of ``jaxflight.identification.records`` (SI, aerospace meaning)
CHANNELS = ("airspeed", "altitude", "alpha", "beta", "roll", "pitch", "heading", "p", "q", "r", "ax", "ay", "az")


def outputs(fdm) -> np.ndarray:
    m = fdm["inertia/mass-slugs"]
    psi = fdm["attitude/psi-rad"]
    return np.array([fdm["velocities/vt-fps"] * FT, fdm["position/h-sl-meters"], fdm["aero/alpha-rad"],
                     fdm["aero/beta-rad"], fdm["attitude/phi-rad"], fdm["attitude/theta-rad"],
                     math.atan2(math.sin(psi), math.cos(psi)),
                     fdm["velocities/p-rad_sec"], fdm["velocities/q-rad_sec"], fdm["velocities/r-rad_sec"],
                     fdm["forces/fbx-total-lbs"] / m * FT, fdm["forces/fby-total-lbs"] / m * FT,
                     fdm["forces/fbz-total-lbs"] / m * FT])


def state_vector(fdm) -> np.ndarray:
    """(h, u, v, w, roll, pitch, heading, p, q, r) in jaxflight's body axes (``fitting.state_from_z``)."""
    u, v, w = (fdm[f"velocities/{c}-fps"] * FT for c in "uvw")
    p, q, r = (fdm[f"velocities/{c}-rad_sec"] for c in "pqr")
    psi = fdm["attitude/psi-rad"]
    return np.array([fdm["position/h-sl-meters"], u, -v, -w, fdm["attitude/phi-rad"], fdm["attitude/theta-rad"],
                     math.atan2(math.sin(psi), math.cos(psi)), p, -q, -r])


def trim_point(airspeed: float, altitude: float) -> dict:
    """JSBSim's level trim: alpha [rad], throttle, elevator (jaxflight convention), aileron/rudder trims."""
    fdm = trimmed(airspeed, altitude)
    u = controls(fdm)
    return dict(airspeed=airspeed, altitude=altitude, alpha=fdm["aero/alpha-rad"], pitch=fdm["attitude/theta-rad"],
                throttle=float(u[0]), elevator=float(u[2]), aileron=float(u[1]), rudder=float(u[3]),
                thrust=fdm["propulsion/engine/thrust-lbs"] * LBF, rpm=fdm["propulsion/engine/engine-rpm"],
                power_hp=fdm["propulsion/engine/power-hp"], mass=fdm["inertia/mass-slugs"] * 14.593902937206364)


_COMMAND = {"throttle": "fcs/throttle-cmd-norm", "aileron": "fcs/aileron-cmd-norm",
            "elevator": "fcs/elevator-cmd-norm", "rudder": "fcs/rudder-cmd-norm"}


def fly(inputs, airspeed: float, altitude: float, duration: float, every: int = 6):
    """Fly JSBSim from level trim with extra commands; sampled every ``every`` steps (120 / every Hz).

    Args:
      inputs: {control: f(t) -> extra command (jaxflight sign: rudder + yaws right)} on top of trim.
    Returns:
      dict(time (T,), controls (T, 5) jaxflight controls (mean surface positions over each
      interval; aileron and rudder relative to their trims), outputs (T, len(CHANNELS)), z0 (10,)
      initial state, trim (the trimmed controls, aileron and rudder 0)).
    """
    fdm = trimmed(airspeed, altitude)
    z0 = state_vector(fdm)
    lateral = lateral_trim(fdm)  # aileron and rudder relative to JSBSim's trim (see ``controls``)
    base = {c: fdm[cmd] for c, cmd in _COMMAND.items()}
    trim_u = controls(fdm, lateral)
    n = int(round(duration / (DT_SIM * every))) + 1
    us, ys = [], []
    for i in range(n):
        t = i * DT_SIM * every
        ys.append(outputs(fdm))
        if i == n - 1:
            us.append(controls(fdm, lateral))
            break
        for c, f in inputs.items():  # the command held over the next sample interval (zero-order hold)
            lo = 0.0 if c == "throttle" else -1.0
            sign = -1.0 if c == "rudder" else 1.0
            fdm[_COMMAND[c]] = float(np.clip(base[c] + sign * f(t), lo, 1.0))
        acc = np.zeros(5)
        for _ in range(every):  # the surfaces' mean position over the interval
            fdm.run()
            acc += controls(fdm, lateral)
        us.append(acc / every)
    return dict(time=np.arange(n) * DT_SIM * every, controls=np.array(us), outputs=np.array(ys), z0=z0,
                trim=trim_u)


def thrust_map(throttles, airspeeds, altitude: float, settle: float = 12.0) -> np.ndarray:
    """Steady thrust [N] (len(throttles), len(airspeeds)) of c172x's engine and propeller.

    The airframe is frozen (JSBSim's integrators set to none) at the airspeed, zero angle of attack,
    while the engine and propeller RPM settle for ``settle`` seconds at the throttle.
    """
    out = np.zeros((len(throttles), len(airspeeds)))
    for i, thr in enumerate(throttles):
        for j, v in enumerate(airspeeds):
            fdm = new_fdm()
            fdm["ic/h-sl-ft"] = altitude / FT
            fdm["ic/vt-fps"] = max(v, 0.01) / FT
            fdm["ic/alpha-deg"] = 0.0
            fdm["ic/gamma-deg"] = 0.0
            fdm.run_ic()
            fdm["propulsion/set-running"] = -1
            for k in ("rate/rotational", "rate/translational", "position/rotational", "position/translational"):
                fdm["simulation/integrator/" + k] = 0
            fdm["fcs/throttle-cmd-norm"] = thr
            fdm["fcs/mixture-cmd-norm"] = 1.0
            for _ in range(int(settle / DT_SIM)):
                fdm.run()
            out[i, j] = fdm["propulsion/engine/thrust-lbs"] * LBF
    return out


def linear_modes(airspeed: float, altitude: float) -> dict:
    """Eigenvalues of JSBSim's own linearisation (``FGLinearization``) at level trim, by axis.

    Longitudinal block: (Vt, alpha, theta, q) (engine RPM left out: the element model has none);
    lateral block: (beta, phi, p, r). Returns {"longitudinal": eig, "lateral": eig, "rpm": eig_with_rpm}.
    """
    fdm = trimmed(airspeed, altitude)
    lin = jsbsim.FGLinearization(fdm)
    a = np.array(lin.system_matrix)
    names = list(lin.x_names)
    lon = [names.index(k) for k in ("Vt", "Alpha", "Theta", "Q")]
    lat = [names.index(k) for k in ("Beta", "Phi", "P", "R")]
    lon_rpm = lon + [names.index("Rpm0")]
    return {"longitudinal": np.linalg.eigvals(a[np.ix_(lon, lon)]),
            "longitudinal_with_rpm": np.linalg.eigvals(a[np.ix_(lon_rpm, lon_rpm)]),
            "lateral": np.linalg.eigvals(a[np.ix_(lat, lat)]), "names": names}


def classify(lon_eigs, lat_eigs) -> dict:
    """Name the modes of the two 4x4 blocks: short period and phugoid (two pairs, by |lambda|);
    dutch roll (the oscillatory lateral pair), roll (the fast real root), spiral (the slow one)."""
    lon = sorted([e for e in lon_eigs if e.imag >= 0], key=lambda e: -abs(e))
    out = {}
    pairs = [e for e in lon if e.imag > 1e-9]
    if len(pairs) == 2:
        out["short period"], out["phugoid"] = complex(pairs[0]), complex(pairs[1])
    lat_c = [e for e in lat_eigs if e.imag > 1e-9]
    lat_r = sorted([e.real for e in lat_eigs if abs(e.imag) <= 1e-9], key=lambda x: -abs(x))
    if lat_c:
        out["dutch roll"] = complex(lat_c[0])
    if len(lat_r) == 2:
        out["roll subsidence"], out["spiral"] = complex(lat_r[0]), complex(lat_r[1])
    return out

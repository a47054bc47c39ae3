"""Score a jaxflight aircraft against a JSBSim model on the 34 criteria (issue 22).

    python benchmarks/jsbsim_validation.py --aircraft c172 --model c172p [--out results.json]
    python benchmarks/jsbsim_validation.py --aircraft path/to/pa28.toml --model pa28

The aircraft is a shipped name or a TOML file; the model any JSBSim model name
(``benchmarks/jsbsim_reference.py``). The same aircraft should be on both sides: its mass, CG and
inertia those of the JSBSim model as loaded, its controls on the model's deflection scales.

Criteria (``checks``; 34 with the default speeds), in three groups (``groups``):
  * trim (4): level trim at 30, 35, ..., 60 m/s, 1000 m: angle of attack within 1 deg and throttle
    within 0.05 at every speed, elevator sign at every speed, elevator trend with speed;
  * manoeuvres (12): at 50 m/s, 1000 m, 30 s open loop from each side's own trim with the same
    control changes (JSBSim's surface positions minus its trim, added to jaxflight's trim): elevator
    doublet, aileron-rudder doublet, throttle step; RMS errors of airspeed < 1 m/s, altitude < 5 m,
    roll < 2 deg, pitch < 2 deg;
  * modes (18): at 35, 50 and 60 m/s, ``jaxflight.linearize`` / ``modes`` against the eigenvalues of
    JSBSim's ``FGLinearization``: natural frequency within 20 % for short period, phugoid, dutch roll
    and roll subsidence, phugoid period within 15 %, and the spiral by its sign and its time to
    double (or to halve, when stable), ln 2 / |lambda|, within 30 % (not a frequency ratio: the
    spiral is nearly neutral and its frequency's ratio says little).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import jaxflight as jf  # noqa: E402
from benchmarks import jsbsim_reference as J  # noqa: E402
from jaxflight.identification import manoeuvres as mn  # noqa: E402
from jaxflight.identification import records as rc  # noqa: E402

ALTITUDE = 1000.0
TRIM_SPEEDS = (30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0)
MODE_SPEEDS = (35.0, 50.0, 60.0)
HELD_OUT_SPEED, HELD_OUT_DURATION = 50.0, 30.0
EVERY = 6  # JSBSim steps per record sample: 20 Hz
MODE_NAMES = ("short period", "phugoid", "dutch roll", "roll subsidence", "spiral")
#: criteria thresholds (the issue's)
TRIM_ALPHA_DEG, TRIM_THROTTLE = 1.0, 0.05
RMS_LIMITS = {"airspeed": 1.0, "altitude": 5.0, "roll": 2.0, "pitch": 2.0}  # m/s, m, deg, deg
FREQUENCY_REL, PHUGOID_PERIOD_REL, SPIRAL_TIME_REL = 0.2, 0.15, 0.3


def held_out_inputs():
    """The held-out manoeuvres: {name: {control: f(t)}} (jaxflight signs)."""
    return {
        "elevator doublet": {"elevator": lambda t: float(mn.doublet(t, start=2.0, width=1.0, amplitude=0.08))},
        "aileron-rudder doublet": {
            "aileron": lambda t: float(mn.doublet(t, start=2.0, width=1.0, amplitude=0.15)),
            "rudder": lambda t: float(mn.doublet(t, start=6.0, width=1.0, amplitude=0.15))},
        "throttle step": {"throttle": lambda t: float(mn.step_input(t, start=2.0, amplitude=0.1))},
    }


def _f64(aircraft):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)


def trims(aircraft, model: str, speeds=TRIM_SPEEDS, altitude: float = ALTITUDE):
    """jaxflight's and JSBSim's level trims at ``speeds``: (rows, summary)."""
    with jax.enable_x64(True):
        r = jf.trim(_f64(aircraft), np.array(speeds), altitude)
    rows = []
    for i, v in enumerate(speeds):
        ref = J.trim_point(model, v, altitude)
        rows.append(dict(airspeed=v, status=str(r.describe()[i]),
                         alpha_deg=math.degrees(float(r.alpha[i])), jsbsim_alpha_deg=math.degrees(ref["alpha"]),
                         throttle=float(r.controls.throttle[i]), jsbsim_throttle=ref["throttle"],
                         elevator=float(r.controls.elevator[i]), jsbsim_elevator=ref["elevator"],
                         aileron=float(r.controls.aileron[i]), jsbsim_aileron=ref["aileron"],
                         rudder=float(r.controls.rudder[i]), jsbsim_rudder=ref["rudder"],
                         pitch_deg=math.degrees(float(r.pitch[i])), jsbsim_pitch_deg=math.degrees(ref["pitch"])))
    for row in rows:
        row["d_alpha_deg"] = row["alpha_deg"] - row["jsbsim_alpha_deg"]
        row["d_throttle"] = row["throttle"] - row["jsbsim_throttle"]
        row["elevator_sign_agrees"] = bool(np.sign(row["elevator"]) == np.sign(row["jsbsim_elevator"]))
    el = np.array([r_["elevator"] for r_ in rows])
    ej = np.array([r_["jsbsim_elevator"] for r_ in rows])
    summary = dict(max_abs_d_alpha_deg=float(max(abs(r_["d_alpha_deg"]) for r_ in rows)),
                   max_abs_d_throttle=float(max(abs(r_["d_throttle"]) for r_ in rows)),
                   elevator_sign_agrees=[r_["elevator_sign_agrees"] for r_ in rows],
                   elevator_trend_agrees=bool(np.all(np.sign(np.diff(el)) == np.sign(np.diff(ej)))),
                   all_converged=all(r_["status"] == "converged" for r_ in rows))
    return rows, summary


def simulate(aircraft, trim, controls, dt_record, sub: int = 5):
    """jaxflight open loop from its trim: controls (T, 5) held over each record interval, RK4 at
    dt_record / sub. Returns airspeed [m/s], altitude [m], roll and pitch [deg], each (T,)."""
    u = jnp.asarray(np.repeat(controls[:-1], sub, axis=0))
    seq = jf.Controls(*(u[:, i] for i in range(5)))
    with jax.enable_x64(True):
        final, traj = jf.rollout(aircraft, trim.state, seq, dt_record / sub, u.shape[0], integrator="rk4",
                                 record_every=sub)
    pos = np.concatenate([np.asarray(trim.state.position)[None], np.asarray(traj.position)])
    vel = np.concatenate([np.asarray(trim.state.velocity)[None], np.asarray(traj.velocity)])
    quat = np.concatenate([np.asarray(trim.state.quaternion)[None], np.asarray(traj.quaternion)])
    roll, pitch, _ = (np.asarray(a) for a in jf.euler_from_quaternion(jnp.asarray(quat)))
    return dict(airspeed=np.linalg.norm(vel, axis=-1), altitude=pos[:, 2], roll=np.degrees(roll),
                pitch=np.degrees(pitch))


def manoeuvres(aircraft, model: str, speed: float = HELD_OUT_SPEED, duration: float = HELD_OUT_DURATION,
               altitude: float = ALTITUDE):
    """The held-out manoeuvres, both sides from their own trim: RMS errors, JSBSim's peak excursions."""
    out = {}
    with jax.enable_x64(True):
        ac = _f64(aircraft)
        trim = jf.trim(ac, speed, altitude)
        u_trim = np.array([float(getattr(trim.controls, c)) for c in rc.CONTROL_CHANNELS])
        for name, inputs in held_out_inputs().items():
            run = J.fly(model, inputs, speed, altitude, duration, EVERY)
            delta = run["controls"] - run["trim"][None, :]
            dt = EVERY * J.DT_SIM
            sim = simulate(ac, trim, u_trim[None, :] + delta, dt)
            out[name] = manoeuvre_errors(sim, run["outputs"], dt)
    return out


def manoeuvre_errors(sim: dict, outputs: np.ndarray, dt: float) -> dict:
    """One held-out manoeuvre scored: RMS errors of airspeed [m/s], altitude [m], roll and pitch [deg]
    of ``sim`` (``simulate``'s series) against JSBSim's ``outputs`` (T, channels of ``fly``), JSBSim's
    peak excursions from its start, and both series every 10th sample."""
    ref = dict(airspeed=outputs[:, 0], altitude=outputs[:, 1], roll=np.degrees(outputs[:, 4]),
               pitch=np.degrees(outputs[:, 5]))
    rms = {k: float(np.sqrt(np.mean((sim[k] - ref[k]) ** 2))) for k in ref}
    peak = {k: float(np.max(np.abs(ref[k] - ref[k][0]))) for k in ref}
    return dict(rms=rms, jsbsim_peak_excursion=peak, dt=dt,
                series={k: dict(jaxflight=sim[k][::10].tolist(), jsbsim=ref[k][::10].tolist()) for k in ref})


def _eig_dict(lam):
    lam = complex(lam)
    wn = abs(lam)
    return dict(eigenvalue=[lam.real, lam.imag], natural_frequency=wn, damping_ratio=-lam.real / wn if wn else 0.0,
                period=2 * math.pi / abs(lam.imag) if abs(lam.imag) > 1e-9 else None,
                time_to_double=math.log(2.0) / lam.real if abs(lam.imag) <= 1e-9 and lam.real != 0 else None)


def modes(aircraft, model: str, speeds=MODE_SPEEDS, altitude: float = ALTITUDE, with_rpm: bool = False):
    """jaxflight's modes against JSBSim's linearisation at ``speeds``: {speed: {mode: row}}.

    ``time_to_double`` [s] is ln 2 / Re(lambda) of a real root: negative for a stable one (its time to
    halve, with the sign). ``with_rpm``: JSBSim's longitudinal block with its engine rpm.
    """
    out = {}
    with jax.enable_x64(True):
        ac = _f64(aircraft)
        for v in speeds:
            trim = jf.trim(ac, v, altitude)
            ours = {md.name: _eig_dict(md.eigenvalue) for md in jf.modes(jf.linearize(ac, trim))}
            ref = J.linear_modes(model, v, altitude, with_rpm=with_rpm)
            theirs = {k: _eig_dict(lam) for k, lam in J.classify(ref["longitudinal"], ref["lateral"]).items()}
            rows = {}
            for name in MODE_NAMES:
                a, b = ours.get(name), theirs.get(name)
                row = dict(jaxflight=a, jsbsim=b)
                if a and b:
                    row["frequency_ratio"] = a["natural_frequency"] / b["natural_frequency"]
                    if a["period"] and b["period"]:
                        row["period_ratio"] = a["period"] / b["period"]
                    if a["time_to_double"] and b["time_to_double"]:
                        row["time_to_double_ratio"] = a["time_to_double"] / b["time_to_double"]
                rows[name] = row
            out[f"{v:g}"] = rows
    return out


def validate(aircraft, model: str, label: str = "", log=print, with_rpm: bool = False) -> dict:
    """Trims, manoeuvres and modes of ``aircraft`` against JSBSim's ``model``, logged as tables."""
    t0 = time.perf_counter()
    label = label or f"{aircraft.name} vs {model}"
    rows, summary = trims(aircraft, model)
    log(f"\n{label}: level trim at {ALTITUDE:g} m (jaxflight / JSBSim {model})")
    log(f"{'V [m/s]':>8} {'alpha [deg]':>16} {'throttle':>14} {'elevator':>16}  status")
    for r_ in rows:
        log(f"{r_['airspeed']:8.0f} {r_['alpha_deg']:7.2f} / {r_['jsbsim_alpha_deg']:6.2f} {r_['throttle']:6.3f} / "
            f"{r_['jsbsim_throttle']:5.3f} {r_['elevator']:7.3f} / {r_['jsbsim_elevator']:6.3f}  {r_['status']}")
    man = manoeuvres(aircraft, model)
    log(f"{label}: held-out manoeuvres at {HELD_OUT_SPEED:g} m/s, {HELD_OUT_DURATION:g} s open loop: RMS error")
    for name, m in man.items():
        r_ = m["rms"]
        log(f"  {name:24s} airspeed {r_['airspeed']:.2f} m/s, altitude {r_['altitude']:.2f} m, roll "
            f"{r_['roll']:.2f} deg, pitch {r_['pitch']:.2f} deg")
    md = modes(aircraft, model, with_rpm=with_rpm)
    log(f"{label}: linear modes (natural frequency [rad/s]; spiral: time to double [s]; jaxflight / JSBSim)")
    for v, rows_v in md.items():
        parts = []
        for name, row in rows_v.items():
            if name == "spiral" and row.get("time_to_double_ratio") is not None:
                parts.append(f"spiral {row['jaxflight']['time_to_double']:.0f}/{row['jsbsim']['time_to_double']:.0f} s")
            elif row.get("frequency_ratio") is not None:
                parts.append(f"{name} {row['jaxflight']['natural_frequency']:.3f}/"
                             f"{row['jsbsim']['natural_frequency']:.3f}")
        log(f"  {v} m/s: " + ", ".join(parts))
    result = dict(model=model, trim=rows, trim_summary=summary, manoeuvres=man, modes=md,
                  seconds=time.perf_counter() - t0)
    result["checks"] = checks(result)
    result["score"] = score(result["checks"])
    log(f"{label}: {result['score']['total']} of {result['score']['of']} criteria met "
        f"(trim {result['score']['trim']}, manoeuvres {result['score']['manoeuvres']}, modes "
        f"{result['score']['modes']}); not met: "
        + (", ".join(k for k, ok in result["checks"].items() if not ok) or "none"))
    return result


def checks(result) -> dict:
    """The issue's acceptance criteria, evaluated (not tuned): {criterion: True where met}."""
    ts = result["trim_summary"]
    out = {f"trim_alpha_within_{TRIM_ALPHA_DEG:g}_deg": ts["max_abs_d_alpha_deg"] <= TRIM_ALPHA_DEG,
           f"trim_throttle_within_{TRIM_THROTTLE:g}": ts["max_abs_d_throttle"] <= TRIM_THROTTLE,
           "trim_elevator_sign": all(ts["elevator_sign_agrees"]), "trim_elevator_trend": ts["elevator_trend_agrees"]}
    units = {"airspeed": "m/s", "altitude": "m", "roll": "deg", "pitch": "deg"}
    for name, m in result["manoeuvres"].items():
        for k, lim in RMS_LIMITS.items():
            out[f"{name}: {k} < {lim:g} {units[k]}"] = m["rms"][k] < lim
    for v, rows in result["modes"].items():
        for name in MODE_NAMES:
            row = rows.get(name, {})
            if name == "spiral":
                a, b = row.get("jaxflight"), row.get("jsbsim")
                ok = bool(a and b and a["time_to_double"] and b["time_to_double"]
                          and math.copysign(1, a["time_to_double"]) == math.copysign(1, b["time_to_double"])
                          and abs(row["time_to_double_ratio"] - 1) <= SPIRAL_TIME_REL)
                out[f"{v} m/s spiral: sign and time to double within {SPIRAL_TIME_REL:.0%}"] = ok
                continue
            out[f"{v} m/s {name}: frequency within {FREQUENCY_REL:.0%}"] = (
                "frequency_ratio" in row and abs(row["frequency_ratio"] - 1) <= FREQUENCY_REL)
            if name == "phugoid":
                out[f"{v} m/s phugoid: period within {PHUGOID_PERIOD_REL:.0%}"] = (
                    "period_ratio" in row and abs(row["period_ratio"] - 1) <= PHUGOID_PERIOD_REL)
    return out


def group_of(criterion: str) -> str:
    return "trim" if criterion.startswith("trim_") else "modes" if " m/s " in criterion else "manoeuvres"


def score(chk: dict) -> dict:
    """Criteria met, in all and per group ("trim", "manoeuvres", "modes"), as "met/of" strings and counts."""
    out = {"total": sum(chk.values()), "of": len(chk)}
    for g in ("trim", "manoeuvres", "modes"):
        sel = [ok for k, ok in chk.items() if group_of(k) == g]
        out[g] = f"{sum(sel)}/{len(sel)}"
    return out


def load(aircraft: str):
    p = Path(aircraft)
    return jf.load_aircraft(p if p.suffix == ".toml" else aircraft)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", default="c172", help="shipped aircraft name or TOML file")
    ap.add_argument("--model", default="c172p", help="JSBSim model name")
    ap.add_argument("--with-rpm", action="store_true", help="JSBSim's longitudinal block with its engine rpm")
    ap.add_argument("--out", type=Path, default=None, help="results JSON (default: none)")
    args = ap.parse_args(argv)
    ac = load(args.aircraft)
    out = {"jsbsim_version": J.jsbsim.__version__, "jsbsim_model": args.model, "aircraft": args.aircraft,
           "altitude_m": ALTITUDE, "jax": jax.__version__}
    out.update(validate(ac, args.model, with_rpm=args.with_rpm))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""The Cessna 172 element model (jaxflight/data/c172.toml) against JSBSim's c172x.

    python benchmarks/c172_jsbsim.py               # validate the shipped c172.toml; writes results/c172_jsbsim.json
    python benchmarks/c172_jsbsim.py --refine      # refit from the nominal model, rewrite c172.toml, validate

Needs JSBSim (the ``bench`` extra: ``pip install jsbsim``; its wheel ships c172x and runs offline).

Refinement (``--refine``), on data that the validation does not use:
  1. engine: c172x's thrust at 1000 m on a grid of throttle 0.5-1.0 and airspeed 25-65 m/s (airframe
     frozen, engine and propeller settled; ``jsbsim_c172x.thrust_map``), fitted by weighted least
     squares (weights largest near JSBSim's level-flight throttle at each speed) with jaxflight's
     propeller model: static thrust, effective power (eta fixed at 0.8), throttle and blend exponents;
  2. airframe: ``jaxflight.fit`` (multiple shooting, Levenberg-Marquardt) of C_L and C_D scales,
     incidences and control gains per surface group, on JSBSim records at 1000 m: steady level
     flight at 32, 42 and 58 m/s and, at 45 m/s, an elevator 3-2-1-1, an aileron 3-2-1-1, a rudder
     doublet and a throttle doublet (10 s each), with the sensor noise of ``records.TYPICAL_NOISE``;
     5 s shooting segments; the wing's inboard and outboard panels are separate groups.
Validation (both the nominal model of public data and the refined one):
  * level trim at 30, 35, ..., 60 m/s, 1000 m: angle of attack, throttle, elevator against JSBSim's trim;
  * held-out manoeuvres at 50 m/s, 1000 m, 30 s, open loop from each model's own trim with the same
    control changes: elevator doublet, aileron-rudder doublet, throttle step; RMS errors of airspeed,
    altitude, roll and pitch;
  * linear modes at 35, 50 and 60 m/s: ``jaxflight.linearize`` / ``modes`` against the eigenvalues of
    JSBSim's own linearisation (``FGLinearization``, engine RPM left out).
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

try:
    import jsbsim  # noqa: F401
except ImportError:  # pragma: no cover
    sys.exit("this benchmark needs JSBSim: pip install jsbsim (the bench extra)")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import jaxflight as jf  # noqa: E402
from benchmarks import c172_model  # noqa: E402
from benchmarks import jsbsim_c172x as J  # noqa: E402
from jaxflight.identification import fitting as ft  # noqa: E402
from jaxflight.identification import manoeuvres as mn  # noqa: E402
from jaxflight.identification import records as rc  # noqa: E402

OUT = Path(__file__).parent / "results" / "c172_jsbsim.json"
MODEL_FILE = Path(jf.__file__).parent / "data" / "c172.toml"
ALTITUDE = 1000.0
TRIM_SPEEDS = (30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0)
MODE_SPEEDS = (35.0, 50.0, 60.0)
HELD_OUT_SPEED, HELD_OUT_DURATION = 50.0, 30.0
#: fit groups: inboard and outboard wing apart, so that the fit can place lift spanwise (roll damping)
GROUPS = {"inner wing": ["port flap", "starboard flap"], "outer wing": ["port aileron", "starboard aileron"],
          "elevator": ["port elevator", "starboard elevator"], "fin": ["fin"], "airframe": ["airframe"]}
LIFTING = ("inner wing", "outer wing", "elevator", "fin")
FREE = "cl_scale,cd_scale,incidence,control_gain"
EVERY = 6  # JSBSim steps per record sample: 20 Hz
SEGMENT = 100  # samples per multiple-shooting segment (5 s)
#: the fit's starting lift scales (its C_L scales are relative to these). c172x's lift slope (about
#: 10 / rad: a CLalpha table adds 4.7 / rad to CLwbh's 5.3) is twice a physical wing's while its roll
#: damping (Clp = -0.47) is a physical one's; strip theory can only have both with the extra lift
#: inboard. Started from nominal, the fit found local optima with it outboard (roll mode 2-3x too fast).
START_CL_SCALE = {"inner wing": 4.0, "outer wing": 0.7}


def held_out_inputs():
    """The held-out manoeuvres: {name: {control: f(t)}} (jaxflight signs)."""
    return {
        "elevator doublet": {"elevator": lambda t: float(mn.doublet(t, start=2.0, width=1.0, amplitude=0.08))},
        "aileron-rudder doublet": {
            "aileron": lambda t: float(mn.doublet(t, start=2.0, width=1.0, amplitude=0.15)),
            "rudder": lambda t: float(mn.doublet(t, start=6.0, width=1.0, amplitude=0.15))},
        "throttle step": {"throttle": lambda t: float(mn.step_input(t, start=2.0, amplitude=0.1))},
    }


def training_inputs():
    return {
        "elevator 3211": {"elevator": lambda t: float(mn.three_two_one_one(t, start=1.0, unit=0.4, amplitude=0.08))},
        "aileron 3211": {"aileron": lambda t: float(mn.three_two_one_one(t, start=1.0, unit=0.4, amplitude=0.12))},
        "rudder doublet": {"rudder": lambda t: float(mn.doublet(t, start=1.0, width=0.8, amplitude=0.2))},
        "throttle doublet": {"throttle": lambda t: float(mn.doublet(t, start=1.0, width=2.0, amplitude=0.12))},
    }


# ----------------------------------------------------------------------------------- refinement

def fit_engine(log=print) -> dict:
    """The propeller parameters that best reproduce c172x's thrust map at 1000 m (see the module doc)."""
    from scipy.optimize import least_squares

    throttles = np.array([0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    speeds = np.array([25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0])
    thrust = J.thrust_map(throttles, speeds, ALTITUDE)
    trims = [J.trim_point(v, ALTITUDE) for v in speeds]
    trim_throttle = np.array([t["throttle"] for t in trims])
    d, v = np.meshgrid(throttles, speeds, indexing="ij")
    weight = 0.2 + np.exp(-(((d - trim_throttle[None, :]) / 0.08) ** 2))
    sigma = float(jf.ISA().density(ALTITUDE)) / 1.225
    eta = c172_model.ENGINE["propeller_efficiency"]

    def model(p):
        t_s, eta_p, gamma, n = np.exp(p)
        return sigma * d**gamma * t_s * (1 + (v * t_s / eta_p) ** n) ** (-1 / n)

    hp = 745.69987158227022
    lo = np.log([1000.0, eta * 100 * hp, 1.0, 1.0])  # bounds: keep the parameters physical
    hi = np.log([4000.0, eta * 220 * hp, 4.0, 30.0])  # c172x makes up to about 213 hp (measured)
    res = least_squares(lambda p: ((model(p) - thrust) * weight).ravel(),
                        np.log([2000.0, eta * 160 * hp, 1.8, 4.0]), bounds=(lo, hi))
    t_s, eta_p, gamma, n = np.exp(res.x)
    err = model(res.x) - thrust
    out = {"static_thrust": t_s / J.LBF, "power": eta_p / eta / 745.69987158227022, "throttle_exponent": gamma,
           "propeller_exponent": n}
    log(f"engine fit: T_s {t_s:.0f} N, effective power {out['power']:.0f} hp (eta {eta}), gamma {gamma:.3f}, "
        f"n {n:.2f}; thrust error rms {np.sqrt(np.mean(err ** 2)):.0f} N, near trim "
        f"{np.sqrt(np.average(err ** 2, weights=weight - 0.2)):.0f} N")
    return dict(params=out, map=dict(throttle=throttles.tolist(), airspeed=speeds.tolist(), thrust=thrust.tolist(),
                                     model_error=err.tolist()))


def _record(run, name, seed):
    rng = np.random.default_rng(seed)
    sig = np.array([rc.TYPICAL_NOISE[c] for c in J.CHANNELS])
    y = run["outputs"] + rng.normal(size=run["outputs"].shape) * sig
    rec = rc.FlightRecord(time=run["time"], controls={c: run["controls"][:, i] for i, c in enumerate(rc.CONTROL_CHANNELS)},
                          outputs={c: y[:, i] for i, c in enumerate(J.CHANNELS)},
                          noise={c: float(s) for c, s in zip(J.CHANNELS, sig)}, name=name)
    return rc.validate_record(rec)


def training_records():
    recs = []
    for i, v in enumerate((32.0, 42.0, 58.0)):
        recs.append(_record(J.fly({}, v, ALTITUDE, 10.0, EVERY), f"steady {v:g} m/s", 10 + i))
    for i, (name, inputs) in enumerate(training_inputs().items()):
        recs.append(_record(J.fly(inputs, 45.0, ALTITUDE, 10.0, EVERY), name, 20 + i))
    return recs


def refine(log=print) -> tuple[dict, dict]:
    t0 = time.perf_counter()
    engine = fit_engine(log)
    fitted = {"engine": engine["params"], "cl_scale": dict(START_CL_SCALE)}
    nominal = jf.aircraft_from_dict(_toml_dict(c172_model.c172_toml(fitted)), source="c172 (engine fitted)")
    recs = training_records()
    log(f"JSBSim training records: {time.perf_counter() - t0:.1f} s")
    with jax.enable_x64(True):
        # 5 s shooting segments: long enough that the slow lateral drift of a wrong equilibrium shows
        # incidence prior per group (GROUPS order): 5 deg for the wing panels and the tail, the fin and the
        # airframe pinned at 0 (a fin incidence would make the symmetric model trim with sideslip)
        inc_prior = [math.radians(5.0)] * 3 + [1e-7, 1e-7]
        res = ft.fit(nominal, recs, free=FREE, groups=GROUPS, priors={"cl_scale": 1.0, "incidence": inc_prior},
                     segment_length=SEGMENT, adam_steps=40, finish_steps=40, progress=False,
                     covariance_scale="residual", state_defaults={"altitude": ALTITUDE})
    log(res.summary())
    p = res.params
    fitted["cl_scale"] = {g: START_CL_SCALE.get(g, 1.0) * p[f"cl_scale[{g}]"] for g in LIFTING
                          if f"cl_scale[{g}]" in p}
    fitted["cd_scale"] = {g: p[f"cd_scale[{g}]"] for g in LIFTING + ("airframe",) if f"cd_scale[{g}]" in p}
    fitted["incidence_deg"] = {g: math.degrees(p[f"incidence[{g}]"]) for g in LIFTING if f"incidence[{g}]" in p}
    fitted["control_gain"] = {c: p[f"control_gain[{c}]"] for c in ("aileron", "elevator", "rudder")
                              if f"control_gain[{c}]" in p}
    info = {"engine": engine, "fit": {"free": FREE, "groups": GROUPS, "params": p, "std": res.std,
                                      "chi2_per_dof": res.chi2 / res.dof, "converged": bool(res.converged),
                                      "seconds": res.seconds, "records": [r.name for r in recs]},
            "seconds": time.perf_counter() - t0}
    return fitted, info


def _toml_dict(text):
    import tomllib

    return tomllib.loads(text)


# ----------------------------------------------------------------------------------- validation

def trims(aircraft):
    """jaxflight's and JSBSim's level trims at TRIM_SPEEDS."""
    with jax.enable_x64(True):
        ac = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
        r = jf.trim(ac, np.array(TRIM_SPEEDS), ALTITUDE)
    rows = []
    for i, v in enumerate(TRIM_SPEEDS):
        ref = J.trim_point(v, ALTITUDE)
        rows.append(dict(airspeed=v, status=str(r.describe()[i]),
                         alpha_deg=math.degrees(float(r.alpha[i])), jsbsim_alpha_deg=math.degrees(ref["alpha"]),
                         throttle=float(r.controls.throttle[i]), jsbsim_throttle=ref["throttle"],
                         elevator=float(r.controls.elevator[i]), jsbsim_elevator=ref["elevator"],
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


def _simulate(aircraft, trim, controls, dt_record):
    """jaxflight open loop from its trim: controls (T, 5) held over each record interval, RK4 at dt_record / 5."""
    sub = 5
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


def manoeuvres(aircraft):
    with jax.enable_x64(True):
        ac = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
        trim = jf.trim(ac, HELD_OUT_SPEED, ALTITUDE)
        out = {}
        for name, inputs in held_out_inputs().items():
            run = J.fly(inputs, HELD_OUT_SPEED, ALTITUDE, HELD_OUT_DURATION, EVERY)
            delta = run["controls"] - run["trim"][None, :]
            u_trim = np.array([float(getattr(trim.controls, c)) for c in rc.CONTROL_CHANNELS])
            sim = _simulate(ac, trim, u_trim[None, :] + delta, DT := EVERY * J.DT_SIM)
            ref = dict(airspeed=run["outputs"][:, 0], altitude=run["outputs"][:, 1],
                       roll=np.degrees(run["outputs"][:, 4]), pitch=np.degrees(run["outputs"][:, 5]))
            rms = {k: float(np.sqrt(np.mean((sim[k] - ref[k]) ** 2))) for k in ref}
            peak = {k: float(np.max(np.abs(ref[k] - ref[k][0]))) for k in ref}
            out[name] = dict(rms=rms, jsbsim_peak_excursion=peak, dt=DT,
                             series={k: dict(jaxflight=sim[k][::10].tolist(), jsbsim=ref[k][::10].tolist())
                                     for k in ref})
    return out


def _mode_dict(md):
    return dict(eigenvalue=[md.eigenvalue.real, md.eigenvalue.imag], natural_frequency=md.natural_frequency,
                damping_ratio=md.damping_ratio, period=md.period if math.isfinite(md.period) else None)


def _eig_dict(lam):
    lam = complex(lam)
    wn = abs(lam)
    return dict(eigenvalue=[lam.real, lam.imag], natural_frequency=wn, damping_ratio=-lam.real / wn if wn else 0.0,
                period=2 * math.pi / abs(lam.imag) if abs(lam.imag) > 1e-9 else None)


def modes(aircraft):
    out = {}
    with jax.enable_x64(True):
        ac = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
        for v in MODE_SPEEDS:
            trim = jf.trim(ac, v, ALTITUDE)
            ours = {md.name: _mode_dict(md) for md in jf.modes(jf.linearize(ac, trim))}
            ref = J.linear_modes(v, ALTITUDE)
            theirs = {k: _eig_dict(lam) for k, lam in J.classify(ref["longitudinal"], ref["lateral"]).items()}
            rows = {}
            for name in ("short period", "phugoid", "dutch roll", "roll subsidence", "spiral"):
                a, b = ours.get(name), theirs.get(name)
                row = dict(jaxflight=a, jsbsim=b)
                if a and b:
                    row["frequency_ratio"] = a["natural_frequency"] / b["natural_frequency"]
                    if a["period"] and b["period"]:
                        row["period_ratio"] = a["period"] / b["period"]
                rows[name] = row
            out[f"{v:g}"] = rows
    return out


def validate(aircraft, label, log=print) -> dict:
    t0 = time.perf_counter()
    rows, summary = trims(aircraft)
    log(f"\n{label}: level trim at {ALTITUDE:g} m (jaxflight / JSBSim)")
    log(f"{'V [m/s]':>8} {'alpha [deg]':>16} {'throttle':>14} {'elevator':>16}  status")
    for r_ in rows:
        log(f"{r_['airspeed']:8.0f} {r_['alpha_deg']:7.2f} / {r_['jsbsim_alpha_deg']:6.2f} {r_['throttle']:6.3f} / "
            f"{r_['jsbsim_throttle']:5.3f} {r_['elevator']:7.3f} / {r_['jsbsim_elevator']:6.3f}  {r_['status']}")
    man = manoeuvres(aircraft)
    log(f"{label}: held-out manoeuvres at {HELD_OUT_SPEED:g} m/s, {HELD_OUT_DURATION:g} s open loop: RMS error")
    for name, m in man.items():
        r_ = m["rms"]
        log(f"  {name:24s} airspeed {r_['airspeed']:.2f} m/s, altitude {r_['altitude']:.2f} m, roll "
            f"{r_['roll']:.2f} deg, pitch {r_['pitch']:.2f} deg")
    md = modes(aircraft)
    log(f"{label}: linear modes (natural frequency [rad/s], jaxflight / JSBSim)")
    for v, rows_v in md.items():
        parts = []
        for name, row in rows_v.items():
            if row.get("frequency_ratio") is not None:
                parts.append(f"{name} {row['jaxflight']['natural_frequency']:.3f}/{row['jsbsim']['natural_frequency']:.3f}")
        log(f"  {v} m/s: " + ", ".join(parts))
    return dict(trim=rows, trim_summary=summary, manoeuvres=man, modes=md, seconds=time.perf_counter() - t0)


def checks(result) -> dict:
    """The issue's acceptance criteria, evaluated (not tuned): True where met."""
    ts = result["trim_summary"]
    man = result["manoeuvres"]
    out = {"trim_alpha_within_1_deg": ts["max_abs_d_alpha_deg"] <= 1.0,
           "trim_throttle_within_0.05": ts["max_abs_d_throttle"] <= 0.05,
           "trim_elevator_sign": all(ts["elevator_sign_agrees"]), "trim_elevator_trend": ts["elevator_trend_agrees"]}
    for name, m in man.items():
        r_ = m["rms"]
        out[f"{name}: airspeed < 1 m/s"] = r_["airspeed"] < 1.0
        out[f"{name}: altitude < 5 m"] = r_["altitude"] < 5.0
        out[f"{name}: roll < 2 deg"] = r_["roll"] < 2.0
        out[f"{name}: pitch < 2 deg"] = r_["pitch"] < 2.0
    for v, rows in result["modes"].items():
        for name, row in rows.items():
            if "frequency_ratio" in row:
                out[f"{v} m/s {name}: frequency within 20 %"] = abs(row["frequency_ratio"] - 1) <= 0.2
            if name == "phugoid" and "period_ratio" in row:
                out[f"{v} m/s phugoid: period within 15 %"] = abs(row["period_ratio"] - 1) <= 0.15
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refine", action="store_true", help="refit from the nominal model and rewrite c172.toml")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = {"jsbsim_version": jsbsim.__version__, "jsbsim_model": J.MODEL, "altitude_m": ALTITUDE,
           "jax": jax.__version__}
    if args.refine:
        fitted, info = refine()
        out["refinement"] = info
        out["fitted"] = fitted
        MODEL_FILE.write_text(c172_model.c172_toml(fitted, note=_fit_note(fitted)))
        print(f"wrote {MODEL_FILE}")
    nominal = jf.aircraft_from_dict(_toml_dict(c172_model.c172_toml()), source="c172 nominal (public data)")
    out["nominal"] = validate(nominal, "nominal (public data, before refinement)")
    refined = jf.load_aircraft(MODEL_FILE)
    out["refined"] = validate(refined, "c172.toml (refined against JSBSim)")
    out["checks"] = {"nominal": checks(out["nominal"]), "refined": checks(out["refined"])}
    failed = [k for k, ok in out["checks"]["refined"].items() if not ok]
    print(f"\nrefined model: {len(out['checks']['refined']) - len(failed)} of {len(out['checks']['refined'])} "
          f"criteria met; not met: {', '.join(failed) or 'none'}")
    out["total_seconds"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out} ({out['total_seconds']:.0f} s)")


def _fit_note(fitted) -> str:
    e = fitted["engine"]
    lines = [f"Engine fit to c172x's thrust map: static thrust {e['static_thrust']:.0f} lbf, effective power "
             f"{e['power']:.0f} hp (c172x's engine model makes up to about 210 hp at full throttle as its fixed-pitch",
             "propeller overspeeds; the O-320 is rated 160 hp), throttle exponent "
             f"{e['throttle_exponent']:.2f}, blend exponent {e['propeller_exponent']:.1f}."]
    for kind in ("cl_scale", "cd_scale", "incidence_deg", "control_gain"):
        if fitted.get(kind):
            lines.append(f"{kind}: " + ", ".join(f"{k} {v:.4g}" for k, v in fitted[kind].items()))
    return "\n".join(lines)


if __name__ == "__main__":
    main()

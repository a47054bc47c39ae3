"""The Piper PA-28 element model (jaxflight/data/pa28.toml) against JSBSim's pa28, on the 34 criteria.

    python benchmarks/pa28_jsbsim.py        # writes benchmarks/results/pa28_jsbsim.json

Nothing is fitted: the model is built from public data by ``benchmarks/pa28_model.py`` and scored
here by the criteria of ``benchmarks/jsbsim_validation.py`` (the harness shared with the C172): 4
trim criteria, 12 manoeuvre criteria and 18 mode criteria.

Where the PA-28 differs from the C172's defaults, and why:

* speeds. JSBSim's pa28 (1980 lb, 1000 m) flies level only between 40 and 52 m/s: its trim fails
  below 40 m/s (the 28 deg up stop of its elevator cannot hold the nose up: its moment reference
  point is 14 in behind the CG, a static margin of about 0.4 chord) and above 52 m/s (the propeller,
  left by ``fcs/advance-cmd-norm`` = 0 at its 27 deg coarse stop, holds the engine near 1700 rpm and
  115 hp). Trims are compared at 40, 42, ..., 52 m/s (7 speeds, as the C172's 30-60), modes at 40,
  46 and 52 m/s (the envelope's ends and middle), the held-out manoeuvres at 46 m/s.
* the stabilator. JSBSim's pa28 maps its elevator command to +23 deg (trailing edge down) / -28 deg;
  the harness reads those scales (``jsbsim_reference.surface_scales``) and gives the elevator in
  units of them. The PA-28 file's stabilator rotates 28 deg per unit, linearly (an incidence change
  is linear in the control), so the manoeuvres' elevator positions are converted: degrees =
  23 u (u > 0) or 28 u (u < 0), then / 28. Trim criteria use the elevator's sign and trend, which
  the conversion keeps.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import jaxflight as jf  # noqa: E402
from benchmarks import jsbsim_reference as J  # noqa: E402
from benchmarks import jsbsim_validation as V  # noqa: E402
from benchmarks import pa28_model  # noqa: E402
from jaxflight.identification import records as rc  # noqa: E402

MODEL = "pa28"
OUT = Path(__file__).parent / "results" / "pa28_jsbsim.json"
ALTITUDE = V.ALTITUDE
TRIM_SPEEDS = (40.0, 42.0, 44.0, 46.0, 48.0, 50.0, 52.0)
MODE_SPEEDS = (40.0, 46.0, 52.0)
MANOEUVRE_SPEED = 46.0
ELEVATOR = rc.CONTROL_CHANNELS.index("elevator")


def stabilator_units(u):
    """JSBSim's elevator in the harness's units (+1 = 23 deg down, -1 = 28 deg up) -> the file's
    stabilator units (28 deg per unit both ways)."""
    u = np.asarray(u, dtype=float)
    scale = J.surface_scales(MODEL)["elevator"]
    deg = np.where(u > 0.0, u * scale[0], u * scale[1])
    return deg / pa28_model.STABILATOR_DEG_PER_UNIT


def manoeuvres(aircraft, speed=MANOEUVRE_SPEED, duration=V.HELD_OUT_DURATION, altitude=ALTITUDE):
    """``jsbsim_validation.manoeuvres`` with the elevator converted to stabilator units."""
    out = {}
    with jax.enable_x64(True):
        ac = V._f64(aircraft)
        trim = jf.trim(ac, speed, altitude)
        u_trim = np.array([float(getattr(trim.controls, c)) for c in rc.CONTROL_CHANNELS])
        for name, inputs in V.held_out_inputs().items():
            run = J.fly(MODEL, inputs, speed, altitude, duration, V.EVERY)
            controls, trim_u = run["controls"].copy(), run["trim"].copy()
            controls[:, ELEVATOR] = stabilator_units(controls[:, ELEVATOR])
            trim_u[ELEVATOR] = stabilator_units(trim_u[ELEVATOR])
            delta = controls - trim_u[None, :]
            dt = V.EVERY * J.DT_SIM
            sim = V.simulate(ac, trim, u_trim[None, :] + delta, dt)
            out[name] = V.manoeuvre_errors(sim, run["outputs"], dt)
    return out


def has_rpm_state(aircraft) -> bool:
    """Whether the aircraft carries an engine-rpm state (the table propeller), so that JSBSim's
    longitudinal block is compared with its rpm."""
    return bool(getattr(aircraft, "has_rpm", False))


def validate(aircraft, log=print) -> dict:
    t0 = time.perf_counter()
    label = f"{aircraft.name} vs JSBSim {MODEL}"
    rows, summary = V.trims(aircraft, MODEL, TRIM_SPEEDS, ALTITUDE)
    log(f"\n{label}: level trim at {ALTITUDE:g} m (jaxflight / JSBSim; elevator in deg, + trailing edge down)")
    log(f"{'V [m/s]':>8} {'alpha [deg]':>16} {'throttle':>14} {'elevator [deg]':>18}  status")
    for r_ in rows:
        r_["elevator_deg"] = r_["elevator"] * pa28_model.STABILATOR_DEG_PER_UNIT
        r_["jsbsim_elevator_deg"] = float(stabilator_units(r_["jsbsim_elevator"])) * pa28_model.STABILATOR_DEG_PER_UNIT
        log(f"{r_['airspeed']:8.0f} {r_['alpha_deg']:7.2f} / {r_['jsbsim_alpha_deg']:6.2f} {r_['throttle']:6.3f} / "
            f"{r_['jsbsim_throttle']:5.3f} {r_['elevator_deg']:8.2f} / {r_['jsbsim_elevator_deg']:7.2f}  "
            f"{r_['status']}")
    man = manoeuvres(aircraft)
    log(f"{label}: held-out manoeuvres at {MANOEUVRE_SPEED:g} m/s, {V.HELD_OUT_DURATION:g} s open loop: RMS error")
    for name, m in man.items():
        r_ = m["rms"]
        log(f"  {name:24s} airspeed {r_['airspeed']:.2f} m/s, altitude {r_['altitude']:.2f} m, roll "
            f"{r_['roll']:.2f} deg, pitch {r_['pitch']:.2f} deg")
    with_rpm = has_rpm_state(aircraft)
    md = V.modes(aircraft, MODEL, MODE_SPEEDS, ALTITUDE, with_rpm=with_rpm)
    log(f"{label}: linear modes (natural frequency [rad/s]; spiral: time to double [s]; jaxflight / JSBSim)")
    for v, rows_v in md.items():
        parts = []
        for name, row in rows_v.items():
            a, b = row.get("jaxflight"), row.get("jsbsim")
            if name == "spiral" and a and b:
                parts.append(f"spiral {a['time_to_double']:.0f}/{b['time_to_double']:.0f} s")
            elif row.get("frequency_ratio") is not None:
                parts.append(f"{name} {a['natural_frequency']:.3f}/{b['natural_frequency']:.3f}")
        log(f"  {v} m/s: " + ", ".join(parts))
    result = dict(model=MODEL, trim_speeds=TRIM_SPEEDS, mode_speeds=MODE_SPEEDS, manoeuvre_speed=MANOEUVRE_SPEED,
                  modes_with_rpm=with_rpm, trim=rows, trim_summary=summary, manoeuvres=man, modes=md)
    result["checks"] = V.checks(result)
    result["score"] = V.score(result["checks"])
    result["seconds"] = time.perf_counter() - t0
    s = result["score"]
    log(f"{label}: {s['total']} of {s['of']} criteria met (trim {s['trim']}, manoeuvres {s['manoeuvres']}, "
        f"modes {s['modes']}); not met: " + (", ".join(k for k, ok in result["checks"].items() if not ok) or "none"))
    return result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", default="pa28", help="shipped aircraft name or TOML file")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    ac = V.load(args.aircraft)
    out = {"jsbsim_version": J.jsbsim.__version__, "jsbsim_model": MODEL, "aircraft": args.aircraft,
           "altitude_m": ALTITUDE, "jax": jax.__version__, "fitted_parameters": 0,
           "jsbsim_mass_properties": J.mass_properties(MODEL)}
    out.update(validate(ac))
    out["total_seconds"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out} ({out['total_seconds']:.0f} s)")


if __name__ == "__main__":
    main()

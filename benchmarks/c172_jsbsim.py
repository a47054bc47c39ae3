"""The Cessna 172 element model (jaxflight/data/c172.toml) against JSBSim's c172p, and c172x second.

    python benchmarks/c172_jsbsim.py            # validate the shipped c172.toml against c172p and c172x
    python benchmarks/c172_jsbsim.py --refine   # refit from the nominal model, rewrite c172.toml, validate

Writes ``results/c172_jsbsim.json`` (against c172p: the nominal model of public data and the
shipped, refined one) and ``results/c172x_jsbsim.json`` (the shipped model against c172x, the
second comparison). Needs JSBSim (``pip install jsbsim``, in the ``test`` and ``bench`` extras).

Why c172p: it is the same aircraft on both sides. c172x sums two lift-slope terms (``CLwbh`` and a
``CLalpha`` table, about 10 / rad in all, twice a wing's, while its roll damping is a wing's) and
carries an 80 lb point mass 144 in out on its right wing (CG 4.2 in right); c172p has ``CLwbh``
alone (about 5.3 / rad) and point masses only for its occupants. ``benchmarks/c172_model.py``
builds c172p's mass, CG and inertia as loaded. c172x stays a documented second comparison: the
model is not fitted to it.

Refinement (``--refine``), on records that the validation does not use (``jaxflight.fit``,
multiple shooting, Levenberg-Marquardt): the longitudinal model only, the wing's and the tail's
incidences, the tail's C_L scale, the airframe's C_D scale and the elevator's gain, every one
inside the physical bounds of ``c172_model.FIT_BOUNDS`` (enforced by the fit's box constraints:
C_L scale [0.8, 1.25], C_D scale [0.5, 2], incidences +-2 deg, elevator gain [0.7, 1.3]); the
tables are written with their C_L clipped to the section's source data (``c172_model``). The
wing's lift slope (the lifting line's) and the lateral-directional model (lifting line, DATCOM)
are not fitted. JSBSim
c172p records at 1000 m: steady level flight at 32, 42 and 58 m/s and, at 45 m/s, an elevator
3-2-1-1 and a throttle doublet (10 s each), with the sensor noise of ``records.TYPICAL_NOISE``;
5 s shooting segments.

Validation: the 34 criteria of ``benchmarks/jsbsim_validation.py`` (trims 30-60 m/s, three held-out
30 s manoeuvres at 50 m/s, modes at 35, 50, 60 m/s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import jax
import numpy as np

try:
    import jsbsim  # noqa: F401
except ImportError:  # pragma: no cover
    sys.exit("this benchmark needs JSBSim: pip install jsbsim")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import jaxflight as jf  # noqa: E402
from benchmarks import c172_model  # noqa: E402
from benchmarks import jsbsim_reference as J  # noqa: E402
from benchmarks import jsbsim_validation as V  # noqa: E402
from jaxflight.identification import fitting as ft  # noqa: E402
from jaxflight.identification import manoeuvres as mn  # noqa: E402

MODEL, SECOND = "c172p", "c172x"
OUT = Path(__file__).parent / "results" / "c172_jsbsim.json"
OUT_SECOND = Path(__file__).parent / "results" / "c172x_jsbsim.json"
MODEL_FILE = Path(jf.__file__).parent / "data" / "c172.toml"
ALTITUDE = V.ALTITUDE
GROUPS = c172_model.FIT_GROUPS
FREE = c172_model.FIT_FREE
EVERY = 6  # JSBSim steps per record sample: 20 Hz
SEGMENT = 100  # samples per multiple-shooting segment (5 s)


def training_inputs():
    return {
        "elevator 3211": {"elevator": lambda t: float(mn.three_two_one_one(t, start=1.0, unit=0.4, amplitude=0.08))},
        "throttle doublet": {"throttle": lambda t: float(mn.doublet(t, start=1.0, width=2.0, amplitude=0.12))},
    }


def training_records(model: str = MODEL):
    recs = []
    for i, v in enumerate((32.0, 42.0, 58.0)):
        recs.append(J.record(model, {}, v, ALTITUDE, 10.0, name=f"steady {v:g} m/s", seed=10 + i, every=EVERY))
    for i, (name, inputs) in enumerate(training_inputs().items()):
        recs.append(J.record(model, inputs, 45.0, ALTITUDE, 10.0, name=name, seed=20 + i, every=EVERY))
    return recs


def fit_engine(model: str = MODEL, log=print) -> dict:
    """The simple propeller's parameters that best reproduce ``model``'s thrust map at 1000 m.

    Weighted least squares (weights largest near JSBSim's level-flight throttle at each speed) of
    jaxflight's ``propeller_thrust`` (static thrust, effective power at eta 0.8, throttle and blend
    exponents, each within the bounds below) to the thrust at throttle 0.5-1.0, 30-60 m/s with the
    airframe frozen and the engine settled (``jsbsim_reference.thrust_map``).
    """
    from scipy.optimize import least_squares

    throttles = np.array([0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    speeds = np.array([30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0])  # c172p trims in 30-60 m/s (not at 25 or 65)
    thrust = J.thrust_map(model, throttles, speeds, ALTITUDE)
    trim_throttle = np.array([t["throttle"] for t in J.trims(model, speeds, ALTITUDE)])
    d, v = np.meshgrid(throttles, speeds, indexing="ij")
    weight = 0.2 + np.exp(-(((d - trim_throttle[None, :]) / 0.08) ** 2))
    sigma = float(jf.ISA().density(ALTITUDE)) / 1.225
    eta = c172_model.ENGINE["propeller_efficiency"]
    hp = 745.69987158227022

    def thrust_model(p):
        t_s, eta_p, gamma, n = np.exp(p)
        return sigma * d**gamma * t_s * (1 + (v * t_s / eta_p) ** n) ** (-1 / n)

    lo = np.log([1000.0, eta * 100 * hp, 1.0, 1.0])  # bounds: static thrust 1-4 kN, 100-220 hp,
    hi = np.log([4000.0, eta * 220 * hp, 4.0, 30.0])  # throttle exponent 1-4, blend exponent 1-30
    res = least_squares(lambda p: ((thrust_model(p) - thrust) * weight).ravel(),
                        np.log([2000.0, eta * 160 * hp, 1.8, 4.0]), bounds=(lo, hi))
    t_s, eta_p, gamma, n = np.exp(res.x)
    err = thrust_model(res.x) - thrust
    out = {"static_thrust": float(t_s / J.LBF), "power": float(eta_p / eta / hp), "throttle_exponent": float(gamma),
           "propeller_exponent": float(n)}
    log(f"engine fit to {model}: T_s {t_s:.0f} N, effective power {out['power']:.0f} hp (eta {eta}), gamma "
        f"{gamma:.3f}, n {n:.2f}; thrust error rms {np.sqrt(np.mean(err ** 2)):.0f} N, near trim "
        f"{np.sqrt(np.average(err ** 2, weights=weight - 0.2)):.0f} N")
    return dict(params=out, map=dict(throttle=throttles.tolist(), airspeed=speeds.tolist(), thrust=thrust.tolist(),
                                     model_error=err.tolist()))


def refine(log=print, adam_steps: int = 30, finish_steps: int = 30) -> tuple[dict, dict]:
    """Fit the bounded parameters of ``c172_model.FIT_BOUNDS`` to c172p records; (fitted, info)."""
    t0 = time.perf_counter()
    engine = {"params": {}} if c172_model.TABLE_PROPELLER else fit_engine(log=log)
    nominal = jf.aircraft_from_dict(tomllib.loads(c172_model.c172_toml({"engine": engine["params"]})),
                                    source="c172 nominal")
    recs = training_records()
    log(f"JSBSim training records: {time.perf_counter() - t0:.1f} s")
    with jax.enable_x64(True):
        res = ft.fit(nominal, recs, free=FREE, groups=GROUPS, priors=c172_model.FIT_PRIORS,
                     bounds=c172_model.FIT_BOUNDS, segment_length=SEGMENT, adam_steps=adam_steps,
                     finish_steps=finish_steps, progress=False, covariance_scale="residual",
                     state_defaults={"altitude": ALTITUDE})
    log(res.summary())
    fitted = dict(c172_model.fitted_from_params(res.params), engine=engine["params"])
    bounds = {k: list(v) for k, v in c172_model.FIT_BOUNDS.items()}
    info = {"engine": engine, "fit": {"free": FREE, "groups": GROUPS, "bounds": bounds,
                    "params": res.params, "std": res.std, "chi2_per_dof": res.chi2 / res.dof,
                    "converged": bool(res.converged), "seconds": res.seconds, "records": [r.name for r in recs]},
            "seconds": time.perf_counter() - t0}
    return fitted, info


def _fit_note(fitted) -> str:
    lines = []
    for kind in ("cl_scale", "cd_scale", "incidence_deg", "control_gain"):
        if fitted.get(kind):
            lines.append(f"{kind}: " + ", ".join(f"{k} {v:.4g}" for k, v in fitted[kind].items()))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refine", action="store_true", help="refit from the nominal model and rewrite c172.toml")
    ap.add_argument("--adam-steps", type=int, default=30)
    ap.add_argument("--finish-steps", type=int, default=30)
    ap.add_argument("--no-nominal", action="store_true", help="skip validating the nominal model")
    ap.add_argument("--no-second", action="store_true", help="skip the c172x comparison")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--out-second", type=Path, default=OUT_SECOND)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    head = {"jsbsim_version": jsbsim.__version__, "altitude_m": ALTITUDE, "jax": jax.__version__}
    out = dict(head, jsbsim_model=MODEL, reference_mass_properties=J.mass_properties(MODEL))
    if args.refine:
        fitted, info = refine(adam_steps=args.adam_steps, finish_steps=args.finish_steps)
        out["refinement"] = info
        out["fitted"] = fitted
        MODEL_FILE.write_text(c172_model.c172_toml(fitted, note=_fit_note(fitted)))
        print(f"wrote {MODEL_FILE}")
    refined = jf.load_aircraft(MODEL_FILE)
    out["bounds_respected"] = c172_model.check_bounds(MODEL_FILE.read_text())
    if not args.no_nominal:
        nominal = jf.aircraft_from_dict(tomllib.loads(c172_model.c172_toml()), source="c172 nominal (public data)")
        out["nominal"] = V.validate(nominal, MODEL, f"nominal (public data) vs {MODEL}")
    out["refined"] = V.validate(refined, MODEL, f"c172.toml vs {MODEL}")
    out["checks"] = {k: out[k]["checks"] for k in ("nominal", "refined") if k in out}
    out["score"] = {k: out[k]["score"] for k in ("nominal", "refined") if k in out}
    out["total_seconds"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out} ({out['total_seconds']:.0f} s)")
    if not args.no_second:
        second = dict(head, jsbsim_model=SECOND, reference_mass_properties=J.mass_properties(SECOND),
                      note="second comparison: c172.toml is built and fitted against c172p; c172x differs "
                           "(mass 2480 lb, CG 4.2 in right, lift slope about 10 / rad)")
        second["refined"] = V.validate(refined, SECOND, f"c172.toml vs {SECOND}")
        second["checks"] = {"refined": second["refined"]["checks"]}
        second["score"] = {"refined": second["refined"]["score"]}
        args.out_second.write_text(json.dumps(second, indent=1))
        print(f"wrote {args.out_second}")


if __name__ == "__main__":
    main()

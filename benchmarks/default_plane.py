"""The default plane (``jf.bourg()``) against the issue's targets, and beside the book's model.

    python benchmarks/default_plane.py [--n 256]     # writes benchmarks/results/default_plane.json

* level trim from 35 to 75 m/s at 1000 m (alpha, throttle, elevator, thrust, lift-to-drag ratio);
* specific energy added in 20 s by a 3 m/s, 1 Hz wind (vertical, horizontal) and in calm air,
  trimmed at 55 m/s with fixed controls (RK4, dt = 0.01 s), for the default plane, the same plane
  with its aspect ratios removed (section coefficients) and the pre-issue-13 default
  (``bourg_seed.toml`` with the flow-plane angle and the continuous fin, i.e. git 8689a49's
  ``bourg.toml``);
* the default Monte Carlo scenario (``jaxflight/data/default_scenario.toml``, moderate Dryden
  turbulence, wind, a 1-cosine gust), with the autopilot's trim feed-forward and the initial
  pitch from ``jaxflight.trim`` (``jaxflight montecarlo --aircraft bourg`` does the same): the
  fleet-mean airspeed over the 60 s against the 55 m/s target.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import jaxflight as jf  # noqa: E402

OUT = Path(__file__).parent / "results" / "default_plane.json"
G = 9.80665


def old_default():
    """The default plane before issue 13: the seed's tables with the continuous fin, no drag, 3000 lbf."""
    seed = jf.bourg("seed")
    default = jf.bourg()
    sections = default.tables.replace(aspect_ratio=0.0 * default.tables.aspect_ratio)
    # the old bourg.toml: the default's tables (flat-plate post-stall, fin C_L(0) = 0) as sections, the fuselage
    # without aerodynamic force, the constant-thrust engine, the chord-plane angle of attack
    cd = sections.cd.at[7].set(0.0)
    return default.replace(tables=sections.replace(cd=cd), max_thrust=seed.max_thrust, power=0.0 * seed.power,
                           static_thrust=0.0 * seed.static_thrust, name="bourg (before issue 13)")


def trims():
    speeds = np.arange(35.0, 76.0, 5.0)
    with jax.enable_x64(True):
        ac = jf.bourg()
        r = jf.trim(ac, speeds, 1000.0)
    rows = []
    for i, v in enumerate(speeds):
        rows.append(dict(airspeed=float(v), status=str(r.describe()[i]), alpha_deg=float(np.degrees(r.alpha[i])),
                         throttle=float(r.controls.throttle[i]), elevator=float(r.controls.elevator[i]),
                         thrust_N=float(r.thrust[i]), lift_to_drag=float(ac.mass) * G / float(r.thrust[i])))
    return rows


def energy():
    out = {}
    default = jf.bourg()
    cases = {"default": default,
             "default, section coefficients": default.replace(
                 tables=default.tables.replace(aspect_ratio=0.0 * default.tables.aspect_ratio)),
             "before issue 13": old_default()}
    winds = {"calm": (0.0, 0.0), "vertical 3 m/s 1 Hz": (0.0, 3.0), "horizontal 3 m/s 1 Hz": (3.0, 0.0)}
    with jax.enable_x64(True):
        for name, ac in cases.items():
            ac = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), ac)
            r = jf.trim(ac, 55.0, 1000.0)
            row = {"trim_throttle": float(r.controls.throttle)}
            for wname, (wx, wz) in winds.items():
                wind = lambda t, s, wx=wx, wz=wz: jnp.stack([wx * jnp.sin(2 * jnp.pi * t), 0.0 * t,  # noqa: E731
                                                             wz * jnp.sin(2 * jnp.pi * t)])
                final, _ = jf.rollout(ac, r.state, r.controls, 0.01, 2000, integrator="rk4", wind=wind,
                                      record_every=2000)
                e = lambda s: 0.5 * jnp.sum(s.velocity ** 2) + G * s.position[2]  # noqa: E731
                row[wname] = float(e(final) - e(r.state))
            out[name] = row
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=256)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = {"aircraft": "jf.bourg() (finite wings, fuselage drag, 180 hp propeller)", "jax": jax.__version__}
    out["trim_1000m"] = trims()
    for row in out["trim_1000m"]:
        print(f"{row['airspeed']:5.0f} m/s  alpha {row['alpha_deg']:6.2f} deg  throttle {row['throttle']:.3f}  "
              f"elevator {row['elevator']:+.3f}  thrust {row['thrust_N']:6.0f} N  L/D {row['lift_to_drag']:5.1f}  "
              f"{row['status']}")
    out["gust_energy_J_per_kg_20s"] = energy()
    for name, row in out["gust_energy_J_per_kg_20s"].items():
        print(name, {k: round(v, 3) for k, v in row.items()})
    mc = _montecarlo_summary(args.n)
    out["montecarlo_default_scenario"] = mc
    print(f"Monte Carlo (n = {args.n}): fleet-mean airspeed {mc['mean_airspeed_min']:.2f} .. "
          f"{mc['mean_airspeed_max']:.2f} m/s over 60 s (target 55), time average {mc['mean_airspeed_avg']:.2f}; "
          f"mean throttle {mc['mean_throttle_avg']:.3f}")
    out["total_seconds"] = time.perf_counter() - t0
    OUT.write_text(json.dumps(out, indent=1))
    print(f"wrote {OUT}")


def _montecarlo_summary(n: int) -> dict:
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "jaxflight.cli", "montecarlo", "--aircraft", "bourg", "--n", str(n), "--out", tmp,
               "--no-plots", "--quiet"]
        env = dict(__import__("os").environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode:
            raise RuntimeError(proc.stdout + proc.stderr)
        d = np.load(Path(tmp) / "results.npz")
        names = list(d["outputs"])
        speed = d["record_mean"][:, names.index("airspeed")]
        thr = d["record_mean"][:, names.index("throttle")]
        return dict(command=" ".join(["jaxflight"] + cmd[3:5] + cmd[5:9]), n=n, times=d["times"].tolist(),
                    mean_airspeed=speed.tolist(), mean_airspeed_min=float(speed.min()),
                    mean_airspeed_max=float(speed.max()), mean_airspeed_avg=float(speed.mean()),
                    mean_throttle_avg=float(thr.mean()), stdout_tail=proc.stdout[-2500:])


if __name__ == "__main__":
    main()

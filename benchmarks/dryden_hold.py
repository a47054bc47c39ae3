"""The Dryden coefficient hold (``environment.turbulence.coefficient_rate``) against every step.

    python benchmarks/dryden_hold.py                       # 1024 lanes, 60 s, rates 10 and 1 Hz
    python benchmarks/dryden_hold.py --n 256 --rates 10

Two measurements, float32, explicit Euler, dt = 0.01 s:

* the turbulence alone: ``WindField`` (moderate, the default scenario's severity) along a climb
  from 100 m to 700 m at 55 m/s and a 0.5 m/s^2 airspeed ramp (the low-altitude model, where
  the scale lengths change fastest with height: L_w = h), n lanes, every step and with the
  coefficients held; the RMS of each component and the RMS of the difference of the two series
  (the same noise: the counter hash of each lane and step);
* the Monte Carlo outcome: ``jaxflight.montecarlo.run`` of the default scenario (n lanes, 60 s)
  every step and held: the final statistics of every output (mean, std, 5 / 95 % quantiles,
  their differences in units of the every-step std), the event counts and the per-lane RMS
  difference of the final outputs.

Writes benchmarks/results/dryden_hold.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def turbulence_series(n: int, steps: int, every: int, dt: float = 0.01):
    """(steps, 3, n) body-axes turbulence [m/s] of n lanes flying the climb, coefficients every ``every`` steps."""
    import jax
    import jax.numpy as jnp

    from jaxflight.core.dynamics import Flat
    from jaxflight.environment.wind import WindField

    lanes = jnp.arange(n, dtype=jnp.int32)

    def one(lane):
        key = jax.random.fold_in(jax.random.PRNGKey(7), lane)
        field = WindField(turbulence_key=jax.random.key_data(key), turbulence_start=jax.random.normal(key, (5,)),
                          severity="moderate", coefficient_every=every)

        def flat(k):
            t = k * dt
            speed = 55.0 + 0.5 * t
            return Flat(position=(0.0 * t, 0.0 * t, 100.0 + 10.0 * t), velocity=(speed, 0.0 * t, 10.0 + 0.0 * t),
                        quaternion=(1.0 + 0.0 * t, 0.0 * t, 0.0 * t, 0.0 * t), omega=(0.0 * t, 0.0 * t, 0.0 * t))

        def body(estate, k):
            y = flat(k.astype(jnp.float32))
            wind, estate = field.step(estate, k, k * dt, y, dt)
            return estate, jnp.stack(wind)

        return jax.lax.scan(body, field.init(flat(0.0)), jnp.arange(steps, dtype=jnp.int32))[1]

    return jax.jit(jax.vmap(one, out_axes=2))(lanes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rates", default="10,1", help="coefficient rates [Hz] to compare with every step")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "dryden_hold.json"))
    args = ap.parse_args(argv)
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=2)
    import numpy as np

    from benchmarks import timing
    from jaxflight import montecarlo as mc

    rates = [float(r) for r in args.rates.split(",") if r]
    dt = 0.01
    steps = round(args.duration / dt)
    out = {"benchmark": "dryden_hold", "command": "python benchmarks/dryden_hold.py " + " ".join(
        sys.argv[1:] if argv is None else argv), "n": args.n, "duration_s": args.duration,
        "machine": timing.machine_info(), "load_average": timing.load_average(), "turbulence": {}, "montecarlo": {}}

    ref = np.asarray(turbulence_series(args.n, steps, 1))
    out["turbulence"]["every step"] = {"rms": np.sqrt(np.mean(ref ** 2, axis=(0, 2))).tolist()}
    print(f"turbulence along the climb, every step: RMS u, v, w = {np.sqrt(np.mean(ref ** 2, axis=(0, 2)))} m/s")
    for rate in rates:
        every = round(1.0 / (rate * dt))
        held = np.asarray(turbulence_series(args.n, steps, every))
        rms = np.sqrt(np.mean(held ** 2, axis=(0, 2)))
        diff = np.sqrt(np.mean((held - ref) ** 2, axis=(0, 2)))
        out["turbulence"][f"{rate:g} Hz"] = {"every": every, "rms": rms.tolist(), "rms_difference": diff.tolist(),
                                             "rms_relative_change": (rms / out_rms - 1).tolist()
                                             if (out_rms := np.asarray(out["turbulence"]["every step"]["rms"])) is not None
                                             else None}
        print(f"  {rate:g} Hz (every {every} steps): RMS {rms} m/s ({100 * (rms / out_rms - 1)} %), "
              f"RMS of the difference {diff} m/s")

    base = mc.default_scenario()
    base = base.replace(simulation=dataclasses.replace(base.simulation, duration=args.duration))
    runs = {}
    for rate in [None, *rates]:
        turb = dataclasses.replace(base.environment.turbulence, coefficient_rate=rate)
        scn = base.replace(environment=dataclasses.replace(base.environment, turbulence=turb))
        t0 = time.perf_counter()
        runs[rate] = mc.run(scn, args.n, 0, keep_final=True)
        print(f"montecarlo coefficient_rate = {rate}: {time.perf_counter() - t0:.1f} s "
              f"({runs[rate].timing['aircraft_steps_per_s'] / 1e6:.2f} M aircraft-steps/s)")
    r0 = runs[None]
    for rate in rates:
        r = runs[rate]
        std = np.asarray(r0.final["std"])
        rows = {}
        for i, name in enumerate(r0.outputs):
            lane_rms = float(np.sqrt(np.nanmean((r.finals["obs"][:, i] - r0.finals["obs"][:, i]) ** 2)))
            rows[name] = {"mean": [float(r0.final["mean"][i]), float(r.final["mean"][i])],
                          "std": [float(std[i]), float(r.final["std"][i])],
                          "mean_shift_in_std": float((r.final["mean"][i] - r0.final["mean"][i]) / std[i]),
                          "std_change_relative": float(r.final["std"][i] / std[i] - 1),
                          "quantile_shift_in_std": ((np.asarray(r.final["quantiles"][i]) - np.asarray(
                              r0.final["quantiles"][i])) / std[i]).tolist(),
                          "lane_rms_difference": lane_rms, "lane_rms_in_std": lane_rms / float(std[i])}
        out["montecarlo"][f"{rate:g} Hz"] = {"outputs": rows, "event_counts": [r0.event_counts.tolist(),
                                                                                r.event_counts.tolist()],
                                             "quantile_levels": list(r0.quantile_levels)}
        print(f"  {rate:g} Hz: output, mean shift / std, std change, max |quantile shift| / std, lane RMS / std")
        for name, row in rows.items():
            print(f"    {name:16s} {row['mean_shift_in_std']:+.4f} {100 * row['std_change_relative']:+.2f} % "
                  f"{max(abs(x) for x in row['quantile_shift_in_std']):.4f} {row['lane_rms_in_std']:.4f}")
        print(f"    events every step {r0.event_counts.tolist()}, held {r.event_counts.tolist()}")
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

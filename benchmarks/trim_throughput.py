"""Trim throughput: flight-envelope points trimmed per second, batched, float64.

    python benchmarks/trim_throughput.py            # 10,000 points, both solvers
    python benchmarks/trim_throughput.py --quick    # 1,000 points, broyden only

The grid is 100 airspeeds (38-60 m/s) x 20 altitudes (0-3000 m) x 5 flight-path
angles (0-2 deg) of the default plane (its 180 hp propeller climbs 2 deg up to about 62 m/s
at 3000 m; the seed's 3000 lbf plane had a grid to 100 m/s and 4 deg): all trimmable, so every
point must come back converged (max |residual| < 1e-10). Compilation is timed apart from
running (the first call); the run time is the median of ``--repeats`` calls
of ``jaxflight.trim`` on the whole batch, including the host-side
preparation and the transfer of the results. The machine's load average is
recorded with the numbers: other processes on a shared machine slow it down.

Writes benchmarks/results/trim_throughput.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # a benchmark process of its own: float64 throughout

import jax.numpy as jnp
import numpy as np

import jaxflight as jf


def grid(n_speed: int, n_alt: int, n_gamma: int):
    v, h, g = np.meshgrid(np.linspace(38.0, 60.0, n_speed), np.linspace(0.0, 3000.0, n_alt),
                          np.radians(np.linspace(0.0, 2.0, n_gamma)), indexing="ij")
    return jnp.asarray(v.ravel()), jnp.asarray(h.ravel()), jnp.asarray(g.ravel())


def run(method: str, speeds, altitudes, gammas, repeats: int) -> dict:
    aircraft = jf.bourg()
    t0 = time.perf_counter()
    res = jf.trim(aircraft, speeds, altitudes, gammas, method=method)
    jax.block_until_ready(res.residual)
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = jf.trim(aircraft, speeds, altitudes, gammas, method=method)
        jax.block_until_ready(res.residual)
        times.append(time.perf_counter() - t0)
    n = int(speeds.shape[0])
    status = np.asarray(res.status)
    it = np.asarray(res.iterations)
    median = statistics.median(times)
    return {
        "method": method,
        "points": n,
        "compile_and_first_run_s": round(first, 3),
        "run_s_median": round(median, 4),
        "run_s_all": [round(t, 4) for t in times],
        "points_per_second": round(n / median, 1),
        "converged": int(np.sum(status == jf.TRIM_CONVERGED)),
        "max_residual": float(np.max(np.asarray(res.residual))),
        "iterations_mean": round(float(it.mean()), 2),
        "iterations_max": int(it.max()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1,000 points, broyden only")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "trim_throughput.json"))
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    sizes = [(10, 10, 10)] if args.quick else [(10, 10, 10), (100, 20, 5)]
    methods = ["broyden"] if args.quick else ["broyden", "newton"]
    load_before = os.getloadavg()
    results = []
    for size in sizes:
        v, h, g = grid(*size)
        for method in methods:
            if method == "newton" and v.shape[0] < 10000 and not args.quick:
                continue  # the exact-Jacobian solver at the headline size only
            r = run(method, v, h, g, args.repeats)
            results.append(r)
            print(f"{method:8s} {r['points']:6d} points: {r['run_s_median']:.3f} s "
                  f"({r['points_per_second']:,.0f} points/s), compile+first {r['compile_and_first_run_s']:.1f} s, "
                  f"{r['converged']} converged, max residual {r['max_residual']:.1e}, "
                  f"iterations mean {r['iterations_mean']} max {r['iterations_max']}", flush=True)
    out = {
        "benchmark": "trim_throughput",
        "command": "python benchmarks/trim_throughput.py" + (" --quick" if args.quick else ""),
        "dtype": "float64",
        "target": "10,000 points converged in under 2 s after compile",
        "jax": jax.__version__,
        "device": str(jax.devices()[0]),
        "device_count": jax.device_count(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "results": results,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

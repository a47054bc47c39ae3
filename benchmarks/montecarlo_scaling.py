"""Monte Carlo scaling: aircraft-steps/s from N = 1e3 to 1e7 with statistics on, and the cost of
statistics, events and checkpoints against the plain rollout of the same physics.

    python benchmarks/montecarlo_scaling.py            # N = 1e3 .. 1e7, overhead at N = 1e6
    python benchmarks/montecarlo_scaling.py --quick    # N = 1e3 .. 1e5, overhead at N = 1e5

The scenario is the shipped default (seed plane, PID autopilot, Dryden turbulence, wind, a 1-cosine
gust, dispersed mass, CG, inertia, wing tables and incidences), shortened to ``--duration`` seconds
so that 1e7 aircraft fit in minutes; lanes run in chunks of up to 4096 per device over every device (on a CPU,
one XLA host device per core unless XLA_FLAGS says otherwise).

"plain" is the same per-lane physics (same sampling, autopilot, wind and integrator) with no
events, no non-finite guard and no statistics (``engine.plain_kernel``); "stats" is
``montecarlo.run`` (events, guard, streamed moments, histograms, event counts, trajectory sample);
"stats+checkpoint" also writes an atomic checkpoint after every chunk. Compilation is timed apart.

The machine this was written on is shared (other jobs come and go), so besides the total time each
run also reports the median over its chunks of the time per chunk (robust to bursts of foreign load),
and the overhead comparison interleaves the three configurations over several rounds.
Writes benchmarks/results/montecarlo_scaling.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path


def _setup_devices(count: int | None) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=count or os.cpu_count() or 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N up to 1e5, overhead at 1e5")
    ap.add_argument("--max-n", type=float, default=None, help="largest N (default 1e7, 1e5 with --quick)")
    ap.add_argument("--overhead-n", type=float, default=None, help="N of the overhead comparison (default 1e6)")
    ap.add_argument("--duration", type=float, default=0.5, help="simulated seconds per aircraft (default 0.5)")
    ap.add_argument("--devices", type=int, default=None, help="CPU host devices (default: one per core)")
    ap.add_argument("--repeats", type=int, default=2, help="repeats of each overhead measurement (best kept)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "montecarlo_scaling.json"))
    args = ap.parse_args(argv)
    _setup_devices(args.devices)

    import jax
    import jax.numpy as jnp
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from jaxflight import montecarlo as mc
    from jaxflight.montecarlo.engine import LaneModel, make_mesh, plain_kernel
    from jaxflight.montecarlo.runner import choose_layout

    max_n = int(args.max_n or (1e5 if args.quick else 1e7))
    overhead_n = int(args.overhead_n or (1e5 if args.quick else 1e6))
    base = mc.default_scenario()
    scn = base.replace(simulation=mc.Simulation(duration=args.duration, dt=base.simulation.dt,
                                                integrator=base.simulation.integrator,
                                                record_interval=args.duration / 2))
    steps = scn.simulation.steps
    print(f"devices: {jax.device_count()} x {jax.devices()[0].platform}; {steps} steps per aircraft; "
          f"XLA_FLAGS={os.environ.get('XLA_FLAGS')}", flush=True)

    results = {"command": " ".join([sys.executable, *sys.argv]), "machine": {
        "platform": platform.platform(), "processor": platform.processor(), "cpu_count": os.cpu_count(),
        "devices": jax.device_count(), "device_kind": jax.devices()[0].device_kind,
        "jax": jax.__version__, "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "load_average_start": list(os.getloadavg())},
        "scenario": scn.name, "steps_per_aircraft": steps, "dt": scn.simulation.dt, "scaling": [], "overhead": {}}

    # --- scaling with statistics on
    def timed_run(n, **kw):
        stamps = []
        r = mc.run(scn, n, 1, progress=lambda done, total, st: stamps.append(time.perf_counter()), **kw)
        per_chunk = np.diff(stamps) if len(stamps) > 2 else np.array([r.timing["run_s"] / r.timing["chunks"]])
        return r, per_chunk

    ns = [int(10 ** e) for e in range(3, 8) if 10 ** e <= max_n]
    for n in ns:
        r, per_chunk = timed_run(n)
        t = r.timing
        chunk_steps = t["chunk_size"] * steps
        row = {"n": n, "chunk_size": t["chunk_size"], "chunks": t["chunks"], "compile_s": t["compile_s"],
               "run_s": t["run_s"], "aircraft_steps": t["aircraft_steps"],
               "aircraft_steps_per_s": t["aircraft_steps_per_s"],
               "ns_per_aircraft_step": 1e9 * t["run_s"] / t["aircraft_steps"],
               "median_chunk_ns_per_aircraft_step": 1e9 * float(np.median(per_chunk)) / chunk_steps
               if t["chunks"] > 2 else None}
        results["scaling"].append(row)
        med = row["median_chunk_ns_per_aircraft_step"]
        print(f"N = {n:>9d}: {row['aircraft_steps_per_s'] / 1e6:7.3f} M aircraft-steps/s "
              f"({row['ns_per_aircraft_step']:7.1f} ns/aircraft-step overall"
              + (f", median chunk {med:7.1f} ns" if med else "")
              + f"; run {row['run_s']:.2f} s, compile {row['compile_s']:.1f} s, {row['chunks']} chunks of "
              f"{row['chunk_size']})", flush=True)

    # --- overhead at overhead_n: plain physics vs statistics vs statistics + checkpoints
    mesh = make_mesh()
    layout = choose_layout(overhead_n, mesh.devices.size, None)
    chunk = layout.chunk
    chunks = -(-overhead_n // chunk)
    plain = plain_kernel(LaneModel(scn, instrument=False), layout, mesh)
    key = jax.random.key(1)
    t0 = time.perf_counter()
    plain_exe = plain.lower(key, jnp.int32(0)).compile()
    plain_compile = time.perf_counter() - t0

    def run_plain():
        stamps = []
        t = time.perf_counter()
        pending = plain_exe(key, jnp.int32(0))
        for c in range(chunks):
            nxt = plain_exe(key, jnp.int32((c + 1) * chunk)) if c + 1 < chunks else None
            float(np.asarray(pending[0, 2]))  # one host sync per chunk, as in run()
            stamps.append(time.perf_counter())
            pending = nxt
        return time.perf_counter() - t, np.diff(stamps)

    def run_stats(checkpoint: bool):
        with tempfile.TemporaryDirectory() as tmp:
            r, per_chunk = timed_run(chunks * chunk, checkpoint_dir=tmp if checkpoint else None)
        return r.timing["run_s"], per_chunk

    configs = {"plain": run_plain, "stats": lambda: run_stats(False), "stats+checkpoint": lambda: run_stats(True)}
    totals = {k: [] for k in configs}
    chunk_times = {k: [] for k in configs}
    run_stats(False)  # compile
    for _ in range(max(args.repeats, 1)):
        for k, fn in configs.items():
            total, per_chunk = fn()
            totals[k].append(total)
            chunk_times[k].extend(per_chunk.tolist())
    n_eff = chunks * chunk
    best = {k: min(v) for k, v in totals.items()}
    median = {k: float(np.median(v)) for k, v in chunk_times.items()}
    over = {"n": n_eff, "chunk_size": chunk, "chunks": chunks, "rounds": max(args.repeats, 1),
            "plain_compile_s": plain_compile, "total_s": totals, "best_total_s": best,
            "median_chunk_s": median,
            "aircraft_steps_per_s_best_total": {k: n_eff * steps / v for k, v in best.items()},
            "aircraft_steps_per_s_median_chunk": {k: chunk * steps / v for k, v in median.items()},
            "overhead_vs_plain_best_total": {k: best[k] / best["plain"] - 1.0 for k in ("stats", "stats+checkpoint")},
            "overhead_vs_plain_median_chunk": {k: median[k] / median["plain"] - 1.0
                                               for k in ("stats", "stats+checkpoint")}}
    results["overhead"] = over
    for k in configs:
        extra = "" if k == "plain" else (f"  overhead vs plain: {100 * over['overhead_vs_plain_median_chunk'][k]:+.1f} % "
                                         f"(median chunk), {100 * over['overhead_vs_plain_best_total'][k]:+.1f} % "
                                         f"(best total)")
        print(f"N = {n_eff}: {k:17s} best {best[k]:7.2f} s, median chunk {1e3 * median[k]:7.1f} ms "
              f"= {chunk * steps / median[k] / 1e6:6.3f} M aircraft-steps/s{extra}", flush=True)

    # flatness of the cost per aircraft-step once N is large (median chunk: robust to foreign load)
    big = [r for r in results["scaling"] if r["n"] >= 1e5 and r["median_chunk_ns_per_aircraft_step"]]
    if len(big) >= 2:
        c = [r["median_chunk_ns_per_aircraft_step"] for r in big]
        results["median_chunk_cost_spread_n_ge_1e5"] = max(c) / min(c) - 1.0
        print(f"median-chunk cost per aircraft-step for N >= 1e5: {', '.join(f'{x:.0f}' for x in c)} ns "
              f"(spread {100 * results['median_chunk_cost_spread_n_ge_1e5']:.1f} %)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results["machine"]["load_average_end"] = list(os.getloadavg())  # a busy machine makes every number smaller
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

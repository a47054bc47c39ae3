"""Step throughput of jaxflight: aircraft-steps per second against batch size, on this machine.

    python benchmarks/step_throughput.py            # the default suite (< 10 min on a quiet 2-core CPU)
    python benchmarks/step_throughput.py --quick    # CI-sized (< 2 min)
    python benchmarks/step_throughput.py --full     # every case in every configuration

What is timed: ``jax.jit`` of ``jax.vmap`` over states of
``jf.rollout(aircraft, state, controls, dt, S, record_every=S)`` (one aircraft
and one set of controls for the whole batch, closed over as constants), called
inside a ``lax.fori_loop`` whose trip count is a runtime argument, so that a
single compilation serves every repeat count and each timing can be sized to
0.2-1 s without recompiling. Timings are the best of a few repeats after a
warm-up, with ``block_until_ready``; compilation (lower + compile) is timed
apart. The plain NumPy implementation of the same model
(``benchmarks/numpy_reference.py``, float64) is timed in the same run, and
"x NumPy" is the ratio to it at the same N and integrator (NumPy runs in
float64 only, so float32 rows compare against float64 NumPy).

XLA flags must be set before JAX is imported, so each configuration runs in a
subprocess of this script:

  default     one host device, XLA's default flags
  vw512       ``--xla_cpu_prefer_vector_width=512`` (AVX-512 machines)
  2dev        ``--xla_force_host_platform_device_count=2``; the batch sharded over a
              1-D mesh of the two host devices (``NamedSharding``)
  2dev+vw512  both

Results go to ``benchmarks/results/step_throughput.json`` (with the CPU model,
core count, versions, flags, date and the load average before and after, since
a busy machine makes every number smaller), and a markdown table is printed.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "step_throughput.json"
DT = 0.01  # [s]

CONFIGS = {
    "default": "",
    "vw512": "--xla_cpu_prefer_vector_width=512",
    "2dev": "--xla_force_host_platform_device_count=2",
    "2dev+vw512": "--xla_force_host_platform_device_count=2 --xla_cpu_prefer_vector_width=512",
}
ALL_N = (1, 64, 1024, 16384, 262144)


def _suite(kind: str):
    """{config: [(N, dtype, integrator), ...]} and the NumPy cases [(N, integrator), ...]."""
    full = [(n, d, i) for n in ALL_N for d in ("float32", "float64") for i in ("euler", "rk4")]
    if kind == "quick":
        small = [(n, "float32", i) for n in (1024, 16384) for i in ("euler", "rk4")]
        return {"default": small, "2dev+vw512": small}, [(n, i) for n in (1024, 16384) for i in ("euler", "rk4")]
    numpy_cases = [(n, i) for n in ALL_N for i in ("euler", "rk4")]
    if kind == "full":
        return {c: [x for x in full if not (c.startswith("2dev") and x[0] == 1)] for c in CONFIGS}, numpy_cases
    # default: the whole matrix on the default configuration, the large batches on the others.
    large = [x for x in full if x[0] >= 1024]
    large32 = [x for x in large if x[1] == "float32"]
    return {"default": full, "vw512": large, "2dev": large32, "2dev+vw512": large}, numpy_cases


# --------------------------------------------------------------------------------------------
# Worker: runs in a subprocess with XLA_FLAGS already set.


def _initial_states(n: int, seed: int = 0):
    """Near-level flight at assorted altitudes, speeds and attitudes, float64 NumPy arrays."""
    import numpy as np

    rng = np.random.default_rng(seed)
    return dict(
        altitude=1500.0 + 300.0 * rng.standard_normal(n),
        airspeed=60.0 + 5.0 * rng.standard_normal(n),
        pitch=0.05 * rng.standard_normal(n),
        roll=0.1 * rng.standard_normal(n),
        heading=rng.uniform(-3.0, 3.0, n),
    )


# Rough throughput [aircraft-steps/s] on a small CPU, only to size the rollouts.
_RATE_GUESS = {("float32", "euler"): 2e7, ("float32", "rk4"): 5e6, ("float64", "euler"): 5e6, ("float64", "rk4"): 1.2e6}


def _steps_per_call(n: int, dtype: str, integrator: str) -> int:
    """Steps in one ``rollout`` call: about 0.25 s of work, between 2 and 500 steps."""
    return int(max(2, min(500, 0.25 * _RATE_GUESS[(dtype, integrator)] / n)))


_TIMING_S = 0.2  # target length of one timing [s]
_REPEATS = 5  # best of: the minimum is robust to other processes on a shared machine


def build_jax_case(n: int, dtype: str, integrator: str, sharded: bool):
    """The compiled timing function of one case: ``(compiled, init, steps, compile_s)``.

    ``compiled(init, np.int32(k))`` runs k rollouts of ``steps`` steps each (a ``lax.fori_loop``
    with a runtime trip count: one compilation serves every k). Also used by ``python -m benchmarks``.
    """
    import jax
    import numpy as np
    from jax import lax

    import jaxflight as jf

    with jax.enable_x64(dtype == "float64"):
        aircraft = jf.bourg()
        init = jf.initial_state(**_initial_states(n))
        controls = jf.Controls(throttle=0.55, elevator=-0.05)
        steps = _steps_per_call(n, dtype, integrator)

        def rollout_batch(state):
            final, _ = jax.vmap(lambda s: jf.rollout(aircraft, s, controls, DT, steps, integrator=integrator,
                                                     record_every=steps))(state)
            return final

        def run(state, repeats):
            return lax.fori_loop(0, repeats, lambda i, s: rollout_batch(s), state)

        if sharded:  # batch split over the host devices; jit follows the inputs' sharding
            from jax.sharding import Mesh, NamedSharding, PartitionSpec

            mesh = Mesh(np.array(jax.devices()), ("batch",))
            init = jax.device_put(init, NamedSharding(mesh, PartitionSpec("batch")))
        fn = jax.jit(run)
        t0 = time.perf_counter()
        compiled = fn.lower(init, np.int32(1)).compile()
        compile_s = time.perf_counter() - t0
    return compiled, init, steps, compile_s


def _time_jax_case(n: int, dtype: str, integrator: str, sharded: bool, quick: bool = False):
    import jax
    import numpy as np

    compiled, init, steps, compile_s = build_jax_case(n, dtype, integrator, sharded)
    repeats = np.int32(1)
    with jax.enable_x64(dtype == "float64"):
        if quick:
            jax.block_until_ready(compiled(init, repeats))
            return {}
        assert str(init.position.dtype) == dtype, init.position.dtype

        def timed(k):
            t = time.perf_counter()
            out = compiled(init, np.int32(k))
            jax.block_until_ready(out)
            return time.perf_counter() - t, out

        timed(1)  # warm-up
        t1, _ = timed(1)
        k = int(max(1, min(10_000, round(_TIMING_S / max(t1, 1e-6)))))
        times = [t1] if k == 1 else []
        while len(times) < _REPEATS:
            times.append(timed(k)[0])
        best = min(times)
        out = compiled(init, np.int32(1))
        if sharded:
            assert len(out.position.sharding.device_set) == len(jax.devices()), out.position.sharding
        healthy = float(np.mean(np.asarray(out.status) == 0))
    return dict(steps_per_call=steps, calls=k, seconds=best, compile_s=compile_s,
                steps_per_s=n * steps * k / best, healthy_fraction=healthy)


def _worker(config: str, cases: list) -> None:
    import jax

    sharded = config.startswith("2dev")
    if sharded and len(jax.devices()) < 2:
        raise SystemExit(f"config {config}: expected 2 host devices, got {jax.devices()}")
    # One-time costs (imports, the compiler's first run, reading the aircraft file) would land on
    # the first case's compile time: pay them on a small throwaway case first.
    _time_jax_case(2 * len(jax.devices()), "float32", "euler", sharded, quick=True)
    for n, dtype, integrator in cases:
        try:
            res = _time_jax_case(n, dtype, integrator, sharded)
        except Exception as err:  # report and carry on with the other cases
            res = dict(error=f"{type(err).__name__}: {err}")
        res.update(config=config, N=n, dtype=dtype, integrator=integrator,
                   devices=len(jax.devices()) if sharded else 1, load_average_1min=os.getloadavg()[0])
        print("RESULT " + json.dumps(res), flush=True)


# --------------------------------------------------------------------------------------------
# NumPy reference timings (in a subprocess too, so that JAX's threads are not around).


def _numpy_worker(cases: list) -> None:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import numpy as np

    sys.path.insert(0, str(HERE))
    import numpy_reference as ref

    import jaxflight as jf  # only to read the aircraft file

    model = ref.model_from_aircraft(jf.bourg())
    controls = {"throttle": 0.55, "elevator": -0.05}
    for n, integrator in cases:
        states = jf.initial_state(**_initial_states(n))
        y0 = ref.state_from_arrays(states.position, states.velocity, states.quaternion, states.angular_velocity)
        t = time.perf_counter()
        ref.rollout(model, y0, controls, DT, 1, integrator)
        one = time.perf_counter() - t
        steps = int(max(1, min(2000, round(0.3 / max(one, 1e-6)))))
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            y = ref.rollout(model, y0, controls, DT, steps, integrator)
            best = min(best, time.perf_counter() - t)
        assert all(np.all(np.isfinite(a)) for a in y)
        print("RESULT " + json.dumps(dict(config="numpy", N=n, dtype="float64", integrator=integrator,
                                          steps=steps, seconds=best, steps_per_s=n * steps / best)), flush=True)


# --------------------------------------------------------------------------------------------
# Driver.


def _machine_info() -> dict:
    import jax
    import jaxlib

    sys.path.insert(0, str(HERE))
    from timing import machine_info  # benchmarks/timing.py, shared with ``python -m benchmarks``

    return dict(machine_info(), jax=jax.__version__, jaxlib=jaxlib.__version__)


def _run_child(args: list, xla_flags: str, timeout: float) -> list:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + xla_flags).strip()
    env.setdefault("JAX_PLATFORMS", "cpu")
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve())] + args, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = []
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        print(f"  timed out after {timeout:.0f} s", file=sys.stderr)
    for line in out.splitlines():
        if line.startswith("RESULT "):
            res = json.loads(line[len("RESULT "):])
            res["xla_flags"] = env["XLA_FLAGS"]
            results.append(res)
            _print_progress(res)
    if proc.returncode:
        print(f"  child exited with {proc.returncode}: {err.strip()[-2000:]}", file=sys.stderr)
    return results


def _print_progress(res: dict) -> None:
    if "error" in res:
        print(f"  {res['config']:11s} N={res['N']:<7d} {res['dtype']} {res['integrator']:5s} ERROR {res['error']}")
        return
    extra = f" compile {res['compile_s']:.1f} s" if "compile_s" in res else ""
    print(f"  {res['config']:11s} N={res['N']:<7d} {res['dtype']} {res['integrator']:5s} "
          f"{res['steps_per_s'] / 1e6:8.3f} M steps/s{extra}", flush=True)


def _table(results: list) -> str:
    numpy = {(r["N"], r["integrator"]): r["steps_per_s"] for r in results if r["config"] == "numpy"}
    lines = ["| config | N | dtype | integrator | M steps/s | compile s | x NumPy |",
             "|---|---:|---|---|---:|---:|---:|"]
    order = list(CONFIGS) + ["numpy"]
    for r in sorted(results, key=lambda r: (order.index(r["config"]), r["N"], r["dtype"], r["integrator"])):
        if "error" in r:
            lines.append(f"| {r['config']} | {r['N']} | {r['dtype']} | {r['integrator']} | error | | |")
            continue
        ratio = r["steps_per_s"] / numpy[(r["N"], r["integrator"])] if (r["N"], r["integrator"]) in numpy else None
        lines.append(f"| {r['config']} | {r['N']} | {r['dtype']} | {r['integrator']} | {r['steps_per_s'] / 1e6:.3f} | "
                     f"{r['compile_s']:.2f} | {ratio:.1f} |" if "compile_s" in r else
                     f"| {r['config']} | {r['N']} | {r['dtype']} | {r['integrator']} | {r['steps_per_s'] / 1e6:.3f} | "
                     f"- | 1.0 |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="CI-sized suite (< 2 minutes)")
    size.add_argument("--full", action="store_true", help="every case in every configuration")
    parser.add_argument("--configs", help="comma-separated subset of: " + ", ".join(CONFIGS))
    parser.add_argument("--out", default=str(RESULTS), help="JSON results file (default: %(default)s)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--cases", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.worker == "numpy":
        return _numpy_worker(json.loads(args.cases))
    if args.worker:
        return _worker(args.worker, json.loads(args.cases))

    try:
        import jaxflight  # noqa: F401  (the workers import it; fail here, once, with the fix)
    except ImportError as err:
        raise SystemExit(f"{err}: install the package first, `pip install -e .` from the repository root")
    kind = "quick" if args.quick else "full" if args.full else "default"
    suite, numpy_cases = _suite(kind)
    if args.configs:
        wanted = args.configs.split(",")
        unknown = set(wanted) - set(CONFIGS)
        if unknown:
            parser.error(f"unknown configs {sorted(unknown)}; use {', '.join(CONFIGS)}")
        suite = {c: suite.get(c, _suite("default")[0][c]) for c in wanted}
    started = time.time()
    info = _machine_info()
    info.update(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                suite=kind, load_average_start=list(os.getloadavg()), dt=DT,
                command=" ".join([Path(sys.executable).name] + sys.argv))
    print(f"{info['cpu_model']}, {info['cores']} cores, jax {info['jax']}, load {os.getloadavg()[0]:.1f}")
    results = []
    print("numpy (float64)")
    results += _run_child(["--worker", "numpy", "--cases", json.dumps(numpy_cases)], "", timeout=300)
    for config, cases in suite.items():
        print(f"{config}: XLA_FLAGS={CONFIGS[config] or '(none)'}")
        results += _run_child(["--worker", config, "--cases", json.dumps(cases)], CONFIGS[config], timeout=1200)
    info.update(load_average_end=list(os.getloadavg()), wall_s=round(time.time() - started, 1),
                configs={c: CONFIGS[c] for c in suite})
    expected = len(numpy_cases) + sum(len(cases) for cases in suite.values())
    if len(results) < expected:  # never replace a results file with a partial run
        raise SystemExit(f"only {len(results)} of {expected} cases finished (errors above); "
                         f"{args.out} left unchanged")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(dict(machine=info, results=results), indent=1) + "\n")
    print()
    print(_table(results))
    print(f"\n{len(results)} results in {info['wall_s']:.0f} s -> {out}")


if __name__ == "__main__":
    main()

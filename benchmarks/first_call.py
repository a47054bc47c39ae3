"""The first call of ``jit(vmap(rollout))``, split into trace, lower, compile and first run, in a fresh process.

    python benchmarks/first_call.py                   # RK4 and Euler, N = 16384, 60 steps, float32
    python benchmarks/first_call.py --integrators rk4

What a user waits for before the first result: ``jax.jit(f).trace(states)``, ``.lower()``,
``.compile()`` and the first call of the compiled program, timed apart (``perf_counter``), for
``f = vmap(lambda s: jf.rollout(jf.bourg(), s, controls, 0.01, steps, integrator=...))``, float32,
the batch sharded over the host devices (``configure_xla``, as ``python -m benchmarks``). Each
integrator is compiled in a process of its own (``--worker``), so that no cache of an earlier
trace or compile (JAX's in-memory caches of jitted sub-functions) shortens the next; JAX's
persistent compilation cache is off. The run time after compiling (best of 3 calls) is reported
too, so that a faster compile is not bought with a slower program.
Writes benchmarks/results/first_call.json (``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def worker(integrator: str, n: int, steps: int) -> dict:
    """Trace / lower / compile / first-run seconds of one integrator's case (run in a fresh process)."""
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=2)
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_compilation_cache", False)
    import jaxflight as jf
    from benchmarks import suite, timing

    aircraft = jf.bourg()
    states = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32) if x.dtype == jnp.float64 else x,
                                    suite.initial_states(n))
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("lanes",))
    states = jax.device_put(states, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("lanes")))
    controls = jf.Controls(throttle=0.55, elevator=-0.05)
    fn = jax.jit(jax.vmap(lambda s: jf.rollout(aircraft, s, controls, 0.01, steps, integrator=integrator,
                                               record_every=steps)[0]))
    load = timing.load_average()
    t0 = time.perf_counter()
    traced = fn.trace(states)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    compiled = lowered.compile()
    t3 = time.perf_counter()
    jax.block_until_ready(compiled(states))
    t4 = time.perf_counter()
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(compiled(states))
        runs.append(time.perf_counter() - t)
    return dict(integrator=integrator, N=n, steps=steps, dtype="float32", devices=jax.device_count(),
                trace_s=round(t1 - t0, 3), lower_s=round(t2 - t1, 3), compile_s=round(t3 - t2, 3),
                first_run_s=round(t4 - t3, 3), first_call_s=round(t4 - t0, 3),
                steps_per_s=n * steps / min(runs), load_average_before=load, load_average_after=timing.load_average())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--integrators", default="rk4,euler")
    ap.add_argument("--n", type=int, default=16384)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "first_call.json"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print("RESULT " + json.dumps(worker(args.worker, args.n, args.steps)), flush=True)
        return 0
    from benchmarks import timing

    rows = []
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # the worker sets the suite's
    env.setdefault("JAX_PLATFORMS", "cpu")
    for integrator in args.integrators.split(","):
        proc = subprocess.run([sys.executable, __file__, "--worker", integrator, "--n", str(args.n), "--steps",
                               str(args.steps)], capture_output=True, text=True, env=env, timeout=900)
        lines = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
        if proc.returncode or not lines:
            raise SystemExit(f"{integrator}: worker exited {proc.returncode}: {proc.stderr.strip()[-1500:]}")
        row = json.loads(lines[-1][len("RESULT "):])
        rows.append(row)
        print(f"{integrator:6s} first call {row['first_call_s']:6.2f} s = trace {row['trace_s']:.2f} + lower "
              f"{row['lower_s']:.2f} + compile {row['compile_s']:.2f} + run {row['first_run_s']:.2f};  then "
              f"{row['steps_per_s'] / 1e6:.2f} M aircraft-steps/s  (load {row['load_average_before']})", flush=True)
    out = dict(benchmark="first_call", command="python benchmarks/first_call.py " + " ".join(argv or sys.argv[1:]),
               results=rows, machine=timing.machine_info())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

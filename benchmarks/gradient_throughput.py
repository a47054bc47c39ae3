"""Gradient throughput: reverse and forward mode through a rollout, against the forward pass, same run.

    python benchmarks/gradient_throughput.py                 # N = 256, 1000 steps, Euler and RK4, all policies
    python benchmarks/gradient_throughput.py --quick         # Euler and RK4, policy "step" only
    python benchmarks/gradient_throughput.py --n 256 --steps 1000 --integrators euler --policies step none

What is measured (float32, one process, XLA's flags as ``python -m benchmarks`` sets them):
for each integrator, ``L = mean over the N lanes of the final altitude`` after ``steps`` steps of
``jaxflight.rollout`` (vmapped over the lanes, each with its own initial state and elevator);

* ``forward``: L alone;
* ``grad[<policy>]``: ``jax.grad`` of L with respect to every lane's initial velocity (N, 3) and
  elevator (N,), with ``rollout(..., checkpoint=<policy>)`` ("step", "none", "sqrt", "recursive");
* ``jvp``: ``jax.jvp`` of L along one tangent of the same inputs (forward mode).

Each is compiled once (compile time: ``jit(...).lower(...).compile()``) and timed interleaved
with the others, best of ``--rounds`` (``benchmarks/gate.interleaved_rates``), so the ratios
``time / forward time`` compare like with like on a shared machine. XLA's temp buffer
(``memory_analysis``) is the memory the backward pass needs beyond inputs and outputs; it is
reported per aircraft. Writes benchmarks/results/gradient_throughput.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

OUT = Path(__file__).parent / "results" / "gradient_throughput.json"
POLICIES = ("step", "none", "sqrt", "recursive")
DT = 0.01  # [s], as the suite


def build_cases(n: int, steps: int, integrator: str, policies=POLICIES, jvp: bool = True):
    """{name: (function, args)} for the forward pass, the reverse-mode gradients and the JVP.

    Every function takes ``(velocity0 (N, 3) [m/s], elevator (N,))`` (float32) and returns L [m]
    (forward) or its derivative; the initial states are the suite's (near-level, assorted
    altitudes and speeds).
    """
    import jax
    import jax.numpy as jnp

    import jaxflight as jf

    from . import step_throughput as st

    aircraft = jf.bourg()
    init = jf.initial_state(**st._initial_states(n))
    init = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32) if x.dtype == jnp.float64 else x, init)
    throttle = jnp.float32(0.55)

    def mean_final_altitude(velocity0, elevator, checkpoint="step"):
        def one(position, velocity, quaternion, omega, status, elev):
            s0 = jf.State(position, velocity, quaternion, omega, status)
            final, _ = jf.rollout(aircraft, s0, jf.Controls(throttle=throttle, elevator=elev), DT, steps,
                                  integrator=integrator, record_every=steps, checkpoint=checkpoint)
            return final.position[2]

        z = jax.vmap(one)(init.position, velocity0, init.quaternion, init.angular_velocity, init.status, elevator)
        return jnp.mean(z)

    args = (init.velocity, jnp.full((n,), -0.05, jnp.float32))
    cases = {"forward": (mean_final_altitude, args)}
    for policy in policies:
        cases[f"grad[{policy}]"] = (jax.grad(lambda v, e, p=policy: mean_final_altitude(v, e, p), argnums=(0, 1)), args)
    if jvp:
        tangent = (jnp.ones_like(args[0]) / n, jnp.ones_like(args[1]) / n)
        cases["jvp"] = (lambda v, e: jax.jvp(mean_final_altitude, (v, e), tangent), args)
    return cases


def measure(n: int = 256, steps: int = 1000, integrators=("euler", "rk4"), policies=POLICIES, rounds: int = 3,
            jvp: bool = True, log=print) -> list:
    """One row per (integrator, case): compile [s], seconds per evaluation, ratio to forward, temp bytes per aircraft."""
    import jax
    import numpy as np

    from . import gate

    rows = []
    for integrator in integrators:
        cases = build_cases(n, steps, integrator, policies, jvp)
        compiled, info = {}, {}
        for name, (fn, args) in cases.items():
            t0 = time.perf_counter()
            compiled[name] = jax.jit(fn).lower(*args).compile()
            info[name] = dict(compile_s=round(time.perf_counter() - t0, 2))
            try:
                mem = compiled[name].memory_analysis()
                info[name]["temp_bytes_per_aircraft"] = int(mem.temp_size_in_bytes) // n
            except Exception:  # noqa: BLE001 - not every backend reports it
                info[name]["temp_bytes_per_aircraft"] = None
            out = jax.block_until_ready(compiled[name](*args))
            info[name]["finite"] = bool(all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(out)))
            log(f"  {integrator:5s} {name:16s} compiled in {info[name]['compile_s']:6.1f} s, "
                f"XLA temp {info[name]['temp_bytes_per_aircraft'] or 0:>9,d} B per aircraft", flush=True)

        def caller(c, args):
            def call(k):
                for _ in range(k):
                    out = c(*args)
                jax.block_until_ready(out)
            return call

        rates = gate.interleaved_rates({name: (caller(compiled[name], cases[name][1]), 1.0) for name in cases},
                                       rounds=rounds, target_s=0.3)
        seconds = {name: 1.0 / max(r) for name, r in rates.items()}
        for name in cases:
            row = dict(integrator=integrator, case=name, N=n, steps=steps, dtype="float32",
                       seconds_per_eval=seconds[name], aircraft_steps_per_s=n * steps / seconds[name],
                       ratio_to_forward=seconds[name] / seconds["forward"], **info[name])
            rows.append(row)
            log(f"  {integrator:5s} {name:16s} {row['aircraft_steps_per_s'] / 1e6:8.3f} M aircraft-steps/s, "
                f"{row['ratio_to_forward']:5.2f}x forward", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--integrators", nargs="+", default=["euler", "rk4"], choices=["euler", "semi_implicit", "rk4"])
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help='policy "step" only, no JVP')
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)

    from . import timing

    info = timing.machine_info()
    t0 = time.perf_counter()
    rows = measure(args.n, args.steps, args.integrators, ["step"] if args.quick else args.policies, args.rounds,
                   jvp=not args.quick)
    import jax

    result = dict(command="python benchmarks/gradient_throughput.py" + (" --quick" if args.quick else ""),
                  aircraft="jf.bourg() (finite wings, fuselage drag, propeller)", jax=jax.__version__,
                  jax_devices=jax.device_count(), wall_s=round(time.perf_counter() - t0, 1),
                  load_average_end=timing.load_average(), **info, rows=rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    import os
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=os.cpu_count() or 1)
    from benchmarks import gradient_throughput

    raise SystemExit(gradient_throughput.main())

"""The Brax environments' step against the bare step with per-lane controls, timed side by side in one run.

    python benchmarks/env_step.py                 # 2048 lanes, 200 actions per call
    python benchmarks/env_step.py --lanes 512 --actions 50 --rounds 3

Timed in alternation over several rounds (``gate.interleaved_rates``), best round each, float32, one
XLA device, the same integrator and dt as the environment (semi-implicit Euler, 0.02 s):

* ``bare_per_lane``: ``jit(vmap(rollout))`` of ``jf.bourg()`` for ``actions * substeps`` steps with
  per-lane ``Controls`` (arguments of the call, so nothing about them is a compile-time constant),
  calm air, no dispersion;
* ``level_flight``: ``jaxflight_level_flight``, ``jit(vmap)`` of ``actions`` ``env.step`` calls in a
  ``lax.scan`` with a per-lane action (5 simulator steps each: the issue's measurement);
* ``level_flight_training``: the same behind brax's training wrappers
  (``brax.envs.training.wrap``, what PPO uses: vmap, episode length 300, auto-reset), as PPO steps it;
* ``waypoint``: ``jaxflight_waypoint``, as ``level_flight``.

Rates in aircraft-steps/s, counting each simulator substep, per wall-clock second (best round) and per
CPU second of the process (a second, interleaved pass: less disturbed by other jobs on the machine). Writes
benchmarks/results/env_step.json (rates, ratios to ``bare_per_lane``, compile times, load).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PARTS = ("level_flight", "level_flight_training", "waypoint")


def build(lanes: int, actions: int, parts: tuple = PARTS):
    """({name: (call(k), aircraft-steps per call)}, {name: compile seconds}) for "bare_per_lane" and ``parts``."""
    import jax
    import jax.numpy as jnp
    from brax import envs as brax_envs
    from brax.envs.wrappers import training as brax_training

    import jaxflight as jf
    import jaxflight.envs

    calls, compile_s = {}, {}

    def timed(fn, *args):
        fn = jax.jit(fn)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        compile_s[name] = round(time.perf_counter() - t0, 2)
        return fn

    key = jax.random.PRNGKey(7)
    act = 0.2 * jax.random.uniform(key, (lanes, 4), minval=-1.0, maxval=1.0)

    env = brax_envs.get_environment("jaxflight_level_flight")
    substeps, dt = env.substeps, env.dt
    sim_steps = actions * substeps
    ac = env.aircraft
    name = "bare_per_lane"
    controls = jax.vmap(env.action_to_controls)(act)
    states = jax.vmap(lambda h, v: jf.initial_state(altitude=h, airspeed=v, pitch=env.trim.pitch))(
        jnp.linspace(950.0, 1050.0, lanes), jnp.linspace(50.0, 60.0, lanes))
    bare = timed(jax.vmap(lambda s, u: jf.rollout(ac, s, u, dt, sim_steps, integrator=env.integrator)[0]),
                 states, controls)
    calls[name] = (lambda k: [jax.block_until_ready(bare(states, controls)) for _ in range(k)], lanes * sim_steps)

    def scanned(e):
        def run(state, a):
            return jax.lax.scan(lambda s, _: (e.step(s, a), None), state, None, length=actions)[0]
        return run

    for name in parts:
        if name == "level_flight_training":
            wrapped = brax_training.wrap(env, episode_length=300)
            state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(1), lanes))
            fn = timed(scanned(wrapped), state, act)
        else:
            e = env if name == "level_flight" else brax_envs.get_environment("jaxflight_waypoint")
            state = jax.jit(jax.vmap(e.reset))(jax.random.split(jax.random.PRNGKey(1), lanes))
            fn = timed(jax.vmap(scanned(e)), state, act)
        calls[name] = (lambda k, fn=fn, state=state: [jax.block_until_ready(fn(state, act)) for _ in range(k)],
                       lanes * sim_steps)
    return calls, compile_s


def cpu_rates(calls: dict, rounds: int = 5, target_s: float = 0.15) -> dict:
    """{name: [aircraft-steps per CPU second of this process, per round]}, the calls in turn every round.

    CPU time (all of this process's threads) measures the work done, which other processes on a
    shared machine disturb less than the wall clock (they still share caches and the memory bus).
    """
    from benchmarks import timing

    ks = {name: timing.size_calls(call, target_s) for name, (call, _) in calls.items()}
    rates: dict = {name: [] for name in calls}
    for _ in range(rounds):
        for name, (call, work) in calls.items():
            t = time.process_time()
            call(ks[name])
            rates[name].append(work * ks[name] / (time.process_time() - t))
    return rates


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lanes", type=int, default=2048)
    ap.add_argument("--actions", type=int, default=200, help="env steps per call (default 200)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {','.join(PARTS)}")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "env_step.json"))
    args = ap.parse_args(argv)
    from jaxflight.core.compilation import configure_xla

    configure_xla()
    from benchmarks import gate, timing

    parts = tuple(p for p in args.parts.split(",") if p)
    unknown = set(parts) - set(PARTS)
    if unknown:
        ap.error(f"unknown parts {sorted(unknown)}: use {','.join(PARTS)}")
    load_before = timing.load_average()
    calls, compile_s = build(args.lanes, args.actions, parts)
    rates = gate.interleaved_rates(calls, rounds=args.rounds)
    cpu = cpu_rates(calls, rounds=args.rounds)
    best = {k: max(v) for k, v in rates.items()}
    ratios = {k: best[k] / best["bare_per_lane"] for k in best}
    best_cpu = {k: max(v) for k, v in cpu.items()}
    cpu_ratios = {k: best_cpu[k] / best_cpu["bare_per_lane"] for k in best_cpu}
    for k, rate in best.items():
        print(f"{k:22s} {rate / 1e6:8.2f} M aircraft-steps/s   {ratios[k]:.3f} x bare_per_lane   "
              f"(per CPU second: {best_cpu[k] / 1e6:.2f} M, {cpu_ratios[k]:.3f} x)   compile {compile_s[k]} s")
    load = timing.load_average()
    print(f"load average before {load_before}, after {load}")
    out = {"benchmark": "env_step", "command": "python benchmarks/env_step.py " + " ".join(argv or sys.argv[1:]),
           "lanes": args.lanes, "actions": args.actions, "dtype": "float32", "rounds": args.rounds,
           "best_steps_per_s": best, "ratio_to_bare_per_lane": ratios, "rates": rates,
           "per_cpu_second": best_cpu, "cpu_ratio_to_bare_per_lane": cpu_ratios, "cpu_rates": cpu, "compile_s": compile_s,
           "machine": timing.machine_info(), "load_average_before": load_before, "load_average": load}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

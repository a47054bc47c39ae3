"""What the features built on the core cost against the bare step, measured side by side in one run.

    python benchmarks/core_overhead.py            # N = 16384, 2 host devices, 512-bit vectors
    python benchmarks/core_overhead.py --quick    # N = 4096

Timed in alternation over several rounds (``gate.interleaved_rates``), best round each, same N,
float32, explicit Euler, same XLA flags and devices:

* ``bare``: ``jit(vmap(rollout))`` of one shared ``jf.bourg()``, constant controls, calm air,
  the batch sharded over the host devices;
* ``bare_lane``: the same with per-lane ``Controls`` (each lane its own throttle, elevator,
  aileron, rudder and flap, held constant): what every feature flies, since no Monte Carlo lane,
  environment or autopilot shares its controls (XLA cannot fold them into the tables; it can
  still blend each lane's tables once, outside the step loop, since they are constant in time);
* ``bare_step_controls``: per-lane controls that change every step (each lane's elevator, aileron
  and rudder plus a small damping term on its body rates, as a controller's would): the table
  blend and axis rotation then happen per lane and per step, as in the Monte Carlo lane;
* ``dispersed``: the same with a per-lane ``Dispersion`` (the default scenario's: mass,
  inertia, CG, thrust, wing C_L / C_D scales, panel incidences) applied inside the step;
* ``batched_aircraft``: the same fleet as per-lane copies of the whole ``Aircraft`` (every
  leaf batched, the pre-core way), for reference;
* ``montecarlo``: the Monte Carlo chunk kernel on the default scenario (PID autopilot, wind,
  gust, Dryden turbulence, dispersions, events, streamed statistics, sampled lanes) with the
  same lanes and steps;
* ``env``: ``jaxflight_level_flight`` (2048 lanes, vmapped ``step``: 5 simulator steps each).

Writes benchmarks/results/core_overhead.json with aircraft-steps/s and the ratios to ``bare`` and
to ``bare_lane``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


PARTS = ("bare_lane", "bare_step_controls", "dispersed", "batched_aircraft", "montecarlo", "env")


def build(n: int, parts: tuple = PARTS, steps: int = 1000):
    """{name: (call(k), aircraft-steps per call)} for "bare" and ``parts``, and compile times [s].

    ``steps`` per call for every part (10 s of flight at dt = 0.01 s by default: the Monte Carlo
    kernel also draws each lane's parameters and initial state, a cost a real run spreads over
    6000 steps).
    """
    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxflight as jf
    from benchmarks import suite
    from jaxflight import montecarlo as mc
    from jaxflight.core.dispersion import apply_dispersion
    from jaxflight.montecarlo.engine import ChunkLayout, LaneModel, chunk_kernel, make_mesh

    calls, compile_s = {}, {}

    base = mc.default_scenario()
    scn = dataclasses.replace(base, simulation=mc.Simulation(duration=steps * 0.01, dt=0.01, integrator="euler",
                                                             record_interval=steps * 0.01 / 2))
    model = LaneModel(scn)
    ac = model.aircraft
    keys = jnp.arange(n, dtype=jnp.int32)
    draws = jax.jit(jax.vmap(lambda lane: model.init(jax.random.PRNGKey(0), lane)[0].dispersion))
    dispersion = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (n,)), draws(keys))
    states = suite.initial_states(n)
    u = jf.Controls(throttle=0.3, elevator=0.05)
    devices = jax.devices()
    mesh = make_mesh(devices)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("lanes"))
    put = lambda tree: jax.device_put(tree, sharding)
    states, dispersion = put(states), put(dispersion)
    states = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32) if x.dtype == jnp.float64 else x, states)

    def fleet(fn, *args):
        fn = jax.jit(fn)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        return fn, time.perf_counter() - t0

    bare_fn, compile_s["bare"] = fleet(jax.vmap(lambda s: jf.rollout(ac, s, u, 0.01, steps)[0]), states)
    calls["bare"] = (lambda k: [jax.block_until_ready(bare_fn(states)) for _ in range(k)], n * steps)
    if "bare_lane" in parts:
        lane = jnp.arange(n, dtype=jnp.float32)
        # distinct, in-range controls per lane near the cruise trim (none is a constant XLA could fold)
        per_lane = put(jf.Controls(throttle=0.3 + 0.05 * jnp.sin(lane), elevator=0.05 + 0.01 * jnp.cos(lane),
                                   aileron=0.01 * jnp.sin(0.7 * lane), rudder=0.01 * jnp.cos(0.3 * lane),
                                   flap=0.01 * jnp.sin(0.1 * lane) ** 2))
        lane_fn, compile_s["bare_lane"] = fleet(jax.vmap(lambda s, c: jf.rollout(ac, s, c, 0.01, steps)[0]),
                                                states, per_lane)
        calls["bare_lane"] = (lambda k: [jax.block_until_ready(lane_fn(states, per_lane)) for _ in range(k)], n * steps)
    if "bare_step_controls" in parts:
        base = put(jf.Controls(throttle=0.3 + 0.05 * jnp.sin(jnp.arange(n, dtype=jnp.float32)),
                               elevator=0.05 + 0.01 * jnp.cos(jnp.arange(n, dtype=jnp.float32)),
                               aileron=jnp.zeros(n), rudder=jnp.zeros(n), flap=jnp.zeros(n)))

        def damped(s, c):
            # body rates x fwd / y port / z up: aerospace p = w_x, q = -w_y, r = -w_z
            fn = lambda t, st: jf.Controls(throttle=c.throttle, elevator=c.elevator + 0.05 * st.angular_velocity[1],
                                           aileron=c.aileron - 0.05 * st.angular_velocity[0],
                                           rudder=c.rudder + 0.05 * st.angular_velocity[2], flap=0.0)
            return jf.rollout(ac, s, fn, 0.01, steps)[0]

        step_fn, compile_s["bare_step_controls"] = fleet(jax.vmap(damped), states, base)
        calls["bare_step_controls"] = (lambda k: [jax.block_until_ready(step_fn(states, base)) for _ in range(k)],
                                       n * steps)
    if "dispersed" in parts:
        disp_fn, compile_s["dispersed"] = fleet(jax.vmap(lambda s, d: jf.rollout(ac, s, u, 0.01, steps, dispersion=d)[0]),
                                                states, dispersion)
        calls["dispersed"] = (lambda k: [jax.block_until_ready(disp_fn(states, dispersion)) for _ in range(k)],
                              n * steps)
    if "batched_aircraft" in parts:
        batched = put(jax.vmap(lambda d: apply_dispersion(ac, d))(dispersion))
        batch_fn, compile_s["batched_aircraft"] = fleet(jax.vmap(lambda s, a: jf.rollout(a, s, u, 0.01, steps)[0]),
                                                        states, batched)
        calls["batched_aircraft"] = (lambda k: [jax.block_until_ready(batch_fn(states, batched)) for _ in range(k)],
                                     n * steps)
    if "montecarlo" not in parts:
        return calls, {k: round(v, 2) for k, v in compile_s.items()}, np

    layout = ChunkLayout(n // len(devices), len(devices))
    kernel = chunk_kernel(model, layout, mesh, min(scn.outputs.sample_lanes, layout.per_device))
    key = jax.random.key_data(jax.random.PRNGKey(0)) if hasattr(jax.random, "key_data") else jax.random.PRNGKey(0)
    inject = jnp.full((5,), -1.0, jnp.float32)
    args = (key, jnp.int32(0), jnp.int32(n), inject)
    t0 = time.perf_counter()
    jax.block_until_ready(kernel(*args))
    compile_s["montecarlo"] = time.perf_counter() - t0
    calls["montecarlo"] = (lambda k: [jax.block_until_ready(kernel(*args)) for _ in range(k)], n * model.steps)

    try:
        if "env" not in parts:
            raise ImportError
        import jaxflight.envs  # noqa: F401 - registers the environments
        from brax import envs as brax_envs
    except ImportError:
        brax_envs = None
    if brax_envs is not None:
        env = brax_envs.get_environment("jaxflight_level_flight")
        lanes = 2048
        reset = jax.jit(jax.vmap(env.reset))
        state = reset(jax.random.split(jax.random.PRNGKey(1), lanes))
        action = jnp.zeros((lanes, env.action_size))

        def ten(st):
            return jax.lax.fori_loop(0, 10, lambda i, s: env.step(s, action[0]), st)

        env_fn, compile_s["env"] = fleet(jax.vmap(ten), state)
        calls["env"] = (lambda k: [jax.block_until_ready(env_fn(state)) for _ in range(k)], lanes * 10 * env.substeps)
    return calls, {k: round(v, 2) for k, v in compile_s.items()}, np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="N = 4096")
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--steps", type=int, default=1000, help="steps per call, every part (default 1000)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--parts", default=",".join(PARTS),
                    help=f"comma-separated parts besides bare and bare_lane (default all: {','.join(PARTS)})")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "core_overhead.json"))
    args = ap.parse_args(argv)
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=2)
    from benchmarks import gate, timing

    n = args.n or (4096 if args.quick else 16384)
    parts = tuple(dict.fromkeys(("bare_lane", *(p for p in args.parts.split(",") if p))))
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        ap.error(f"--parts: unknown {unknown}; choose from {', '.join(PARTS)}")
    calls, compile_s, _ = build(n, parts, steps=args.steps)
    rates = gate.interleaved_rates(calls, rounds=args.rounds)
    best = {k: max(v) for k, v in rates.items()}
    ratios = {k: best[k] / best["bare"] for k in best}
    lane_ratios = {k: best[k] / best["bare_lane"] for k in best}  # "bare_lane" is always in PARTS here
    for k, rate in best.items():
        print(f"{k:18s} {rate / 1e6:8.2f} M aircraft-steps/s   {ratios[k]:.3f} x bare   {lane_ratios[k]:.3f} x bare_lane"
              f"   compile {compile_s[k]} s")
    out = {"benchmark": "core_overhead", "command": "python benchmarks/core_overhead.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "N": n, "steps": args.steps, "parts": parts, "dtype": "float32", "integrator": "euler", "rounds": args.rounds, "best_steps_per_s": best,
           "ratio_to_bare": ratios, "ratio_to_bare_lane": lane_ratios, "rates": rates, "compile_s": compile_s, "machine": timing.machine_info(),
           "load_average": timing.load_average()}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

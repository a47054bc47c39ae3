"""``jaxflight montecarlo``: run a Monte Carlo scenario, print a summary, write results and plots.

    jaxflight montecarlo [scenario.toml] --n N --seed S --out DIR

Without a scenario file the shipped default (jaxflight/data/default_scenario.toml:
the seed's plane under the autopilot in light Dryden turbulence, wind and a
1-cosine gust, dispersed) is used. DIR receives results.npz, summary.json,
scenario.toml (the scenario as run), envelopes.png, outcomes.png, events.png
and checkpoint/ (the run resumes from it when started again with the same
command). On a CPU the lanes are split over one XLA host device per core
(``--devices``). Several hosts: add ``--coordinator HOST:PORT --num-processes P
--process-id I`` on every host (see ``jaxflight.montecarlo.run``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from jaxflight.core.compilation import configure_xla

DEFAULT_N = 2048


def register(subparsers) -> None:
    p = subparsers.add_parser("montecarlo", help="batched Monte Carlo of a dispersed fleet (scenario TOML)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", default=None, help="scenario TOML file (default: the shipped default)")
    p.add_argument("--aircraft", default=None,
                   help="fly this aircraft instead of the scenario's: a shipped one ('bourg', 'bourg-seed', 'c172', "
                        "'pa28') or an aircraft TOML file (the scenario's \"trim\" values resolve to its level trim)")
    p.add_argument("--n", type=int, default=DEFAULT_N, help=f"number of aircraft (default {DEFAULT_N})")
    p.add_argument("--seed", type=int, default=0, help="random seed; lane i uses fold_in(key(seed), i)")
    p.add_argument("--out", default="montecarlo_results", help="output folder (default ./montecarlo_results)")
    p.add_argument("--chunk-size", type=int, default=None, help="lanes per chunk (default: up to 4096 per device)")
    p.add_argument("--keep-final", action="store_true", help="also save every lane's final state (results.npz)")
    p.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint in --out")
    p.add_argument("--durable", action="store_true", help="fsync checkpoints (survive power loss, ~20 ms each)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--devices", type=int, default=None,
                   help="XLA host devices to split the lanes over on a CPU (default: one per core)")
    p.add_argument("--coordinator", default=None, help="multi-host: HOST:PORT of process 0 (jax.distributed)")
    p.add_argument("--num-processes", type=int, default=None, help="multi-host: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-host: this process's index")
    from jaxflight.export.options import add_arguments

    add_arguments(p, fgfs=False)  # --acmi FILE (the sampled lanes), --geo-ref (jaxflight.export)
    p.set_defaults(func=main)


def _configure_devices(requested: int | None) -> None:
    """Split a CPU into host devices, one per core by default (before JAX starts its backends)."""
    configure_xla(host_devices=requested if requested is not None else (os.cpu_count() or 1))


def main(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise ValueError(f"--n must be >= 1, got {args.n}")
    from jaxflight.export import options

    options.check(args)
    _configure_devices(args.devices)
    import jax

    if args.coordinator is not None:
        jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                   process_id=args.process_id)
    from jaxflight.montecarlo import default_scenario, load_scenario, run
    from jaxflight.montecarlo.checkpoint import save_json

    t_start = time.perf_counter()
    scenario = default_scenario() if args.scenario is None else load_scenario(args.scenario)
    if args.aircraft is not None:
        scenario = with_aircraft(scenario, args.aircraft)
    out = Path(args.out)
    platform = jax.devices()[0].platform
    print(f"jaxflight montecarlo: scenario {scenario.name!r} ({args.scenario or 'built-in default'}), "
          f"n = {args.n}, seed = {args.seed}, {scenario.simulation.duration:g} s at dt = {scenario.simulation.dt:g} s "
          f"({scenario.simulation.integrator}), {jax.device_count()} {platform} device(s)", flush=True)
    if jax.process_index() == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.toml").write_text(scenario.to_toml())
    result = run(scenario, args.n, args.seed, chunk_size=args.chunk_size, checkpoint_dir=out / "checkpoint",
                 resume=not args.no_resume, durable=args.durable, keep_final=args.keep_final,
                 progress=not args.quiet)
    if jax.process_index() != 0:
        return 0
    print()
    print(result.summary_table())
    paths = result.save(out)
    written = [paths["npz"], paths["json"]]
    if not args.no_plots:
        from jaxflight.montecarlo.plots import save_plots

        written += list(save_plots(result, out).values())
    total = time.perf_counter() - t_start
    save_json(out / "timing.json", dict(result.timing, total_s=total))
    print(f"\nwrote {', '.join(str(p) for p in written)}")
    for line in options.export_results(args, out, "montecarlo"):
        print(line)
    print(f"total {total:.1f} s (compile {result.timing['compile_s']:.1f} s, run {result.timing['run_s']:.1f} s)")
    sys.stdout.flush()
    return 0


def with_aircraft(scenario, spec: str):
    """``scenario`` flying the aircraft ``spec`` (a shipped name or a file) instead of its own.

    The scenario's "trim" values (the default's initial pitch and the autopilot's feed-forward)
    then resolve to the new aircraft's level trim (``jaxflight.analysis.trim_cache``).
    """
    from jaxflight.cli import aircraft_from_spec
    from jaxflight.io.aircraft_file import SHIPPED

    aircraft = aircraft_from_spec(spec)  # fails early, with the flag's name, on a bad file
    name = spec if spec in SHIPPED and not os.path.exists(spec) else str(Path(spec).resolve())
    print(f"jaxflight montecarlo: aircraft {aircraft.name} ({spec})")
    return scenario.replace(aircraft={"bourg-seed": "bourg_seed"}.get(name, name))
